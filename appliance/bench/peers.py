"""The peers molt is measured against: the OpenCV trackers the paper compared, and per-frame
circle detection with Hungarian association.

Each peer is initialised on the same balls as molt (ids, colours, centres, radii at the first
frame, as ``ShotPipeline.prepare`` found them) and returns a ``ShotTrack`` so the same metrics
apply. Bench-only: MOSSE, MedianFlow, Boosting and TLD live in ``cv2.legacy`` of
``opencv-contrib-python-headless`` 4.10 (the ``bench`` extra, installed by ``make bench-venv``),
which the box never installs; in the box's venv they are reported unavailable.
"""
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from molt_core.geometry import BaizeGeometry
from molt_core.metrics import linear_assignment
from molt_core.shot import BallTrack, ShotTrack

# name -> factory path (module attribute chain below cv2)
OPENCV_TRACKERS: Dict[str, Tuple[str, ...]] = {
    "CSRT": ("TrackerCSRT_create",),
    "KCF": ("TrackerKCF_create",),
    "MOSSE": ("legacy", "TrackerMOSSE_create"),
    "MedianFlow": ("legacy", "TrackerMedianFlow_create"),
    "MIL": ("TrackerMIL_create",),
    "Boosting": ("legacy", "TrackerBoosting_create"),
    "TLD": ("legacy", "TrackerTLD_create"),
}

# Side of each tracker's initial square, in ball diameters (plus 2 px). Correlation filters need
# background around the target: on the bare ball's square MOSSE reports failure on every frame
# and TLD wanders off. Chosen per tracker as the best of 1, 2, 2.5 and 3 on a moving-disc clip
# (molt_core.tracker.bench.disc_clip, carom, seed 4), never on the bench's own clips.
INIT_CONTEXT: Dict[str, float] = {"CSRT": 1.0, "KCF": 2.0, "MOSSE": 3.0, "MedianFlow": 1.0, "MIL": 2.0,
                                  "Boosting": 2.5, "TLD": 2.0}

InitBall = Tuple[str, str, float, float, float]  # id, colour, x_px, y_px, radius_px
_BIG = 1e9


def opencv_tracker_factory(name: str) -> Optional[Callable[[], object]]:
    """The constructor of an OpenCV tracker, or None when this OpenCV build lacks it.

    ValueError for a name that is not one of ``OPENCV_TRACKERS``."""
    if name not in OPENCV_TRACKERS:
        raise ValueError(f"unknown OpenCV tracker {name!r}; allowed: {', '.join(OPENCV_TRACKERS)}")
    obj: object = cv2
    for part in OPENCV_TRACKERS[name]:
        obj = getattr(obj, part, None)
        if obj is None:
            return None
    return obj  # type: ignore[return-value]


def available_opencv_trackers() -> List[str]:
    """The names of ``OPENCV_TRACKERS`` this cv2 build has, in the paper's order."""
    return [n for n in OPENCV_TRACKERS if opencv_tracker_factory(n) is not None]


def unavailable_reason(name: str) -> Optional[str]:
    """Why an OpenCV tracker cannot run here (None when it can)."""
    if opencv_tracker_factory(name) is not None:
        return None
    return (f"no cv2.{'.'.join(OPENCV_TRACKERS[name])} in OpenCV {cv2.__version__}; "
            f"`make bench` has it (opencv-contrib-python-headless 4.10)")


def _check_balls(balls: Sequence[InitBall], frames: Sequence[np.ndarray], first_frame: int) -> None:
    if not balls:
        raise ValueError("no balls to track (the peers are initialised on the balls molt was given)")
    if not (0 <= first_frame < len(frames)):
        raise ValueError(f"first_frame={first_frame} must be in [0, {len(frames) - 1}] for {len(frames)} frames")
    for b in balls:
        if len(b) != 5 or not (float(b[4]) > 0):
            raise ValueError(f"ball {b!r} must be (id, colour, x_px, y_px, radius_px > 0)")


def _shot_from_positions(template: ShotTrack, balls: Sequence[InitBall], frames_idx: np.ndarray,
                         pos: np.ndarray, geom: BaizeGeometry, method: str) -> ShotTrack:
    """pos: (n_balls, n_frames, 2) float64 px with NaN where the peer lost the ball."""
    out = []
    for k, (bid, colour, _x, _y, r) in enumerate(balls):
        ok = np.isfinite(pos[k, :, 0])
        xy = pos[k, ok]
        mm = geom.px_to_mm(xy) if len(xy) else np.zeros((0, 2))
        n = int(ok.sum())
        out.append(BallTrack(bid, colour, float(r), frames_idx[ok], xy, mm, np.zeros(n), np.zeros(n, bool)))
    return ShotTrack(template.modality, template.fps, template.frame_size, template.n_frames,
                     template.corners_px, template.size_mm, out, {"method": method})


