"""``molt simulate --modality M [--config FILE] --seed N --tier clean|realistic|hard|halfrate|looks [--look L] --out DIR``:
render a synthetic shot (or, with ``--shots K``, a session of K shots) with its exact ground truth.

``--look random`` (the ``looks`` tier's default) draws the table's look from the seed: cloth
colour from real cloth ranges, ball albedo, gloss and diameter, 1-4 lamps, exposure, noise,
white balance, JPEG quality and defocus (molt_core.sim.looks); a cloth name (green, olive,
blue, red, grey, purple) draws the rest on that cloth; ``tier`` is the tier's own look. The
truth's ``sim.look`` records what was drawn.

Sessions are club-like by default (``--style club``, molt_core.sim.club: the next player leaning
in soon after the balls stop, people walking past, balls put back by hand, ...; which of them a
session shows is drawn from the seed, ``--force``/``--forbid`` name behaviours to force on or off;
the room's faults, ``stand_over``, ``lights``, ``lamp_off`` and ``bump``, happen only when forced);
``--style calm`` gives the older schedule (3-6 s still periods, the lights switched, an idle arm).

Writes, atomically (a temporary folder beside DIR renamed into place, nothing left on error):
- ``DIR/clip.avi``: the frames as Motion-JPEG (cv2.VideoWriter, MJPG), checked by reading it
  back (same frame count, frames within a few levels of the rendered ones);
- ``DIR/truth.json``: for one shot a molt-shot/1 shot with ``events``, ``start_frame``,
  ``end_frame`` and ``sim``; for a session ``{"schema": "molt-sim-session/1", "fps",
  "frame_size", "n_frames", "shots": [molt-shot/1 ...], "disturbances": [...], "sim": {..., "style", "club":
  {"options", "happened", "players"}}}``.
"""
import argparse
import json
import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import List

import cv2
import numpy as np

from appliance.errors import MoltError

log = logging.getLogger("molt.simulate")

SESSION_SCHEMA = "molt-sim-session/1"
# Re-encoding the decoded frames as MJPEG changes them a little; more than this is a fault.
MAX_MEAN_ABS_DIFF = 4.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--modality", "-m", default=None,
                        help="blackball, carom or snooker (default: the config's game.modality; one of the two is needed)")
    parser.add_argument("--config", "-c", default=None, metavar="FILE",
                        help="config file (TOML) whose [game] (table and pocket sizes, camera, balls) is rendered")
    parser.add_argument("--seed", type=int, default=0, help="random seed (integer >= 0, default 0)")
    parser.add_argument("--tier", default="realistic", help="clean, realistic (default), hard, halfrate (realistic, the camera at half "
                                                            "the file's rate) or looks (realistic, a randomised look per seed)")
    parser.add_argument("--look", default=None,
                        help="tier (the tier's own look), random (drawn from the seed), or a cloth: green, olive, blue, red, "
                             "grey, purple (default: the tier's; random for --tier looks)")
    parser.add_argument("--out", "-o", required=True, metavar="DIR", help="output folder (created; must not exist or be empty)")
    parser.add_argument("--width", type=int, default=640, help="frame width in px (64-8192, default 640)")
    parser.add_argument("--height", type=int, default=480, help="frame height in px (48-8192, default 480)")
    parser.add_argument("--fps", type=float, default=20.0, help="frame rate (5-240, default 20)")
    parser.add_argument("--shots", type=int, default=None, metavar="K",
                        help="render a session of K shots (1-100) with still periods and disturbances")
    parser.add_argument("--style", default="club", help="a session's schedule: club (default) or calm")
    parser.add_argument("--force", default="", metavar="LIST",
                        help="club behaviours to force on, comma-separated: " + ", ".join(_behaviours()))
    parser.add_argument("--forbid", default="", metavar="LIST", help="club behaviours to force off (as --force)")


def _behaviours():
    from molt_core.sim.club import CLUB_BEHAVIOURS, CLUB_FAULTS
    return CLUB_BEHAVIOURS + CLUB_FAULTS


def _names(text: str):
    return [t.strip() for t in text.split(",") if t.strip()]


def club_options(args: argparse.Namespace):
    """The ClubOptions of --force / --forbid (None for --style calm); MoltError naming the flag."""
    from molt_core.sim.club import ClubOptions
    from molt_core.sim.session import STYLES
    if args.style not in STYLES:
        raise MoltError(f"--style {args.style!r} is unknown; allowed: {', '.join(STYLES)}")
    force, forbid = _names(args.force), _names(args.forbid)
    if args.style != "club":
        if force or forbid:
            raise MoltError("--force / --forbid name club behaviours: they need --style club")
        return None
    for flag, names in (("--force", force), ("--forbid", forbid)):
        bad = [n for n in names if n not in _behaviours()]
        if bad:
            raise MoltError(f"{flag} {bad[0]!r} is not a club behaviour; allowed: {', '.join(_behaviours())}")
    try:
        return ClubOptions.from_names(force, forbid)
    except ValueError as exc:
        raise MoltError(f"--force / --forbid: {exc}") from None


