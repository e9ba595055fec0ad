"""MOLT, the multi-object local trackers algorithm (paper Section 3.2): public API.

A small object driven once per frame (after Norfair)::

    params = MoltParams.shipped(modality, px_per_mm)   # or MoltParams.paper(...) for the baseline
    tr = MoltTracker(params, seed=0)
    tr.reset(frame_bgr, balls, geom, frame_index)      # balls: [(id, colour, x_px, y_px, radius_px)]
                                                       # (moving={id: (vx, vy)}: balls rolling already)
    for each later frame: tr.step(frame_bgr, frame_index)
    tracks = tr.result()                               # {ball id: TrackArrays}
    tr.quality()                                       # uncertain frames, swaps corrected, confidence

Two modes share the API. ``MoltParams.paper`` is the paper as written (``molt_paper``), every
improvement off: it is the baseline, kept honest rather than good. ``MoltParams.shipped`` is the
tracker we ship (``molt_shipped``, ``molt_search``): the same populations with hard bodies, a
motion prior, sub-pixel centres, locks on still balls, pots from the path into a pocket,
recovery of lost balls, and centres reported from a circle fitted to each ball's silhouette
(``molt_fit``); each improvement has its own flag so its effect can be measured.

Pixels are source-frame pixels of the (undistorted) frames the caller passes; (0, 0) is the
centre of the top-left pixel. Distances named ``_px`` are pixels, ``_mm`` table millimetres.
"""
from dataclasses import dataclass, fields, replace
from typing import Dict, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from molt_core.geometry import BaizeGeometry
from molt_core.table import CUE_BALL_ID, Modality, modality_preset

PAPER_PX_PER_MM = 525.0 / 1853.0  # the paper's camera: 525 px focal length, 1853 mm above the baize
PAPER_CUE_TRACKERS = 2000
PAPER_OTHER_TRACKERS = 400
PAPER_CUE_RADIUS_PX = 100.0   # at the paper's scale
PAPER_OTHER_RADIUS_PX = 80.0
MAX_TRACKERS = 20000
IMPROVEMENTS = ("hard_bodies", "motion_prior", "blur_model", "subpixel", "still_lock", "pot_from_path", "recovery",
                "circle_fit")


@dataclass(frozen=True)
class TrackArrays:
    """One ball's track: frames (N,) int64 source frame indices; xy_px (N, 2) float64 centres
    (mid-exposure); z_mm (N,) float64 height of the centre relative to resting on the baize (0 on
    the table, negative while sinking into a pocket); potted (N,) bool; uncertain (N,) bool: the
    ball was not seen (occluded, lost) and the position is held or interpolated."""

    id: str
    colour: str
    radius_px: float
    frames: np.ndarray
    xy_px: np.ndarray
    z_mm: np.ndarray
    potted: np.ndarray
    uncertain: np.ndarray


def _resolve_modality(modality: Union[Modality, str]) -> Modality:
    if isinstance(modality, Modality):
        return modality
    if isinstance(modality, str):
        return modality_preset(modality)
    raise ValueError(f"modality must be a Modality or a preset name, got {type(modality).__name__}")