def run_opencv_tracker(name: str, frames: Sequence[np.ndarray], first_frame: int, balls: Sequence[InitBall],
                       geom: BaizeGeometry, template: ShotTrack, context: Optional[float] = None) -> ShotTrack:
    """Track every ball with one OpenCV tracker per ball from ``first_frame`` on.

    frames: the clip's (h, w, 3) uint8 BGR frames (all of them; tracking starts at first_frame).
    balls: the reset list molt gets (centres and radii in px at first_frame); each tracker is
    initialised on a square centred on the ball, ``context`` diameters (default
    ``INIT_CONTEXT[name]``) plus 2 px on a side. A tracker that reports failure
    (or raises) leaves that frame missing for its ball; the box centre is the ball's position.
    template: a ShotTrack whose modality, fps, frame size, corners and table size are copied.
    RuntimeError when this OpenCV build lacks the tracker.
    """
    factory = opencv_tracker_factory(name)
    if factory is None:
        raise RuntimeError(unavailable_reason(name))
    _check_balls(balls, frames, first_frame)
    ctx = INIT_CONTEXT[name] if context is None else float(context)
    if not (0.5 <= ctx <= 10.0):
        raise ValueError(f"context={context} must be in [0.5, 10] ball diameters")
    n = len(frames) - first_frame
    pos = np.full((len(balls), n, 2), np.nan)
    trackers = []
    f0 = frames[first_frame]
    for k, (_bid, _c, x, y, r) in enumerate(balls):
        t = factory()
        side = max(4, int(round(2 * r * ctx + 2)))
        # pixels x0 .. x0 + side - 1 are centred on x0 + (side - 1) / 2 (pixel centres on integers)
        box = (int(round(x - (side - 1) / 2.0)), int(round(y - (side - 1) / 2.0)), side, side)
        try:
            t.init(f0, box)
        except cv2.error:
            t = None
        trackers.append(t)
        pos[k, 0] = (x, y)
    for i in range(1, n):
        img = frames[first_frame + i]
        for k, t in enumerate(trackers):
            if t is None:
                continue
            try:
                ok, box = t.update(img)
            except cv2.error:
                ok = False
            if ok:
                bx, by, bw, bh = box
                pos[k, i] = (bx + bw / 2.0 - 0.5, by + bh / 2.0 - 0.5)
    idx = np.arange(first_frame, len(frames), dtype=np.int64)
    return _shot_from_positions(template, balls, idx, pos, geom, name)


def hungarian(cost: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Minimum-cost assignment of an (n, m) finite cost matrix: (rows, cols) int64 index arrays.

    The project's own Hungarian method (``molt_core.metrics.linear_assignment``), so the peer
    runs in the box's venv too (no scipy)."""
    return linear_assignment(cost)


def run_circle_hungarian(frames: Sequence[np.ndarray], first_frame: int, balls: Sequence[InitBall],
                         geom: BaizeGeometry, modality, template: ShotTrack,
                         detect: Callable, gate_factor: float = 8.0) -> ShotTrack:
    """Per-frame circle detection, associated to the last known positions by Hungarian matching.

    ``detect(frame, geom, modality)`` returns detections with ``x_px``, ``y_px``, ``colour``
    (``molt_core.detect.detect_balls``). The assignment cost is the distance in px, forbidden
    across colours and beyond the gate: ``gate_factor`` radii, widened by that again for every
    frame the ball has been missing (a fast ball may jump far between frames). An unmatched ball
    has no position that frame. Returns a ShotTrack like ``run_opencv_tracker``.
    """
    if not (gate_factor > 0):
        raise ValueError(f"gate_factor={gate_factor} must be > 0")
    _check_balls(balls, frames, first_frame)
    n = len(frames) - first_frame
    pos = np.full((len(balls), n, 2), np.nan)
    last = np.array([[b[2], b[3]] for b in balls], float)
    colours = [b[1] for b in balls]
    radii = np.array([b[4] for b in balls], float)
    missed = np.zeros(len(balls))
    diag = float(np.hypot(*np.asarray(template.frame_size, float)))
    pos[:, 0] = last
    for i in range(1, n):
        dets = detect(frames[first_frame + i], geom, modality)
        matched = np.zeros(len(balls), bool)
        if dets:
            d_xy = np.array([[d.x_px, d.y_px] for d in dets], float)
            dist = np.linalg.norm(last[:, None, :] - d_xy[None, :, :], axis=2)
            same = np.array([[c == d.colour for d in dets] for c in colours])
            gate = np.minimum(gate_factor * radii * (1.0 + missed), diag)
            cost = np.where(same & (dist <= gate[:, None]), dist, _BIG)
            rows, cols = hungarian(cost)
            for r_, c_ in zip(rows, cols):
                if cost[r_, c_] < _BIG:
                    pos[r_, i] = d_xy[c_]
                    last[r_] = d_xy[c_]
                    matched[r_] = True
        missed = np.where(matched, 0.0, missed + 1.0)
    idx = np.arange(first_frame, len(frames), dtype=np.int64)
    return _shot_from_positions(template, balls, idx, pos, geom, "circle-hungarian")
