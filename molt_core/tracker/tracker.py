"""MOLT, the multi-object local trackers algorithm (paper Section 3.2): public API.

A small object driven once per frame (after Norfair)::

    params = MoltParams.shipped(modality, px_per_mm)   # or MoltParams.paper(...) for the baseline
    tr = MoltTracker(params, seed=0)
    tr.reset(frame_bgr, balls, geom, frame_index)      # balls: [(id, colour, x_px, y_px, radius_px)]
                                                       # (moving={id: (vx, vy)}: balls rolling already)
    for each later frame: tr.step(frame_bgr, frame_index)
    tracks = tr.result()                               # {ball id: TrackArrays}
    tr.quality()                                       # uncertain frames, swaps corrected, confidence

Two modes share the API. ``MoltParams.paper`` is the paper as written (``paper.py``), every
improvement off: it is the baseline, kept honest rather than good. ``MoltParams.shipped`` is the
tracker we ship (``shipped.py``, ``search.py``): the same populations with hard bodies, a
motion prior, sub-pixel centres, locks on still balls, pots from the path into a pocket,
recovery of lost balls, and centres reported from a circle fitted to each ball's silhouette
(``fit.py``); each improvement has its own flag so its effect can be measured.

Pixels are source-frame pixels of the (undistorted) frames the caller passes; (0, 0) is the
centre of the top-left pixel. Distances named ``_px`` are pixels, ``_mm`` table millimetres.
"""
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from molt_core.geometry import BaizeGeometry
from molt_core.tracker import net
from molt_core.tracker.cores import PaperCore, ShippedCore
from molt_core.tracker.params import BallInit, MoltParams, TrackArrays


def check_balls(balls: Sequence[BallInit], frame_size: Tuple[int, int]) -> List[BallInit]:
    """Validate reset balls: unique ids, finite centres inside the frame, radius in [1, 200] px."""
    w, h = frame_size
    out: List[BallInit] = []
    seen = set()
    if len(balls) == 0:
        raise ValueError("reset: balls is empty; at least one ball is needed")
    for i, b in enumerate(balls):
        if len(b) != 5:
            raise ValueError(f"reset: balls[{i}]={b!r} must be (id, colour, x_px, y_px, radius_px)")
        bid, colour, x, y, r = b
        if not isinstance(bid, str) or not bid:
            raise ValueError(f"reset: balls[{i}] id {bid!r} must be a non-empty string")
        if bid in seen:
            raise ValueError(f"reset: ball id {bid!r} appears twice")
        seen.add(bid)
        x, y, r = float(x), float(y), float(r)
        if not (np.isfinite(x) and np.isfinite(y) and -0.5 <= x <= w - 0.5 and -0.5 <= y <= h - 0.5):
            raise ValueError(f"reset: ball {bid!r} centre ({x}, {y}) is outside the {w}x{h} frame")
        if not (1.0 <= r <= 200.0):
            raise ValueError(f"reset: ball {bid!r} radius_px={r} must be in [1, 200]")
        out.append((bid, str(colour), x, y, r))
    return out


def check_moving(moving: Optional[Mapping[str, Tuple[float, float]]], balls: Sequence[BallInit],
                 frame_size: Tuple[int, int]) -> Dict[str, Tuple[float, float]]:
    """Validate reset velocities: {ball id: (vx, vy) px per frame}, ids among ``balls``, finite,
    no faster than the frame's longer side a frame. None is no ball moving ({})."""
    if moving is None:
        return {}
    if not isinstance(moving, Mapping):
        raise ValueError("reset: moving must be a mapping of ball id to (vx, vy) px/frame, "
                         f"got {type(moving).__name__}")
    ids = {b[0] for b in balls}
    limit = float(max(frame_size))
    out: Dict[str, Tuple[float, float]] = {}
    for bid, v in moving.items():
        if bid not in ids:
            raise ValueError(f"reset: moving names ball {bid!r}, which is not among the balls {sorted(ids)}")
        try:
            vx, vy = (float(c) for c in v)
        except (TypeError, ValueError):
            raise ValueError(f"reset: moving[{bid!r}]={v!r} must be (vx, vy) px/frame") from None
        if not (np.isfinite(vx) and np.isfinite(vy)) or np.hypot(vx, vy) > limit:
            raise ValueError(f"reset: moving[{bid!r}]=({vx}, {vy}) px/frame must be finite and at most {limit:g} "
                             "px/frame (the frame's longer side)")
        out[bid] = (vx, vy)
    return out


