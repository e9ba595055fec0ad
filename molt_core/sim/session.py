"""Rendered shots and sessions with exact ground truth: the simulator's public API.

    clip = simulate_shot("snooker", seed=3, tier="realistic")       # one shot, ~1 s still either side
    session = simulate_session("blackball", seed=1, shots=3)         # shots, stills, lights, idle arm

Frame i's exposure is centred on t = i / fps. Everything is deterministic for (modality,
seed, tier, frame_size, fps).
"""
import numbers
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Tuple, Union

import numpy as np

from molt_core.shot import ShotTrack
from molt_core.sim.club import ClubOptions, ClubPlanner
from molt_core.sim.looks import draw_look
from molt_core.sim.render import SceneRenderer
from molt_core.sim.tiers import TIERS, TierParams, tier_params
from molt_core.sim.timeline import World
from molt_core.sim.truth import build_truth, shot_bounds
from molt_core.table import MODALITIES, Modality, modality_preset

MAX_SUBSAMPLES = 40


@dataclass
class SimClip:
    """One rendered shot: frames (list of (h, w, 3) uint8 BGR) and its truth (ShotTrack with
    extra events, start_frame, end_frame, sim)."""

    frames: List[np.ndarray]
    truth: ShotTrack
    fps: float
    frame_size: Tuple[int, int]


@dataclass
class SimSession:
    """A rendered session: frames, one truth per shot (session frame indices), and the
    disturbances that are not shots (lights, idle arm, balls put back on the table)."""

    frames: List[np.ndarray]
    shots: List[ShotTrack]
    disturbances: List[dict]
    fps: float
    frame_size: Tuple[int, int]
    extra: Dict = field(default_factory=dict)


def resolve_modality(modality: Union[str, Modality]) -> Modality:
    if isinstance(modality, Modality):
        return modality
    if modality not in MODALITIES:
        raise ValueError(f"unknown modality {modality!r}; allowed: {', '.join(MODALITIES)}")
    return modality_preset(modality)


def check_args(seed: int, tier: str, frame_size: Tuple[int, int], fps: float) -> TierParams:
    """Validate the common arguments; ValueError naming the argument and its allowed range."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not (0 <= int(seed) < 2 ** 63):
        raise ValueError(f"seed={seed!r} must be an integer in [0, 2**63)")
    if tier not in TIERS:
        raise ValueError(f"unknown tier {tier!r}; allowed: {', '.join(TIERS)}")
    try:
        w, h = int(frame_size[0]), int(frame_size[1])
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"frame_size={frame_size!r} must be (width, height) in pixels") from None
    if not (64 <= w <= 8192 and 48 <= h <= 8192):
        raise ValueError(f"frame_size={frame_size!r} must be within [64, 8192] x [48, 8192] px")
    if isinstance(fps, bool) or not isinstance(fps, numbers.Real) or not (5.0 <= float(fps) <= 240.0):
        raise ValueError(f"fps={fps!r} must be in [5, 240]")
    return tier_params(tier)


def sim_extra(seed: int, tier: TierParams, renderer: SceneRenderer) -> dict:
    """The truth's ``sim`` seed and tier, and the look when one was drawn."""
    out = {"seed": int(seed), "tier": tier.name}
    if renderer.look is not None:
        out["look"] = renderer.look.summary()
    return out


