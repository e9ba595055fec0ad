"""Shots for the store, HTTP and viewer tests: simulated, tracked by the real pipeline, written
as X3D by the real writer.

The simulator renders a clip (``molt_core.sim.simulate_shot``), the offline pipeline tracks it
(``molt_core.pipeline.track_frames``, with the simulator's start/end frames), and
``molt_core.x3d.shot_to_x3d`` writes the scene. Should the pipeline raise, the simulator's truth
is used instead and ``source`` says so ("sim-truth" rather than "pipeline").
"""
import functools
import warnings
from typing import Any, Dict, Tuple

from appliance.store.thumbnail import render_thumbnail
from molt_core.pipeline import PipelineOptions, track_frames
from molt_core.shot import shot_to_dict
from molt_core.sim import simulate_shot
from molt_core.table import modality_preset
from molt_core.x3d import shot_to_x3d


def make_shot(seed: int = 0, modality: str = "snooker") -> Tuple[Dict[str, Any], str, bytes, str]:
    """(shot_dict, x3d_text, thumbnail_png, source) for one shot; source names how it was made.

    Cached per process: simulating and tracking a shot takes ~20 s on this machine, so the
    tests build two and save them as often as they need (treat the dict as read-only).
    """
    return _make_shot(int(seed), str(modality))


@functools.lru_cache(maxsize=None)
def _make_shot(seed: int, modality: str) -> Tuple[Dict[str, Any], str, bytes, str]:
    mod = modality_preset(modality)
    clip = simulate_shot(mod, seed, tier="realistic", frame_size=(640, 480), fps=20.0)
    shot, source = clip.truth, "sim-truth"
    try:
        with warnings.catch_warnings():
            # Tracking's own tests hold it to filterwarnings=error; here we need its output.
            warnings.simplefilter("ignore", RuntimeWarning)
            tracked = track_frames(clip.frames, mod, 20.0, PipelineOptions(seed=seed))
        tracked.extra.setdefault("start_frame", clip.truth.extra.get("start_frame"))
        tracked.extra.setdefault("end_frame", clip.truth.extra.get("end_frame"))
        shot, source = tracked, "pipeline"
    except Exception:  # noqa: BLE001 - another part's failure; its own tests report it
        pass
    d = shot_to_dict(shot)
    return d, shot_to_x3d(shot, mod), render_thumbnail(d), source


# The two shots the tests use: a three-ball carom shot (cheap to track) and a snooker shot with
# 20-odd balls, pots, events and a summary (the rich case for the viewer).
STANDARD = ((0, "carom"), (1, "snooker"))


def standard_shot(k: int) -> Tuple[Dict[str, Any], str, bytes, str]:
    """The k-th standard shot (k taken modulo 2)."""
    seed, modality = STANDARD[k % len(STANDARD)]
    return make_shot(seed, modality)
