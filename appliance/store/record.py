"""What a finished shot becomes on disk: the shot.json dict, its X3D and its thumbnail, saved.

``shot.json`` is molt-shot/1 (``molt_core.shot.shot_to_dict``) plus what the box knows about the
shot: ``start_frame`` and ``end_frame`` (source frame indices of the first frame with a ball
moving and the first with every ball still again), wall-clock start and end, why it ended, the
source, and a ``quality`` block (the tracker's own plus the frames the box dropped). A shot cut
at the store's limit (``end_reason`` "max_duration") also has ``cut``: ``limit_s`` (the
``[shot] max_shot_s`` it was cut at), ``at_frame`` and a ``reason`` a person can read.
"""
import datetime as _dt
import time
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple

from molt_core.shot import ShotTrack, shot_to_dict
from molt_core.table import Modality

END_REASONS = ("still", "max_duration", "camera_lost", "end_of_stream", "stopped")


@dataclass
class ShotMeta:
    """The box's facts about one shot. Times are Unix seconds (wall clock)."""

    start_frame: int
    end_frame: int
    wall_start: float
    wall_end: float
    end_reason: str = "still"
    source: Optional[str] = None
    frames_dropped: int = 0
    frames_tracked: int = 0
    declared_monotonic: Optional[float] = None  # when the end was decided (for latency)
    first_tracked_frame: Optional[int] = None   # the still frame the saved track starts on (None: the first tracked)
    free_roll_frames: Optional[int] = None      # frames running the picture showed a ball rolling clear of any arm (None: not measured)
    max_shot_s: Optional[float] = None          # the limit a shot ended "max_duration" was cut at
    overrun: bool = False                       # the motion after a cut at the limit: followed to the stop, never stored
    extra: Dict[str, Any] = field(default_factory=dict)
    # seconds from the end decision to each step (tracked, finish_started, reconstructed), for the log
    timings: Dict[str, Optional[float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.end_reason not in END_REASONS:
            raise ValueError(f"ShotMeta.end_reason={self.end_reason!r} not one of {END_REASONS}")
        if self.end_frame < self.start_frame:
            raise ValueError(f"ShotMeta: end_frame={self.end_frame} is before start_frame={self.start_frame}")


def _iso(t: float) -> str:
    return _dt.datetime.fromtimestamp(t, tz=_dt.timezone.utc).isoformat(timespec="milliseconds").replace("+00:00", "Z")


def shot_record(shot: ShotTrack, meta: ShotMeta) -> Dict[str, Any]:
    """The shot.json dict: molt-shot/1 of ``shot`` plus the box's facts (see module docstring)."""
    d = shot_to_dict(shot)
    quality = dict(d.get("quality") or {}) if isinstance(d.get("quality"), dict) else {}
    quality.update({"frames_dropped": int(meta.frames_dropped), "frames_tracked": int(meta.frames_tracked),
                    "complete": meta.end_reason in ("still",)})
    d.update({
        "start_frame": int(meta.start_frame),
        "end_frame": int(meta.end_frame),
        "wall_start": round(float(meta.wall_start), 3),
        "wall_end": round(float(meta.wall_end), 3),
        "started_at": _iso(meta.wall_start),
        "ended_at": _iso(meta.wall_end),
        "end_reason": meta.end_reason,
        "quality": quality,
    })
    if meta.end_reason == "max_duration":
        # the balls were still moving when the shot reached the store's limit: what is stored
        # stops there (the viewer and the listing say so)
        d["cut"] = {"limit_s": None if meta.max_shot_s is None else round(float(meta.max_shot_s), 3),
                    "at_frame": int(meta.end_frame), "reason": "the balls were still moving at the store's limit "
                                                              "([shot] max_shot_s)"}
    if meta.source:
        d["source"] = meta.source
    for k, v in meta.extra.items():
        d.setdefault(k, v)
    return d


def shot_files(shot: ShotTrack, modality: Modality, meta: ShotMeta,
               replay: Optional[ShotTrack] = None) -> Tuple[Dict[str, Any], str, bytes]:
    """(shot.json dict, shot.x3d text, thumbnail PNG bytes) of a shot; replay: the track the
    X3D animates (the smoothed track), default ``shot``."""
    from appliance.store.table_facts import add_table_facts
    from appliance.store.thumbnail import render_thumbnail
    from molt_core.x3d import shot_to_x3d

    record = add_table_facts(shot_record(shot, meta), modality)
    x3d = shot_to_x3d(replay if replay is not None else shot, modality)
    return record, x3d, render_thumbnail(record)


def save_shot(store: Any, shot: ShotTrack, modality: Modality, meta: ShotMeta,
              replay: Optional[ShotTrack] = None) -> str:
    """Build shot.json, shot.x3d and the thumbnail and save them atomically; returns the shot id.

    replay: the track the X3D animates (the pipeline's smoothed track), default ``shot``.
    Raises what ``ShotStore.save`` raises (StoreFullError on a full disk: nothing is left behind).
    """
    record, x3d, png = shot_files(shot, modality, meta, replay)
    return store.save(record, x3d, png, created_at=meta.wall_start if meta.wall_start > 0 else time.time())


def update_shot(store: Any, shot_id: str, shot: ShotTrack, modality: Modality, meta: ShotMeta,
                replay: Optional[ShotTrack] = None) -> Dict[str, Any]:
    """Replace stored shot ``shot_id`` by this version, in place (``ShotStore.update``)."""
    record, x3d, png = shot_files(shot, modality, meta, replay)
    return store.update(shot_id, record, x3d, png)