class FrameMaker:
    """Renders frame i of a World through a SceneRenderer, with exposure sub-samples chosen so
    no ball moves more than ~0.75 px between them."""

    def __init__(self, world: World, renderer: SceneRenderer, seed: int):
        self.world = world
        self.renderer = renderer
        self.seed = int(seed)
        self.fps = renderer.fps
        self.picture_every = int(renderer.tier.picture_every)
        self._last = None          # (frame, image, occlusion) of the last picture taken
        self._moved: Dict[Tuple[float, float, float], SceneRenderer] = {}

    def renderer_at(self, t: float) -> SceneRenderer:
        """The renderer of the camera where it is at time t (moved by the bumps before t)."""
        shift = self.world.camera_shift(t)
        if shift == (0.0, 0.0, 0.0):
            return self.renderer
        key = tuple(round(v, 4) for v in shift)
        if key not in self._moved:
            if len(self._moved) > 64:  # a shake's frames each have their own; the resting pose stays
                self._moved = {k: v for k, v in list(self._moved.items())[-8:]}
            self._moved[key] = self.renderer.moved(key)
        return self._moved[key]

    def subsample_times(self, i: int) -> np.ndarray:
        t = i / self.fps
        e = self.renderer.exposure_s
        ends = np.array([t - e / 2, t + e / 2])
        centres = self.world.states_at(ends)[0]
        px = self.renderer_at(t).ball_pixels(centres)
        d = float(np.max(np.hypot(*(px[1] - px[0]).T))) if px.shape[1] else 0.0
        s = int(np.clip(np.ceil(d / 0.75) + 1, 1, MAX_SUBSAMPLES))
        if s == 1:
            return np.array([t])
        return t + (np.arange(s) + 0.5) / s * e - e / 2

    def frame(self, i: int, want_occlusion: bool = False):
        """(image, occlusion) for frame i: (h, w, 3) uint8 and (n,) fraction of each ball the
        player covers (None when not asked or nobody is at the table). With the tier's
        ``picture_every`` > 1, a frame between pictures is the last picture again (the same
        array: a camera slower than the file)."""
        taken = i - i % self.picture_every
        if taken != i and self._last is not None and self._last[0] == taken:
            occ = self._last[2]
            return self._last[1], (None if occ is None or not want_occlusion else occ.copy())
        img, occ = self._picture(taken, want_occlusion)
        self._last = (taken, img, occ)
        return img, occ

    def _picture(self, i: int, want_occlusion: bool):
        t = i / self.fps
        times = self.subsample_times(i)
        centres, _, _, vis, bright, shrink = self.world.states_at(times)
        parts = self.world.player_parts(t)
        mask = None
        if parts and want_occlusion:
            w, h = self.renderer.frame_size
            mask = np.zeros((h, w), np.uint8)
        rng = np.random.default_rng([self.seed, 13, i])
        renderer = self.renderer_at(t)
        img = renderer.render(centres.transpose(1, 0, 2), vis.T.copy(), bright.T.copy(), shrink.T.copy(), t,
                              parts, self.world.light_gain(t), rng, mask, self.world.lamps_off(t))
        occ = None
        if mask is not None:
            occ = self._occlusion(renderer, mask, centres[len(times) // 2], vis[len(times) // 2])
        return img, occ

    @staticmethod
    def _occlusion(renderer: SceneRenderer, mask: np.ndarray, centres: np.ndarray, vis: np.ndarray) -> np.ndarray:
        px = renderer.ball_pixels(centres)
        rad = np.array([renderer.camera.sphere_radius_px(c, r) for c, r in zip(centres, renderer.radius_mm)])
        h, w = mask.shape
        offs = np.array([[0, 0], [0.6, 0], [-0.6, 0], [0, 0.6], [0, -0.6], [0.42, 0.42], [-0.42, 0.42], [0.42, -0.42], [-0.42, -0.42]])
        out = np.zeros(len(px))
        for i in range(len(px)):
            if vis[i] <= 0:
                continue
            q = np.round(px[i][None] + offs * rad[i]).astype(int)
            ok = (q[:, 0] >= 0) & (q[:, 0] < w) & (q[:, 1] >= 0) & (q[:, 1] < h)
            if ok.any():
                out[i] = float((mask[q[ok, 1], q[ok, 0]] > 0).sum()) / len(offs)
        return out


def build_scene(modality, seed, tier, frame_size, fps, layout=None, look=None):
    """(Modality, TierParams, World, SceneRenderer) for the arguments, all checked; the World
    and the renderer draw from separate seeded streams (so the layout does not depend on the
    frame size). look: a name of ``looks.LOOKS`` (None: the tier's, ``"tier"`` unless the tier
    names another); a drawn look's ball set (its diameters) is the one the World plays with."""
    m = resolve_modality(modality)
    tp = check_args(seed, tier, frame_size, fps)
    lk = draw_look(m, tp, int(seed), tp.look if look is None else look)
    played = m if lk is None else lk.modality(m)
    world = World(played, tp, np.random.default_rng([int(seed), 11]), layout)
    renderer = SceneRenderer(played, tp, (int(frame_size[0]), int(frame_size[1])), float(fps),
                             np.random.default_rng([int(seed), 12]), look=lk)
    return m, tp, world, renderer


def simulate_shot(modality: Union[str, Modality], seed: int, tier: str = "realistic", frame_size: Tuple[int, int] = (640, 480),
                  fps: float = 20.0, layout: Optional[str] = None, look: Optional[str] = None,
                  progress: Optional[Callable[[int, int], None]] = None) -> SimClip:
    """Render one shot: ~1 s of still table (the player coming in, in tiers with an arm), the
    strike, every ball's motion until all are still, then ~1 s of still table.

    modality: name or Modality. layout: ``rack``, ``midgame`` or None (seeded choice).
    look: ``random``, a cloth name or ``tier`` (molt_core.sim.looks; None: the tier's).
    progress: called with (frames rendered, frames in all) after each frame, or None.
    Raises ValueError naming a bad argument.
    """
    m, tp, world, renderer = build_scene(modality, seed, tier, frame_size, fps, layout, look)
    fps = float(fps)
    lead = 1.5 if tp.arm else 1.0
    shot = world.plan_shot(still_before_s=lead, lead_s=1.5, fps=fps)
    n = int(np.floor((shot.t_end_s + 1.0) * fps)) + 1
    maker = FrameMaker(world, renderer, seed)
    frames, occ = [], {}
    for i in range(n):
        img, o = maker.frame(i, want_occlusion=tp.arm)
        frames.append(img)
        if o is not None:
            occ[i] = o
        if progress is not None:
            progress(i + 1, n)
    truth = build_truth(world, renderer, shot, fps, 0, n - 1, sim_extra(seed, tp, renderer), occ)
    return SimClip(frames, truth, fps, renderer.frame_size)


class SessionPlanner:
    """Schedules shots, still periods and disturbances on a World.

    With a finite number of shots the schedule is fixed: the lights switch in the still period
    before the second shot (the first when there is one shot) and an idle arm comes over the
    table before the third (else after the lights). An endless session draws them at random.
    """

    def __init__(self, world: World, fps: float, shots: Optional[int]):
        self.world = world
        self.fps = fps
        self.shots = shots
        self.planned = 0

    def done(self) -> bool:
        return self.shots is not None and self.planned >= self.shots

    def plan_next(self) -> None:
        w = self.world
        rng = w.rng
        k = self.planned
        t = w.horizon_s
        if w.shots and w.shots[-1].rig is not None:
            t = max(t, w.shots[-1].rig.t_gone_s)
        lights = arm = False
        if self.shots is None:
            lights = k > 0 and rng.uniform() < 0.25
            arm = k > 0 and rng.uniform() < 0.3
        else:
            lights = k == (1 if self.shots >= 2 else 0)
            arm = k == (2 if self.shots >= 3 else (1 if self.shots == 2 else 0))
        cursor = t + (1.0 if k == 0 else 1.5)
        if lights:
            dur = float(rng.uniform(1.5, 3.0))
            w.add_lights(cursor, dur, float(rng.choice([0.62, 0.72, 1.35])))
            cursor += dur + 1.5
        if arm:
            dur = float(rng.uniform(2.5, 4.0))
            w.add_idle_arm(cursor, dur)
            cursor += dur + 1.0
        still = 2.0 if k == 0 else float(rng.uniform(3.0, 6.0))
        still = max(still, cursor - w.horizon_s + 1.6)
        w.plan_shot(still_before_s=still, lead_s=1.6, fps=self.fps)
        self.planned += 1


STYLES = ("calm", "club")


def make_planner(world: World, fps: float, shots: Optional[int], style: str = "calm", club: Optional[ClubOptions] = None):
    """The session planner of a style: ``calm`` (SessionPlanner) or ``club`` (ClubPlanner with
    ``club`` options, default all seeded); ValueError naming a bad style or options."""
    if style not in STYLES:
        raise ValueError(f"style={style!r} is unknown; allowed: {', '.join(STYLES)}")
    if style == "calm":
        if club is not None:
            raise ValueError("club options are for style='club' only")
        return SessionPlanner(world, fps, shots)
    if club is not None and not isinstance(club, ClubOptions):
        raise ValueError(f"club={club!r} must be a molt_core.sim.club.ClubOptions")
    return ClubPlanner(world, fps, shots, club or ClubOptions())


def simulate_session(modality: Union[str, Modality], seed: int, shots: int = 3, tier: str = "realistic",
                     frame_size: Tuple[int, int] = (640, 480), fps: float = 20.0, look: Optional[str] = None,
                     style: str = "calm", club: Optional[ClubOptions] = None,
                     progress: Optional[Callable[[int, int], None]] = None,
                     on_frame: Optional[Callable[[int, np.ndarray], None]] = None) -> SimSession:
    """Render ``shots`` shots, each starting from where the previous one left the balls.

    style ``calm``: shots separated by 3-6 s still periods, the player coming in 1.6 s before
    each strike, one period with the room lights switched and one with a player over the table
    who does not strike. style ``club`` (molt_core.sim.club): the next player leaning in soon
    after the balls stop, people walking past, balls put back by hand..., as ``club``
    (ClubOptions) forces or the seed draws; ``extra["club"]`` says what happened and when the
    strikers came and went. look, progress: as simulate_shot.


    Returns a SimSession whose shots are ShotTracks over session frame indices (from up to
    2 s before the strike to up to 2 s after the balls stop, never into a neighbour shot).
    on_frame: called with (index, frame) for each frame as it is rendered, instead of keeping
    the frames (``frames`` is then empty: a session of minutes need not sit in memory).
    """
    if isinstance(shots, bool) or not isinstance(shots, (int, np.integer)) or not (1 <= int(shots) <= 100):
        raise ValueError(f"shots={shots!r} must be an integer in [1, 100]")
    m, tp, world, renderer = build_scene(modality, seed, tier, frame_size, fps, look=look)
    fps = float(fps)
    planner = make_planner(world, fps, int(shots), style, club)
    while not planner.done():
        planner.plan_next()
    n = int(np.floor((world.horizon_s + 2.0) * fps)) + 1
    maker = FrameMaker(world, renderer, seed)
    frames, occ = [], {}
    for i in range(n):
        img, o = maker.frame(i, want_occlusion=tp.arm)
        if on_frame is None:
            frames.append(img)
        else:
            on_frame(i, img)
        if o is not None:
            occ[i] = o
        if progress is not None:
            progress(i + 1, n)
    bounds = [shot_bounds(s, fps) for s in world.shots]
    # first frame governed by each shot's table (balls put back on the table appear there)
    first = [int(np.ceil(s.t_from_s * fps - 1e-9)) if k and s.t_from_s > world.shots[k - 1].t_end_s + 1e-9 or s.placed else 0
             for k, s in enumerate(world.shots)]
    truths = []
    for k, s in enumerate(world.shots):
        start, end = bounds[k]
        lo = max(0, start - int(round(2 * fps)), bounds[k - 1][1] if k else 0, first[k])
        hi = min(n - 1, end + int(round(2 * fps)), bounds[k + 1][0] - 1 if k + 1 < len(bounds) else n - 1,
                 first[k + 1] - 1 if k + 1 < len(bounds) and first[k + 1] > 0 else n - 1)
        truths.append(build_truth(world, maker.renderer_at(s.t_strike_s), s, fps, lo, hi,
                                  dict(sim_extra(seed, tp, renderer), shot=k), occ, maker.renderer_at))
    extra = dict(sim_extra(seed, tp, renderer), modality=m.name, n_frames=n, style=style)
    if isinstance(planner, ClubPlanner):
        extra["club"] = club_summary(planner, fps)
    return SimSession(frames, truths, disturbance_list(world, fps, n), fps, renderer.frame_size, extra)


def club_summary(planner: ClubPlanner, fps: float) -> dict:
    """What a club session did: the options, each behaviour's count, the strikers' frames."""
    def fr(t: float) -> int:
        return int(np.ceil(t * fps - 1e-9))
    return {"options": planner.options.as_dict(), "happened": dict(planner.happened),
            "players": [{"shot": p["shot"], "player": p["player"], "enter_frame": fr(p["t_enter_s"]),
                         "address_frame": fr(p["t_address_s"]), "strike_frame": fr(p["t_strike_s"]),
                         "leave_frame": fr(p["t_leave_s"]), "gone_frame": fr(p["t_gone_s"])} for p in planner.players]}


def disturbance_list(world: World, fps: float, n_frames: Optional[int] = None) -> List[dict]:
    """Non-shot events with their frames: lights switched, a lamp off, the camera bumped, idle
    arm, someone standing over the table, balls put back. A lamp left off to the end of the
    session ends at its last frame (n_frames - 1) when n_frames is given."""
    out = []
    last_s = float("inf") if n_frames is None else (n_frames - 1) / fps
    for d in world.disturbances:
        t1 = min(d.t1_s, last_s)
        item = {"type": d.kind, "t0_s": round(d.t0_s, 4), "t1_s": round(t1, 4),
                "frame_start": int(np.ceil(d.t0_s * fps)), "frame_end": int(np.ceil(t1 * fps)), "detail": d.detail}
        if d.kind == "lights":
            item["gain"] = d.gain
        elif d.kind == "lamp_off":
            item["lamp"] = d.lamp
        elif d.kind == "bump":
            item["shift"] = {"dx_mm": round(d.shift[0], 2), "dy_mm": round(d.shift[1], 2),
                             "yaw_deg": round(d.shift[2], 3)}
        out.append(item)
    for h in world.hand_moves:
        r = h.rig
        out.append({"type": h.kind, "t0_s": round(r.t_enter_s, 4), "t1_s": round(r.t_gone_s, 4),
                    "frame_start": int(np.ceil(r.t_enter_s * fps)), "frame_end": int(np.ceil(r.t_gone_s * fps)),
                    "pick_frame": int(np.ceil(r.t_pick_s * fps)), "place_frame": int(np.ceil(r.t_place_s * fps)),
                    "ball": world.ids[h.ball], "from_mm": [round(v, 1) for v in r.from_mm],
                    "to_mm": [round(v, 1) for v in r.to_mm], "from_pocket": h.from_pocket,
                    "detail": f"{world.ids[h.ball]} carried by hand {'from its pocket ' if h.from_pocket else ''}"
                              f"{'onto its spot' if h.kind == 'respot' else 'and placed (ball in hand)'}"})
    for s in world.shots:
        for b, tp in s.placed:
            out.append({"type": "ball_placed", "t0_s": round(tp, 4), "t1_s": round(tp, 4), "frame_start": int(np.ceil(tp * fps)),
                        "frame_end": int(np.ceil(tp * fps)), "detail": f"{b} put on the table", "ball": b})
    out.sort(key=lambda d: d["t0_s"])
    return out