def _check(args: argparse.Namespace) -> None:
    from molt_core.sim.looks import LOOKS
    from molt_core.sim.tiers import TIERS
    from molt_core.table import MODALITIES
    if args.modality is None and args.config is None:
        raise MoltError("give --modality (blackball, carom or snooker) or --config FILE")
    if args.config is None and args.modality not in MODALITIES:
        raise MoltError(f"--modality {args.modality!r} is unknown; allowed: {', '.join(MODALITIES)}")
    if args.tier not in TIERS:
        raise MoltError(f"--tier {args.tier!r} is unknown; allowed: {', '.join(TIERS)}")
    if args.look is not None and args.look not in LOOKS:
        raise MoltError(f"--look {args.look!r} is unknown; allowed: {', '.join(LOOKS)}")
    if args.seed < 0:
        raise MoltError(f"--seed {args.seed} must be an integer >= 0")
    if not (64 <= args.width <= 8192):
        raise MoltError(f"--width {args.width} must be in [64, 8192]")
    if not (48 <= args.height <= 8192):
        raise MoltError(f"--height {args.height} must be in [48, 8192]")
    if not (np.isfinite(args.fps) and 5.0 <= args.fps <= 240.0):
        raise MoltError(f"--fps {args.fps} must be in [5, 240]")
    if args.shots is not None and not (1 <= args.shots <= 100):
        raise MoltError(f"--shots {args.shots} must be in [1, 100]")
    club_options(args)
    if args.shots is None and (_names(args.force) or _names(args.forbid)):
        raise MoltError("--force / --forbid shape a session: give --shots K too")
    out = Path(args.out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise MoltError(f"--out {out}: already exists and is not an empty folder")


def write_avi(path: Path, frames: List[np.ndarray], fps: float) -> None:
    """Write frames (h, w, 3) uint8 BGR as MJPG AVI and read it back to check it."""
    if not frames:
        raise MoltError(f"{path}: no frames to write")
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), float(fps), (w, h))
    if not writer.isOpened():
        raise MoltError(f"{path}: OpenCV cannot open an MJPG AVI writer")
    writer.set(cv2.VIDEOWRITER_PROP_QUALITY, 100)
    from appliance.progress import Progress
    bar = Progress("writing", len(frames), "frames")
    try:
        for i, f in enumerate(frames):
            writer.write(f)
            bar(i + 1)
    finally:
        writer.release()
        bar.close()
    cap = cv2.VideoCapture(str(path))
    try:
        n = 0
        worst = 0.0
        while True:
            ok, img = cap.read()
            if not ok:
                break
            if n < len(frames):
                if img.shape != frames[n].shape:
                    raise MoltError(f"{path}: frame {n} reads back as {img.shape}, wrote {frames[n].shape}")
                worst = max(worst, float(np.abs(img.astype(np.int16) - frames[n]).mean()))
            n += 1
    finally:
        cap.release()
    if n != len(frames):
        raise MoltError(f"{path}: wrote {len(frames)} frames but reading back gives {n}")
    if worst > MAX_MEAN_ABS_DIFF:
        raise MoltError(f"{path}: frames read back differ by {worst:.2f} levels on average (limit {MAX_MEAN_ABS_DIFF})")
    log.debug("%s: %d frames, worst mean abs read-back difference %.2f", path, n, worst)


def _json_default(o):
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def run(args: argparse.Namespace) -> int:
    _check(args)
    from appliance.config import config_and_modality
    from molt_core.shot import shot_to_dict
    from molt_core.sim import simulate_session, simulate_shot
    size = (args.width, args.height)
    # the preset by name, or the config's game (its table, pockets, camera and balls) as a Modality
    modality = args.modality if args.config is None else config_and_modality(args.config, args.modality)[1]
    name = modality if isinstance(modality, str) else modality.name
    from appliance.progress import Progress
    bar = Progress("rendering", None, "frames")

    def rendered(done: int, total: int) -> None:
        bar.total = total
        bar(done)

    try:
        if args.shots is None:
            clip = simulate_shot(modality, args.seed, tier=args.tier, frame_size=size, fps=args.fps, look=args.look,
                                 progress=rendered)
            frames = clip.frames
            truth = shot_to_dict(clip.truth)
        else:
            ses = simulate_session(modality, args.seed, shots=args.shots, tier=args.tier, frame_size=size, fps=args.fps,
                                   look=args.look, style=args.style, club=club_options(args), progress=rendered)
            frames = ses.frames
            truth = {"schema": SESSION_SCHEMA, "modality": name, "fps": float(args.fps),
                     "frame_size": [args.width, args.height], "n_frames": len(frames),
                     "shots": [shot_to_dict(s) for s in ses.shots], "disturbances": ses.disturbances, "sim": ses.extra}
    except ValueError as exc:
        raise MoltError(str(exc)) from None
    finally:
        bar.close()
    out = Path(args.out)
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=str(parent)))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; the result is an ordinary folder
    except OSError as exc:
        raise MoltError(f"--out {out}: cannot create a folder there: {exc}") from None
    try:
        write_avi(tmp / "clip.avi", frames, args.fps)
        with open(tmp / "truth.json", "w", encoding="utf-8") as fh:
            json.dump(truth, fh, default=_json_default, separators=(",", ":"))
            fh.flush()
            os.fsync(fh.fileno())
        if out.exists():
            out.rmdir()  # checked empty above
        os.rename(tmp, out)
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise MoltError(f"--out {out}: cannot write: {exc}") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    print(f"{out}/clip.avi: {len(frames)} frames {args.width}x{args.height} @ {args.fps:g} fps; truth in {out}/truth.json")
    return 0