def check_frame(frame: np.ndarray, expect: Optional[Tuple[int, int]] = None) -> np.ndarray:
    """A (H, W, 3) uint8 BGR frame, made C-contiguous; raises ValueError naming the problem."""
    if not isinstance(frame, np.ndarray) or frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        desc = f"{frame.shape} {frame.dtype}" if isinstance(frame, np.ndarray) else type(frame).__name__
        raise ValueError(f"frame must be an (H, W, 3) uint8 BGR image, got {desc}")
    if frame.shape[0] < 8 or frame.shape[1] < 8:
        raise ValueError(f"frame {frame.shape[1]}x{frame.shape[0]} is too small (at least 8x8)")
    if expect is not None and (frame.shape[1], frame.shape[0]) != tuple(expect):
        raise ValueError(f"frame is {frame.shape[1]}x{frame.shape[0]}, the tracker was reset on {expect[0]}x{expect[1]}")
    return np.ascontiguousarray(frame)


class MoltTracker:
    """MOLT driven once per frame. Deterministic for a given seed (same frames, same result)."""

    def __init__(self, params: MoltParams, seed: int = 0) -> None:
        if not isinstance(params, MoltParams):
            raise ValueError(f"params must be a MoltParams, got {type(params).__name__}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not (0 <= int(seed) < 2 ** 63):
            raise ValueError(f"seed={seed!r} must be an integer in [0, 2^63)")
        self.params = params
        self.seed = int(seed)
        self._core = None

    def reset(self, frame_bgr: np.ndarray, balls: Sequence[BallInit], geom: BaizeGeometry, frame_index: int,
              moving: Optional[Mapping[str, Tuple[float, float]]] = None) -> None:
        """Start a shot: build every ball's model and population on this frame (MOLT Init_Structure).

        frame_bgr: (H, W, 3) uint8. balls: [(id, colour, x_px, y_px, radius_px)], ids unique.
        geom: the baize (its corners give the pockets and the mm mapping). frame_index: int >= 0.
        moving: {ball id: (vx, vy) px per frame} of the balls already rolling on this frame (a
        recording cut in mid-shot), or None: every ball is at rest (a shot filmed from before
        the strike). The shipped tracker starts those balls unlocked, their motion prior seeded
        with the velocity; every other ball is locked where it rests. The paper-faithful tracker
        ignores it (the paper's trackers start on every ball with no motion).
        """
        frame = check_frame(frame_bgr)
        size = (frame.shape[1], frame.shape[0])
        checked = check_balls(balls, size)
        rolling = check_moving(moving, checked, size)
        if not isinstance(geom, BaizeGeometry):
            raise ValueError(f"geom must be a BaizeGeometry, got {type(geom).__name__}")
        _check_index(frame_index, None)
        if self.params.paper_faithful:
            self._core = PaperCore(self.params, self.seed, frame, checked, geom)
        else:
            self._core = ShippedCore(self.params, self.seed, frame, checked, geom, rolling)
        self._core.record(int(frame_index))

    def step(self, frame_bgr: np.ndarray, frame_index: int) -> None:
        """Track one more frame; frame_index must increase (gaps mean dropped frames)."""
        core = self._need()
        frame = check_frame(frame_bgr, core.frame_size)
        _check_index(frame_index, core.frames[-1])
        core.step(frame, int(frame_index) - core.frames[-1])
        core.record(int(frame_index))

    @property
    def noise_free(self) -> Optional[bool]:
        """Whether the frames are noise-free (a clean render: the first step's frame differs from
        the reset still by at most FIT_SHARP_NOISE grey levels rms), as the shipped tracker
        measured on its first step; None before that step and for the paper-faithful tracker."""
        rms = getattr(self._need(), "sharp_rms", None)
        return None if rms is None else bool(rms > 0.0)

    @property
    def exposure_fraction(self) -> Optional[float]:
        """The shutter's share of the frame interval the shipped tracker's fits take: the
        assumption (MoltParams.exposure_fraction) or, once the movers' streaks measured it off
        that, the measurement (exposure.py); None for the paper-faithful tracker."""
        expo = getattr(self._need(), "expo", None)
        return None if expo is None else float(expo.value)

    def lost(self) -> List[str]:
        """Ids of the balls the safety net may place (``recover``): on the table and unseen for a
        few frames, not in a pocket's mouth or held at a lock, or potted a moment ago; [] for the
        paper-faithful tracker."""
        core = self._need()
        if self.params.paper_faithful:
            return []
        return [core.ids[b] for b in np.flatnonzero(net.lost_balls(core) | net.potted_recent(core))]

    def recover(self, frame_bgr: np.ndarray, detections: Sequence[Tuple[str, float, float, Tuple[Tuple[str, float], ...]]]
                ) -> List[Tuple[str, float, float]]:
        """The safety net (``net.py``): lost balls put on this frame's global
        detections of their colour that no ball seen explains, nearest their last sighting first.

        frame_bgr: the frame last passed to ``step`` (or ``reset``). detections: (colour, x_px,
        y_px, ((colour, share), ...) votes) over the whole table, e.g. from ``detect_balls``.
        Returns (ball id, x_px, y_px) of the balls placed; this frame's positions of them are
        corrected to the sighting. The paper-faithful tracker places none."""
        core = self._need()
        frame = check_frame(frame_bgr, core.frame_size)
        if self.params.paper_faithful:
            return []
        checked = []
        for i, d in enumerate(detections):
            try:
                colour, x, y, votes = d
                x, y = float(x), float(y)
                votes = tuple((str(c), float(v)) for c, v in votes)
            except (TypeError, ValueError):
                raise ValueError(f"recover: detections[{i}]={d!r} must be (colour, x_px, y_px, votes)") from None
            if not (np.isfinite(x) and np.isfinite(y)):
                raise ValueError(f"recover: detections[{i}] centre ({x}, {y}) must be finite")
            checked.append((str(colour), x, y, votes))
        return net.recover(core, frame, checked)

    def result(self) -> Dict[str, TrackArrays]:
        """Every ball's track since the reset, keyed by ball id (see TrackArrays)."""
        return self._need().result()

    def latest(self, back: int = 0) -> Tuple[int, np.ndarray]:
        """(frame index, (n_balls, 4) float64 x_px, y_px, potted, uncertain) as reported on the
        ``back``-th most recent tracked frame (0: the last one; clamped to the reset frame), in
        the order of the reset's balls. Cheap (no track assembly): for deciding, frame by frame,
        whether the balls still roll. Pots are not back-dated here (``result`` does that)."""
        frame, block = self._need().latest(back)
        return frame, np.array(block[:, [0, 1, 3, 4]], dtype=np.float64)

    @property
    def ball_ids(self) -> List[str]:
        """The tracked balls' ids, in the reset's order (the rows of ``latest``)."""
        return list(self._need().ids)

    def quality(self) -> dict:
        """{"uncertain_frames": {id: [frame, ...]}, "swaps_corrected": int, "lost_recovered": int,
        "confidence": float in [0, 1], "mode": "paper" | "shipped"}."""
        return self._need().quality()

    def _need(self):
        if self._core is None:
            raise RuntimeError("MoltTracker: call reset(frame, balls, geom, frame_index) first")
        return self._core


def _check_index(frame_index, last: Optional[int]) -> None:
    if isinstance(frame_index, bool) or not isinstance(frame_index, (int, np.integer)) or frame_index < 0:
        raise ValueError(f"frame_index={frame_index!r} must be an integer >= 0")
    if last is not None and frame_index <= last:
        raise ValueError(f"frame_index={frame_index} must be greater than the previous frame's ({last})")
