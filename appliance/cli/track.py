"""``molt track SOURCE --modality M [--config FILE] --out shot.json [--x3d shot.x3d]
[--paper-faithful] [--seed N]``: track a recorded shot and write its shot file (and X3D).

SOURCE is a video file, a folder of frames, a raw BGR.dat, or any source URL with an end
(``file:``, ``frames:``, ``bgrdat:``, ``synth:...`` for one simulated shot). The outputs are
written atomically (temporary file, fsync, rename) once everything succeeded, so an error
never leaves a partial file behind. The tracking itself is ``appliance.offline`` (shared with the bench).
"""
import argparse
import json
import logging
import os
import tempfile
from pathlib import Path
from typing import Any, List, Tuple

import numpy as np

from appliance.config import MoltConfig, config_and_modality
from appliance.errors import MoltError
from appliance.file_modes import make_output_readable
from appliance.offline import open_recording, pipeline_options, progress_bar, track_source
from molt_core.table import Modality

log = logging.getLogger(__name__)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("source", metavar="SOURCE", help="video file, folder of frames, BGR.dat, or a source URL")
    parser.add_argument("--modality", "-m", default=None,
                        help="blackball, carom or snooker (default: the config's game.modality)")
    parser.add_argument("--config", "-c", default=None, metavar="FILE", help="config file (TOML)")
    parser.add_argument("--out", "-o", required=True, metavar="shot.json", help="the shot file to write (molt-shot/1)")
    parser.add_argument("--x3d", default=None, metavar="shot.x3d", help="also write the X3D reconstruction")
    parser.add_argument("--csv", default=None, metavar="tracks.csv", help="also write the tracks as CSV (a row per ball per frame)")
    parser.add_argument("--picture", default=None, metavar="FILE.png|FILE.svg",
                        help="also write the trajectory picture (PNG or SVG, by the name's suffix)")
    parser.add_argument("--overlay", default=None, metavar="out.mp4",
                        help="also write the source video with ids, paths and events drawn (MP4)")
    parser.add_argument("--paper-faithful", action="store_true", help="MOLT exactly as the paper describes it")
    parser.add_argument("--seed", type=int, default=None, help="tracker random seed (default: the config's)")


def _config(args: argparse.Namespace) -> Tuple[MoltConfig, Modality]:
    return config_and_modality(args.config, args.modality)


def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def write_atomically(outputs: List[Tuple[str, bytes]]) -> None:
    """Write every (path, bytes) through a temporary file in the same folder, fsync, then rename
    them all; on any error nothing is left behind (renamed files are removed again)."""
    temps: List[Tuple[str, str]] = []
    done: List[str] = []
    try:
        for path, data in outputs:
            folder = os.path.dirname(os.path.abspath(path))
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{os.path.basename(path)}.", suffix=".tmp")
            temps.append((tmp, path))
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            make_output_readable(tmp)  # 0644, not mkstemp's 0600
        for tmp, path in temps:
            os.replace(tmp, path)
            done.append(path)
        for folder in {os.path.dirname(os.path.abspath(p)) for p, _ in outputs}:
            dfd = os.open(folder, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
    except OSError as exc:
        for tmp, _ in temps:
            if os.path.exists(tmp):
                os.unlink(tmp)
        for path in done:
            if os.path.exists(path):
                os.unlink(path)
        raise MoltError(f"{exc.filename or 'output'}: cannot write: {exc.strerror or exc}") from None


def _check_out(path: str, flag: str) -> None:
    folder = Path(path).resolve().parent
    if not folder.is_dir():
        raise MoltError(f"{flag} {path}: folder {folder} does not exist")
    if Path(path).is_dir():
        raise MoltError(f"{flag} {path}: is a folder, not a file")
    if not os.access(folder, os.W_OK):
        raise MoltError(f"{flag} {path}: folder {folder} is not writable")


def run(args: argparse.Namespace) -> int:
    cfg, modality = _config(args)
    _check_out(args.out, "--out")
    for flag in ("x3d", "csv", "picture", "overlay"):
        if getattr(args, flag, None):
            _check_out(getattr(args, flag), f"--{flag}")
    if args.picture and Path(args.picture).suffix.lower() not in (".png", ".svg"):
        raise MoltError(f"--picture {args.picture}: the name must end in .png or .svg")
    if args.seed is not None and not (0 <= args.seed <= 2 ** 31 - 1):
        raise MoltError(f"--seed={args.seed}: must be in [0, 2**31 - 1]")
    options = pipeline_options(cfg, args.paper_faithful, args.seed)
    shot, pipe = track_source(args.source, cfg, modality, options)
    from appliance.store.table_facts import add_table_facts
    from molt_core.shot import shot_to_dict
    record = add_table_facts(shot_to_dict(shot), modality)
    outputs = [(args.out, (json.dumps(record, default=_json_default, indent=1) + "\n").encode("utf-8"))]
    if args.x3d:
        from molt_core.x3d import shot_to_x3d
        outputs.append((args.x3d, shot_to_x3d(pipe.smoothed or shot, modality).encode("utf-8")))
    if args.csv:
        from appliance.exports.tracks_csv import tracks_csv
        outputs.append((args.csv, tracks_csv(record).encode("utf-8")))
    if args.picture:
        from appliance.exports.picture import trajectory_png, trajectory_svg
        svg = Path(args.picture).suffix.lower() == ".svg"
        outputs.append((args.picture, trajectory_svg(record).encode("utf-8") if svg else trajectory_png(record)))
    write_atomically(outputs)
    if args.overlay:
        write_overlay_of(args.source, cfg, shot, args.overlay)
    q = shot.extra.get("quality", {})
    n_potted = sum(1 for b in shot.balls if b.potted.any())
    log.info("%s: %d frames, %d balls (%d potted), baize %s (confidence %.2f) -> %s%s", args.source, shot.n_frames,
             len(shot.balls), n_potted, q.get("baize_source", "?"), q.get("baize_confidence", 0.0), args.out,
             f", {args.x3d}" if args.x3d else "")
    return 0


def write_overlay_of(url: str, cfg: MoltConfig, shot: Any, path: str) -> int:
    """Read the source again from its start and write the overlay video (appliance.exports.overlay)."""
    from appliance.exports.overlay import write_overlay
    src = open_recording(url, cfg)
    total = getattr(src, "announced_frames", None) or getattr(src, "n_frames", None)
    bar = progress_bar(total, "overlay")

    def frames():
        while True:
            f = src.read()
            if f is None:
                return
            yield f.image

    try:
        n = write_overlay(frames(), shot, path, src.fps, progress=bar)
    except OSError as exc:
        raise MoltError(f"--overlay {path}: {exc}") from None
    finally:
        src.close()
        bar.close()
    log.info("%s: overlay of %d frames -> %s", url, n, path)
    return n
