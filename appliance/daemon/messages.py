"""What the frame loop and the tracking thread send each other (appliance.daemon.tracking).

Results, on ``TrackingWorker.results``: ``TableFound`` after a table detection or at the end of
a shot (the carried state), ``TableFailed``, ``WarmedUp``, ``ShotSaved``, ``ShotCompleted``,
``HandMoved`` and ``ShotFailed``. Messages, on the worker's ring: the private ``_Configure``,
``_Table``, ``_Start``, ``_End`` and ``_Settling``.
"""
from dataclasses import dataclass, field
from typing import Any, List, Optional, Tuple

import numpy as np

from appliance.store.record import ShotMeta
from molt_core.geometry import BaizeGeometry
from molt_core.table import Modality


@dataclass
class TableFound:
    """The settled table found on one still frame: the baize and every ball (source pixels).

    carried: the state the last shot ended in (the tracker's balls, checked against a detection
    on the frame the balls stopped on), not a detection on an empty still table."""

    frame_index: int
    image: np.ndarray
    geometry: BaizeGeometry
    balls: List[Tuple[str, str, float, float, float]]  # (id, colour, x_px, y_px, radius_px)
    seconds: float = 0.0
    carried: bool = False


@dataclass
class TableFailed:
    frame_index: int
    reason: str


@dataclass
class ShotSaved:
    shot_id: str
    meta: ShotMeta
    latency_s: Optional[float]  # from the end decision to the store listing it
    n_balls: int = 0
    partial: bool = False       # stored before its analysis finished (a ShotCompleted follows)


@dataclass
class ShotCompleted:
    """A shot stored partial was completed in place: its analysis state ("complete", or
    "failed": kept raw) and the analysis' seconds."""

    shot_id: str
    state: str
    analysis_s: Optional[float]


@dataclass
class WarmedUp:
    """The first table state was also run through a still dry shot (kernels loaded)."""

    seconds: float


@dataclass
class HandMoved:
    """What looked like a shot had no ball rolling on its own (a hand moved a ball, an arm
    swept over the table): nothing is stored; the table state is taken where the balls are."""

    meta: ShotMeta


@dataclass
class OverrunEnded:
    """The motion after a shot cut at ``[shot] max_shot_s`` came to rest (or was cut again):
    followed only to carry the table state over, nothing is stored."""

    meta: ShotMeta


@dataclass
class ShotFailed:
    meta: Optional[ShotMeta]
    reason: str
    disk_full: bool = False


@dataclass
class _Configure:
    modality: Modality
    fps: float
    frame_size: Tuple[int, int]
    corners_px: Optional[Any] = None


@dataclass
class _Table:
    frame: Any
    refind_baize: bool = False
    still: bool = True  # taken on a still table (no player over it)


@dataclass
class _Start:
    frames: List[Any] = field(default_factory=list)
    start_frame: Optional[int] = None  # the shot detector's start (the tracker may find it earlier)


@dataclass
class _End:
    meta: ShotMeta
    frame: Any = None  # the frame the balls stopped on: the next table state is checked on it


@dataclass
class _Settling:
    """Every ball looks still: the shot probably ends at end_frame (if the balls stay still)."""

    end_frame: int = -1


_NO_MOTION = (np.zeros(0), np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool))  # tracking, and no ball has moved yet


def table_found_from(pipeline: Any, prepared: Any, frame: Any, seconds: float, carried: bool = False) -> TableFound:
    """Read the baize and balls a ``ShotPipeline.prepare`` found (its return value or attributes)."""
    src = prepared if prepared is not None else pipeline
    geom = None
    for name in ("geometry", "geom", "baize"):
        geom = getattr(src, name, None) or getattr(pipeline, name, None)
        if isinstance(geom, BaizeGeometry):
            break
    if not isinstance(geom, BaizeGeometry):
        raise RuntimeError("ShotPipeline.prepare gave no BaizeGeometry (looked for geometry/geom/baize)")
    balls = getattr(src, "balls", None)
    if balls is None:
        balls = getattr(pipeline, "balls", None)
    if balls is None:
        raise RuntimeError("ShotPipeline.prepare gave no balls")
    lens = getattr(pipeline, "lens", None)
    if lens is not None:  # the pipeline works in undistorted pixels; the frame loop in source pixels
        geom = BaizeGeometry(tuple(map(tuple, lens.distort_points(geom.corners()).tolist())), geom.size_mm,
                             geom.confidence)
    out = []
    for b in balls:
        if isinstance(b, (tuple, list)):
            bid, colour, x, y, r = b[:5]
        else:
            bid, colour = getattr(b, "id", "?"), getattr(b, "colour", "?")
            x, y, r = b.x_px, b.y_px, b.radius_px
        if lens is not None:
            x, y = lens.distort_points(np.array([[x, y]], np.float64))[0]
        out.append((str(bid), str(colour), float(x), float(y), float(r)))
    return TableFound(int(frame.index), frame.image, geom, out, seconds, carried)
