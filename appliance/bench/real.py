"""The real-footage section: the overhead snooker clips of ``realdata`` through molt, the
paper-faithful configuration and the peers, scored on the hand-measured keyframes.

Each keyframe names a ball by colour (``WHITE``, ``RED``), a frame and a pixel. A method's track
for that ball is the one of that colour nearest to the ball's first keyframe (so a ball keeps
one track through the clip); the keyframe error is the distance from the keyframe pixel to that
track's centre at the frame, in source px, or ``None`` when the track has no position there.
Keyframes past the clip's last frame are counted as ``outside_clip`` and not scored. Keyframe
frame numbers are corrected per clip by ``tests/data/realclip-frame-offsets.json`` (one clip's
were measured on a longer cut of its recording; tests/appliance/bench/test_realclips.py checks the
correction from the footage), as the real-clip tests do.
"""
import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence

import cv2
import numpy as np

from appliance.bench import peers
from appliance.bench.accuracy import CIRCLE, METHODS, MOLT, MOLT_PAPER, check_methods
from molt_core.shot import BallTrack, ShotTrack

CLIPS_DIR = "overhead-snooker-clips"
KEYFRAMES = "keyframes.json"
WITHIN_PX = 3.0
ROOT = Path(__file__).resolve().parents[2]
DEFAULT_CONFIG = ROOT / "tests" / "data" / "realrig-snooker.toml"
FRAME_OFFSETS = ROOT / "tests" / "data" / "realclip-frame-offsets.json"


