"""``molt calibrate IMAGES... --out FILE [--board 9x6] [--square-mm 25]``: chessboard lens
calibration into the ``[lens]`` table of a TOML config.

Every image must show the whole board (``--board`` counts inner corners, columns x rows);
an image without one is an error naming it. The result (``camera_matrix``, ``dist_coeffs``,
``frame_size``; see ``appliance.config.LensConfig``) replaces the file's ``[lens]`` table or
is appended; the rest of the file is kept byte for byte. The new file is parsed back before
it replaces the old one (written beside it, then renamed), so an error leaves FILE as it was.
"""
import argparse
import logging
import os
import re
import sys
import tempfile
from pathlib import Path
from typing import List, Tuple

import cv2

from appliance.config import LensConfig, build_lens
from appliance.errors import MoltError
from appliance.file_modes import match_config_mode
from molt_core.geometry import LensModel

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover - the Nano's Python 3.8
    import tomli as _toml

log = logging.getLogger("molt.calibrate")

_HEADER = re.compile(r"^\s*\[\s*lens\s*\]\s*(#.*)?$")
_ANY_HEADER = re.compile(r"^\s*\[")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("images", nargs="+", metavar="IMAGES", help="photos of a flat chessboard (3 or more)")
    parser.add_argument("--out", "-o", required=True, metavar="FILE", help="TOML config to write the [lens] table into")
    parser.add_argument("--board", default="9x6", help="inner corners, columns x rows (default 9x6)")
    parser.add_argument("--square-mm", type=float, default=25.0, help="side of one square in mm (default 25)")


def _board(text: str) -> Tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise MoltError(f"--board {text!r} must look like 9x6 (inner corners, columns x rows)")
    cols, rows = int(m.group(1)), int(m.group(2))
    if not (2 <= cols <= 50 and 2 <= rows <= 50):
        raise MoltError(f"--board {text!r}: columns and rows must be in [2, 50]")
    return cols, rows


def _fmt(v: float) -> str:
    return repr(float(v))


def lens_table(lens: LensModel) -> str:
    """The ``[lens]`` TOML table for a lens model (camera_matrix 3x3, dist_coeffs, frame_size)."""
    k = lens.k()
    rows = ", ".join("[" + ", ".join(_fmt(v) for v in row) + "]" for row in k)
    dist = ", ".join(_fmt(v) for v in lens.d())
    w, h = lens.frame_size
    return (f"[lens]\ncamera_matrix = [{rows}]\ndist_coeffs = [{dist}]\nframe_size = [{int(w)}, {int(h)}]\n")


def replace_lens_table(text: str, table: str, path: str) -> str:
    """``text`` (a TOML document) with its ``[lens]`` table replaced by ``table``, or ``table``
    appended when there is none. Everything else is kept as it was."""
    try:
        data = _toml.loads(text)
    except _toml.TOMLDecodeError as exc:
        raise MoltError(f"{path}: not valid TOML, not touched: {exc}") from None
    lines = text.splitlines(keepends=True)
    starts = [i for i, line in enumerate(lines) if _HEADER.match(line)]
    if "lens" in data and not starts:
        raise MoltError(f"{path}: 'lens' is written as dotted keys or an inline table; make it a [lens] table "
                        f"or remove it, then run calibrate again")
    if not starts:
        sep = "" if not text or text.endswith("\n\n") else ("\n" if text.endswith("\n") else "\n\n")
        return text + sep + table
    i = starts[0]
    j = i + 1
    while j < len(lines) and not _ANY_HEADER.match(lines[j]):
        j += 1
    # Comments and blank lines just above the next table belong to it.
    while j - 1 > i and (lines[j - 1].strip() == "" or lines[j - 1].lstrip().startswith("#")):
        j -= 1
    tail = lines[j:]
    block = table if not tail else table + "\n"
    return "".join(lines[:i]) + block + "".join(tail)


def _read_images(paths: List[str]):
    images = []
    for p in paths:
        if not Path(p).is_file():
            raise MoltError(f"{p}: no such image file")
        img = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise MoltError(f"{p}: not a readable image")
        images.append(img)
    return images


def run(args: argparse.Namespace) -> int:
    from molt_core.lens import ChessboardNotFound, calibrate_chessboard

    board = _board(args.board)
    if not (0.1 <= args.square_mm <= 1000.0):
        raise MoltError(f"--square-mm {args.square_mm} must be in [0.1, 1000]")
    out = Path(args.out)
    if out.is_dir():
        raise MoltError(f"--out {out}: is a folder, need a TOML file")
    images = _read_images(list(args.images))
    try:
        result = calibrate_chessboard(images, board, args.square_mm, names=list(args.images))
    except ChessboardNotFound as exc:
        raise MoltError(f"{exc} (check --board, which counts inner corners)") from None
    except ValueError as exc:
        raise MoltError(str(exc)) from None
    old = out.read_text(encoding="utf-8") if out.exists() else ""
    new = replace_lens_table(old, lens_table(result.lens), str(out))
    parsed = _toml.loads(new)
    before = _toml.loads(old) if old else {}
    if {k: v for k, v in parsed.items() if k != "lens"} != {k: v for k, v in before.items() if k != "lens"}:
        raise MoltError(f"{out}: the [lens] table could not be replaced without touching other settings; not written")
    try:
        build_lens(LensConfig.model_validate(parsed["lens"]))
    except Exception as exc:  # a bug here must not leave a broken config behind
        raise MoltError(f"{out}: the new [lens] table does not validate ({exc}); not written") from None
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=str(out.parent))
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(new)
        match_config_mode(tmp, out)  # mkstemp's 0600 would lock the service out of its config
        os.replace(tmp, out)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise MoltError(f"{out}: cannot write: {exc}") from None
    k = result.lens.k()
    d = result.lens.d()
    print(f"calibrated from {result.image_count} images: RMS reprojection error {result.rms_px:.3f} px "
          f"(worst image {max(result.per_image_rms_px):.3f} px)")
    print(f"fx {k[0, 0]:.1f} fy {k[1, 1]:.1f} cx {k[0, 2]:.1f} cy {k[1, 2]:.1f} px; "
          f"k1 {d[0]:+.4f} k2 {d[1]:+.4f}; frame {result.lens.frame_size[0]}x{result.lens.frame_size[1]}")
    print(f"wrote [lens] to {out}")
    return 0
