"""The tracker's parameters and its result type: ``MoltParams`` (validated up front, with the
paper-faithful and shipped factories), ``TrackArrays`` (one ball's track) and ``BallInit`` (a
ball the tracker is reset on). Shared by ``tracker.py`` and ``cores.py``."""
from dataclasses import dataclass, fields, replace
from typing import Tuple, Union

import numpy as np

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
    # noisy frames a streaked mover's from the middle of its streak: streak.py)
    # shipped-mode tunables (pixels at the frames' scale)
    narrow_radius_px: float = 3.0
    locked_radius_px: float = 1.0
    narrow_radius_per_speed: float = 0.35
    sigma_min_px: float = 1.5
    lock_tolerance_px: float = 0.35
    contact_margin_px: float = 3.0
    exposure_fraction: float = 0.5   # the shutter's share of the frame interval, as assumed
    exposure_measured: bool = True   # shipped, with blur_model: the fits' exposure (fit.py, streak.py) is then
    # measured from the movers' streaks (exposure.py), exposure_fraction until there is enough; the motion prior keeps it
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