def frame_offsets(path: Path = FRAME_OFFSETS) -> Dict[str, int]:
    """Clip name -> frames added to its keyframes' frame numbers (none when the file is absent).

    ValueError naming the file when it is not the expected JSON."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        return {}
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    try:
        return {str(n): int(v["offset"]) for n, v in data["offsets"].items()}
    except (KeyError, TypeError, ValueError, AttributeError):
        raise ValueError(f"{path}: expected {{'offsets': {{clip: {{'offset': int}}}}}}") from None


def default_realdata() -> Path:
    """$MOLT_REALDATA, else ../shared/realdata beside the repository (as tests/conftest.py)."""
    return Path(os.environ.get("MOLT_REALDATA", ROOT.parent / "shared" / "realdata"))


def load_keyframes(realdata: Path, offsets_path: Path = FRAME_OFFSETS) -> Dict[str, Any]:
    """The clips with keyframes: {clip name: {"video": Path, "keyframes": [...], "frame_offset": int}},
    each keyframe's ``frame`` corrected by ``frame_offsets(offsets_path)`` (the file's number
    kept as ``listed_frame``).

    FileNotFoundError / ValueError name the file and the problem."""
    path = Path(realdata) / CLIPS_DIR / KEYFRAMES
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: keyframes file not found") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    clips = data.get("clips")
    if not isinstance(clips, dict):
        raise ValueError(f"{path}: no 'clips' object")
    offsets = frame_offsets(offsets_path)
    out = {}
    for name, c in clips.items():
        kfs = c.get("keyframes") or []
        for k in kfs:
            if not {"ball", "frame", "pixel"} <= set(k):
                raise ValueError(f"{path}: clip {name}: keyframe {k!r} lacks ball/frame/pixel")
        off = offsets.get(name, 0)
        if kfs:
            out[name] = {"video": path.parent / c["video"], "frame_offset": off,
                         "keyframes": [dict(k, frame=int(k["frame"]) + off, listed_frame=k["frame"]) for k in kfs]}
    return out


def keyframe_errors(shot: ShotTrack, keyframes: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """Score one tracked clip on its keyframes (see the module docstring).

    Returns ``keyframes`` (scored), ``within_3px``, ``mean_px``, ``max_px`` (over the found
    ones), ``missing`` (no position), ``outside_clip`` and ``errors`` (one entry per keyframe).
    """
    last = max((int(b.frames[-1]) for b in shot.balls if len(b.frames)), default=-1)
    chosen: Dict[str, Optional[BallTrack]] = {}
    entries = []
    found: List[float] = []
    missing = outside = 0
    for kf in keyframes:
        frame, name = int(kf["frame"]), str(kf["ball"])
        px = np.asarray(kf["pixel"], dtype=np.float64)
        entry = {"ball": name, "event": kf.get("event", ""), "frame": frame, "error_px": None, "track": None}
        if frame > last:
            outside += 1
            entry["outside_clip"] = True
            entries.append(entry)
            continue
        if name not in chosen:
            chosen[name] = _nearest_track(shot, name.lower(), frame, px)
        tr = chosen[name]
        xy = _at(tr, frame) if tr is not None else None
        if xy is None:
            missing += 1
        else:
            e = float(np.hypot(*(xy - px)))
            entry["error_px"] = e
            entry["track"] = tr.id
            found.append(e)
        entries.append(entry)
    scored = len(entries) - outside
    return {"keyframes": scored, "within_3px": int(sum(e <= WITHIN_PX for e in found)),
            "mean_px": float(np.mean(found)) if found else None, "max_px": float(np.max(found)) if found else None,
            "missing": missing, "outside_clip": outside, "errors": entries}


def _at(track: BallTrack, frame: int) -> Optional[np.ndarray]:
    k = np.flatnonzero(track.frames == frame)
    return track.xy_px[k[0]] if len(k) else None


def _nearest_track(shot: ShotTrack, colour: str, frame: int, px: np.ndarray) -> Optional[BallTrack]:
    best, best_d = None, np.inf
    for b in shot.balls:
        if b.colour != colour:
            continue
        xy = _at(b, frame)
        if xy is not None and float(np.hypot(*(xy - px))) < best_d:
            best, best_d = b, float(np.hypot(*(xy - px)))
    return best


def _decode(path: Path) -> List[np.ndarray]:
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise ValueError(f"{path}: OpenCV cannot open this video")
    frames = []
    try:
        while True:
            ok, img = cap.read()
            if not ok:
                break
            frames.append(img)
    finally:
        cap.release()
    if not frames:
        raise ValueError(f"{path}: no frames decoded")
    return frames


def run_real(realdata: Path, methods: Sequence[str] = METHODS, config_path: Path = DEFAULT_CONFIG,
             log: Optional[Callable[[str], None]] = None) -> List[Dict[str, Any]]:
    """Every clip with keyframes through every method; one row per (clip, method) with the
    ``keyframe_errors`` figures, ``fps`` per CPU second (molt: decoding, the table and tracking,
    insights off; the peers: tracking only) and ``clip``; ``error`` when it failed.

    config_path: the rig's config (table, camera, balls); ValueError naming it when unusable.
    """
    from appliance.config import build_modality, load_config
    from appliance.errors import MoltError
    from appliance.offline import pipeline_options, track_source
    from molt_core.detect import detect_balls
    from molt_core.pipeline import still_image

    check_methods(methods)
    try:
        cfg = load_config(str(config_path))
        modality = build_modality(cfg.game)
    except (MoltError, ValueError, OSError) as exc:
        raise ValueError(f"{config_path}: the real rig's config is unusable: {exc}") from None
    cv2.setNumThreads(1)
    rows: List[Dict[str, Any]] = []
    for name, clip in load_keyframes(realdata).items():
        url = f"file:{clip['video']}"
        state = None
        template: Optional[ShotTrack] = None
        frames: Optional[List[np.ndarray]] = None
        setup_error: Optional[str] = None
        for method in methods:
            row: Dict[str, Any] = {"clip": name, "method": method, "frame_offset": clip["frame_offset"]}
            try:
                if method in (MOLT, MOLT_PAPER):
                    t0 = time.process_time()
                    opts = dataclasses.replace(pipeline_options(cfg, method == MOLT_PAPER), insights=False)
                    shot, pipe = track_source(url, cfg, modality, opts, progress=False)
                    row["seconds"] = time.process_time() - t0
                    if state is None:
                        state, template = pipe.state, shot
                else:
                    reason = peers.unavailable_reason(method) if method in peers.OPENCV_TRACKERS else None
                    if reason is not None:
                        row["error"] = f"unavailable: {reason}"
                        rows.append(row)
                        continue
                    if setup_error is not None:
                        row["error"] = setup_error
                        rows.append(row)
                        continue
                    if state is None:
                        opts = dataclasses.replace(pipeline_options(cfg), insights=False)
                        shot0, pipe = track_source(url, cfg, modality, opts, progress=False)
                        state, template = pipe.state, shot0
                    if frames is None:
                        frames = _decode(clip["video"])
                        frames[0] = still_image(frames[:5])
                    t0 = time.process_time()
                    if method == CIRCLE:
                        shot = peers.run_circle_hungarian(frames, 0, state.balls, state.geom, modality, template,
                                                          detect_balls)
                    else:
                        shot = peers.run_opencv_tracker(method, frames, 0, state.balls, state.geom, template)
                    row["seconds"] = time.process_time() - t0
                    row["fps"] = (len(frames) - 1) / max(row["seconds"], 1e-9)
                row.update(keyframe_errors(shot, clip["keyframes"]))
                if "fps" not in row:
                    row["fps"] = shot.n_frames / max(row["seconds"], 1e-9)
            except (ValueError, RuntimeError, MoltError, cv2.error) as exc:
                row["error"] = f"{type(exc).__name__}: {exc}"
                if state is None and setup_error is None:
                    setup_error = row["error"]  # the table itself failed: the peers cannot start either
            rows.append(row)
            if log is not None:
                log(f"real {name} {method}: " + (row.get("error") or
                    f"{row['within_3px']}/{row['keyframes']} keyframes within 3 px, max {row['max_px']}"))
        del frames
    return rows
