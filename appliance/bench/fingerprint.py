"""The track fingerprint: the sha1 of every ball's track on a fixed set of clips, tracked as
``molt track`` tracks them (``molt bench --fingerprint``).

A move that should change no behaviour (a file split, a rename, dead code deleted) must leave
every digest as it was: run it before and after and compare the lines. The clips are fixed:
the project's own renders (all three games, the realistic and the hard tier, rendered by the
``synth:`` source from their seeds, so the same on every run), and, where ``../shared`` is
there, a few of the independent renders and the real overhead snooker clips. A clip whose
folder is absent is listed as skipped, never silently left out.

A ball's digest is the sha1 of its id, its frame indices (int64) and its ``xy_px`` (float64,
C order), bytes as stored: two tracks have the same digest only if every position is the same
to the last bit. A clip's digest is the sha1 of its balls' ids and digests in id order; the
overall digest that of the clips' names and digests in plan order.
"""
import hashlib
from pathlib import Path
from typing import Any, Callable, Dict, List, NamedTuple, Optional, Sequence

import numpy as np

from molt_core.shot import ShotTrack

ROOT = Path(__file__).resolve().parents[2]


class FingerprintClip(NamedTuple):
    """One clip of the fixed set: ``source`` is a source URL, or a path relative to its folder
    (``where``: ``independent`` or ``realdata``) for the shared clips; ``config`` a config file
    relative to the repository (None: the defaults) and ``modality`` the game (None: the config's)."""
    name: str
    source: str
    modality: Optional[str] = None
    where: Optional[str] = None
    config: Optional[str] = None


CLIPS: Sequence[FingerprintClip] = (
    FingerprintClip("own carom realistic seed 0", "synth:carom?seed=0&tier=realistic&shots=1", "carom"),
    FingerprintClip("own carom hard seed 3", "synth:carom?seed=3&tier=hard&shots=1", "carom"),
    FingerprintClip("own blackball realistic seed 0", "synth:blackball?seed=0&tier=realistic&shots=1", "blackball"),
    FingerprintClip("own blackball hard seed 3", "synth:blackball?seed=3&tier=hard&shots=1", "blackball"),
    FingerprintClip("own snooker realistic seed 1", "synth:snooker?seed=1&tier=realistic&shots=1", "snooker"),
    FingerprintClip("own snooker hard seed 0", "synth:snooker?seed=0&tier=hard&shots=1", "snooker"),
    FingerprintClip("independent carom_hard_shot00_s1", "carom_hard_shot00_s1/video.avi", "carom", "independent"),
    FingerprintClip("independent blackball_realistic_shot02_s1", "blackball_realistic_shot02_s1/video.avi",
                    "blackball", "independent"),
    FingerprintClip("independent snooker_hard_shot02_s1", "snooker_hard_shot02_s1/video.avi", "snooker", "independent"),
    FingerprintClip("real video_12_0205_0208", "overhead-snooker-clips/video_12_0205_0208.mp4", None, "realdata",
                    "tests/data/realrig-snooker.toml"),
    FingerprintClip("real simulation_vs_reality_1_0008_0011", "overhead-snooker-clips/simulation_vs_reality_1_0008_0011.mp4",
                    None, "realdata", "tests/data/realrig-snooker.toml"),
)


def ball_digest(ball_id: str, frames: np.ndarray, xy_px: np.ndarray) -> str:
    """sha1 (hex) of a ball's id, frame indices and positions, bit for bit."""
    h = hashlib.sha1(ball_id.encode("utf-8"))
    h.update(np.ascontiguousarray(frames, dtype=np.int64).tobytes())
    h.update(np.ascontiguousarray(xy_px, dtype=np.float64).tobytes())
    return h.hexdigest()


def shot_digests(shot: ShotTrack) -> Dict[str, str]:
    """Ball id -> its digest, for every ball of a tracked shot."""
    return {b.id: ball_digest(b.id, b.frames, b.xy_px) for b in shot.balls}


def combined(items: Sequence[Any]) -> str:
    """sha1 (hex) over (name, digest) pairs in the order given."""
    h = hashlib.sha1()
    for name, digest in items:
        h.update(f"{name}\0{digest}\n".encode("utf-8"))
    return h.hexdigest()


def _folders() -> Dict[str, Path]:
    from appliance.bench import independent, real
    return {"independent": independent.default_folder(), "realdata": real.default_realdata()}


def _url(clip: FingerprintClip, folders: Dict[str, Path]) -> Optional[str]:
    if clip.where is None:
        return clip.source
    path = folders[clip.where] / clip.source
    return f"file:{path}" if path.is_file() else None


def run_fingerprint(clips: Sequence[FingerprintClip] = CLIPS, folders: Optional[Dict[str, Path]] = None,
                    log: Optional[Callable[[str], None]] = None) -> Dict[str, Any]:
    """Track every clip (``appliance.offline.track_source`` with the options ``molt track``
    builds from the clip's config) and digest its tracks.

    Returns {"clips": [{"clip", "source", "balls": {id: digest}, "digest", "frames"} or
    {"clip", "skipped": reason}], "overall": digest over the tracked clips}."""
    from appliance.config import config_and_modality
    from appliance.offline import pipeline_options, track_source

    folders = _folders() if folders is None else folders
    rows: List[Dict[str, Any]] = []
    for clip in clips:
        url = _url(clip, folders)
        if url is None:
            rows.append({"clip": clip.name, "skipped": f"{folders[clip.where] / clip.source} is absent"})
            if log is not None:
                log(f"fingerprint {clip.name}: skipped ({rows[-1]['skipped']})")
            continue
        config = str(ROOT / clip.config) if clip.config else None
        cfg, modality = config_and_modality(config, clip.modality)
        shot, _ = track_source(url, cfg, modality, pipeline_options(cfg), progress=False)
        balls = shot_digests(shot)
        row = {"clip": clip.name, "source": url, "frames": shot.n_frames, "balls": balls,
               "digest": combined(sorted(balls.items()))}
        rows.append(row)
        if log is not None:
            log(f"fingerprint {clip.name}: {row['digest']} ({len(balls)} balls, {shot.n_frames} frames)")
    overall = combined([(r["clip"], r["digest"]) for r in rows if "digest" in r])
    return {"clips": rows, "overall": overall}


def render(result: Dict[str, Any], balls: bool = True) -> str:
    """The fingerprint as lines: per clip its digest (and, with ``balls``, each ball's), then the overall."""
    lines: List[str] = []
    for row in result["clips"]:
        if "skipped" in row:
            lines.append(f"{row['clip']}: skipped: {row['skipped']}")
            continue
        lines.append(f"{row['clip']}: {row['digest']}  ({len(row['balls'])} balls, {row['frames']} frames)")
        if balls:
            lines.extend(f"  {bid}: {d}" for bid, d in sorted(row["balls"].items()))
    lines.append(f"overall: {result['overall']}")
    return "\n".join(lines)