@dataclass(frozen=True)
class MoltParams:
    """Everything the tracker needs besides the frames, validated up front.

    Pixel values are at the frames' scale (the factories scale the paper's 640x480 figures by
    ``px_per_mm / PAPER_PX_PER_MM``). Tracker counts and exploration radii are per ball: the cue
    ball (id ``white``) takes the ``cue_`` values, every other ball the ``other_`` ones, and
    ``per_ball`` entries ``(id, trackers, exploration_radius_px)`` override both.
    """

    modality: str
    px_per_mm: float
    table_size_mm: Tuple[float, float] = (1854.0, 935.0)
    pockets_mm: Tuple[Tuple[float, float, float], ...] = ()   # (x_mm, y_mm, radius_mm) pocket mouths
    ball_diameter_mm: Tuple[Tuple[str, float], ...] = ()       # by ball id; others from radius_px
    cue_trackers: int = PAPER_CUE_TRACKERS
    other_trackers: int = PAPER_OTHER_TRACKERS
    cue_exploration_radius_px: float = PAPER_CUE_RADIUS_PX
    other_exploration_radius_px: float = PAPER_OTHER_RADIUS_PX
    per_ball: Tuple[Tuple[str, int, float], ...] = ()
    alpha: float = 0.5
    paper_faithful: bool = False
    hard_bodies: bool = True
    motion_prior: bool = True
    blur_model: bool = True
    subpixel: bool = True
    still_lock: bool = True
    pot_from_path: bool = True
    recovery: bool = True
    circle_fit: bool = True   # reported centres from a sub-pixel fit to the ball's silhouette (with blur_model, on
    # noisy frames a streaked mover's from the middle of its streak: molt_streak)
    # shipped-mode tunables (pixels at the frames' scale)
    narrow_radius_px: float = 3.0
    locked_radius_px: float = 1.0
    narrow_radius_per_speed: float = 0.35
    sigma_min_px: float = 1.5
    lock_tolerance_px: float = 0.35
    contact_margin_px: float = 3.0
    exposure_fraction: float = 0.5   # the shutter's share of the frame interval, as assumed
    exposure_measured: bool = True   # shipped, with blur_model: the fits' exposure (molt_fit, molt_streak) is then
    # measured from the movers' streaks (molt_expo), exposure_fraction until there is enough; the motion prior keeps it
    h_found: float = 0.6
    h_lost: float = 0.5
    blur_weight: float = 0.8
    foreground_threshold: float = 20.0
    pot_confirm_frames: int = 2
    lost_wide_frames: int = 3
    recovery_growth: float = 0.5

    def __post_init__(self) -> None:
        def rng(name, lo, hi):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not (lo <= v <= hi):
                raise ValueError(f"MoltParams.{name}={v!r} must be a number in [{lo}, {hi}]")
        if not isinstance(self.modality, str) or not self.modality:
            raise ValueError(f"MoltParams.modality={self.modality!r} must be a non-empty name")
        rng("px_per_mm", 0.01, 50.0)
        for name in ("cue_trackers", "other_trackers"):
            rng(name, 3, MAX_TRACKERS)
            if int(getattr(self, name)) != getattr(self, name):
                raise ValueError(f"MoltParams.{name}={getattr(self, name)!r} must be an integer")
        for name in ("cue_exploration_radius_px", "other_exploration_radius_px"):
            rng(name, 1.0, 2000.0)
        rng("alpha", 0.0, 1.0)
        rng("narrow_radius_px", 0.5, 200.0)
        rng("locked_radius_px", 0.5, 200.0)
        rng("narrow_radius_per_speed", 0.0, 5.0)
        rng("sigma_min_px", 0.1, 100.0)
        rng("lock_tolerance_px", 0.0, 10.0)
        rng("contact_margin_px", 0.0, 100.0)
        rng("exposure_fraction", 0.0, 1.0)
        rng("h_found", 0.0, 1.0)
        rng("h_lost", 0.0, 1.0)
        rng("blur_weight", 0.0, 1.0)
        rng("foreground_threshold", 1.0, 255.0)
        rng("pot_confirm_frames", 1, 100)
        rng("lost_wide_frames", 1, 1000)
        rng("recovery_growth", 0.0, 10.0)
        if len(self.table_size_mm) != 2 or not (100.0 <= self.table_size_mm[1] <= self.table_size_mm[0] <= 10000.0):
            raise ValueError(f"MoltParams.table_size_mm={self.table_size_mm!r} must be (length, width), 100 <= width <= length <= 10000")
        for p in self.pockets_mm:
            if len(p) != 3 or not (0.0 < p[2] <= 400.0):
                raise ValueError(f"MoltParams.pockets_mm entry {p!r} must be (x_mm, y_mm, radius_mm) with radius in (0, 400]")
        for entry in self.per_ball:
            if len(entry) != 3 or not (3 <= entry[1] <= MAX_TRACKERS) or not (1.0 <= entry[2] <= 2000.0):
                raise ValueError(f"MoltParams.per_ball entry {entry!r} must be (id, trackers in [3, {MAX_TRACKERS}], "
                                 "exploration_radius_px in [1, 2000])")
        for entry in self.ball_diameter_mm:
            if len(entry) != 2 or not (5.0 <= entry[1] <= 200.0):
                raise ValueError(f"MoltParams.ball_diameter_mm entry {entry!r} must be (id, diameter in [5, 200] mm)")
        if self.paper_faithful and any(getattr(self, n) for n in IMPROVEMENTS):
            on = [n for n in IMPROVEMENTS if getattr(self, n)]
            raise ValueError(f"MoltParams: paper_faithful=True runs the paper as written; turn off {', '.join(on)}")

    # ------------------------------------------------------------------ factories
    @classmethod
    def _base(cls, modality: Union[Modality, str], px_per_mm: float, **changes) -> "MoltParams":
        m = _resolve_modality(modality)
        try:
            scale = float(px_per_mm) / PAPER_PX_PER_MM
        except (TypeError, ValueError):
            raise ValueError(f"MoltParams: px_per_mm={px_per_mm!r} must be a number in [0.01, 50]") from None
        if not (0.01 <= float(px_per_mm) <= 50.0):
            raise ValueError(f"MoltParams: px_per_mm={px_per_mm!r} must be a number in [0.01, 50]")
        base = dict(
            modality=m.name, px_per_mm=float(px_per_mm),
            table_size_mm=(float(m.table.length_mm), float(m.table.width_mm)),
            pockets_mm=tuple((float(p.centre_mm[0]), float(p.centre_mm[1]), float(p.radius_mm)) for p in m.table.pockets()),
            ball_diameter_mm=tuple((b.id, 2.0 * float(b.radius_mm)) for b in m.balls),
            cue_exploration_radius_px=PAPER_CUE_RADIUS_PX * scale,
            other_exploration_radius_px=PAPER_OTHER_RADIUS_PX * scale,
            narrow_radius_px=max(3.0 * scale, 1.0), locked_radius_px=max(1.0 * scale, 0.5),
            sigma_min_px=max(1.5 * scale, 0.3),
            lock_tolerance_px=0.35 * scale, contact_margin_px=3.0 * scale,
        )
        base.update(changes)
        return cls(**base)

    @classmethod
    def paper(cls, modality: Union[Modality, str], px_per_mm: float, **changes) -> "MoltParams":
        """The paper as written (Procedures 3-7), every improvement off.

        Defaults: 2000 trackers within 100 px for the cue ball, 400 within 80 px for the others,
        alpha 0.5, the radii scaled from the paper's 640x480 (0.2833 px/mm) to ``px_per_mm``.
        ``changes`` override fields (e.g. ``cue_trackers=500``).
        """
        off = {n: False for n in IMPROVEMENTS}
        off.update(changes)
        return cls._base(modality, px_per_mm, paper_faithful=True, **off)

    @classmethod
    def shipped(cls, modality: Union[Modality, str], px_per_mm: float, **changes) -> "MoltParams":
        """MOLT as shipped: the paper's populations plus every improvement (see the module doc)."""
        return cls._base(modality, px_per_mm, paper_faithful=False, **changes)

    def with_changes(self, **changes) -> "MoltParams":
        """A copy with some fields changed (validated again)."""
        names = {f.name for f in fields(self)}
        bad = sorted(set(changes) - names)
        if bad:
            raise ValueError(f"MoltParams has no field(s) {', '.join(bad)}")
        return replace(self, **changes)

    def trackers_for(self, ball_id: str) -> Tuple[int, float]:
        """(number of trackers, exploration radius px) of a ball."""
        for bid, n, r in self.per_ball:
            if bid == ball_id:
                return int(n), float(r)
        if ball_id == CUE_BALL_ID:
            return int(self.cue_trackers), float(self.cue_exploration_radius_px)
        return int(self.other_trackers), float(self.other_exploration_radius_px)

    def diameter_mm_for(self, ball_id: str, radius_px: float) -> float:
        for bid, d in self.ball_diameter_mm:
            if bid == ball_id:
                return float(d)
        return 2.0 * float(radius_px) / self.px_per_mm


BallInit = Tuple[str, str, float, float, float]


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
            from molt_core.molt_cores import PaperCore
            self._core = PaperCore(self.params, self.seed, frame, checked, geom)
        else:
            from molt_core.molt_cores import ShippedCore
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
        that, the measurement (molt_expo); None for the paper-faithful tracker."""
        expo = getattr(self._need(), "expo", None)
        return None if expo is None else float(expo.value)

    def lost(self) -> List[str]:
        """Ids of the balls the safety net may place (``recover``): on the table and unseen for a
        few frames, not in a pocket's mouth or held at a lock, or potted a moment ago; [] for the
        paper-faithful tracker."""
        core = self._need()
        if self.params.paper_faithful:
            return []
        from molt_core.molt_net import lost_balls, potted_recent
        return [core.ids[b] for b in np.flatnonzero(lost_balls(core) | potted_recent(core))]

    def recover(self, frame_bgr: np.ndarray, detections: Sequence[Tuple[str, float, float, Tuple[Tuple[str, float], ...]]]
                ) -> List[Tuple[str, float, float]]:
        """The safety net (``molt_core.molt_net``): lost balls put on this frame's global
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
        from molt_core.molt_net import recover
        return recover(core, frame, checked)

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
