"""A table's history in time: layouts, strikes and their physics, the player's appearances,
the room lights, laid out on one clock (seconds, frame i's exposure centred on i / fps).

``World`` plans shots one after another (so a live table can go on for ever) and answers
"where is every ball at time t" for the renderer and the truth alike.
"""
import dataclasses
from dataclasses import dataclass, field
from typing import Any, List, Optional, Tuple

import numpy as np

from molt_core.sim.arm import ArmRig
from molt_core.sim.people import HandCarry
from molt_core.sim.physics import PhysicsParams, PhysicsResult, simulate_motion
from molt_core.sim.scenario import (
    SNOOKER_COLOUR_ORDER,
    Strike,
    choose_strike,
    initial_layout,
    rack_layout,
    respot_cue_ball,
    snooker_spots,
)
from molt_core.sim.tiers import TierParams
from molt_core.table import CUE_BALL_ID, Modality

SINK_S = 0.18
SLEEVES = ((60, 40, 30), (35, 35, 40), (40, 40, 150), (200, 200, 205), (90, 60, 40), (40, 90, 40))
SKINS = ((120, 150, 205), (90, 120, 170), (60, 85, 125), (140, 170, 220))
HAIRS = ((25, 30, 40), (30, 55, 90), (60, 90, 130), (170, 170, 175))


@dataclass
class ShotPlan:
    """One shot on the clock. Times are seconds on the World clock."""

    index: int
    t_from_s: float
    t_strike_s: float
    t_end_s: float
    start_pos_mm: np.ndarray
    start_on: np.ndarray
    strike: Strike
    physics: PhysicsResult
    rig: Optional[ArmRig]
    layout: str
    placed: List[Tuple[str, float]] = field(default_factory=list)

    def pot_time_s(self, i: int) -> float:
        t = self.physics.pot_t_s[i]
        return float(self.t_strike_s + t) if np.isfinite(t) else float("nan")


@dataclass(frozen=True)
class RigTiming:
    """When the striking player leans in and gets up, on the World clock: enter_s (the lean
    starts), address_s (the cue is at the ball, feathering), stay_s (seconds down after the
    strike, the arm over the table while the balls roll), withdraw_s (getting up)."""

    enter_s: float
    address_s: float
    stay_s: float = 0.35
    withdraw_s: float = 0.9


@dataclass
class HandMove:
    """A ball carried by hand between shots (not a shot): ``respot`` (a ball put on its spot)
    or ``ball_in_hand`` (the cue ball placed). ball: index in the modality's balls;
    from_pocket: the ball was potted (unseen until picked up). The next shot starts with the
    ball at rig.to_mm; until that shot's t_from_s (t_release_s) the World shows the carry."""

    kind: str
    ball: int
    from_pocket: bool
    rig: HandCarry
    t_release_s: float = float("inf")


@dataclass
class Disturbance:
    """Something on the table that is not a shot: ``lights`` (whole-frame brightness step by
    ``gain`` between t0 and t1), ``arm`` (a player over the table without a strike),
    ``stand_over`` (someone over the table for minutes: rig a PoseChain), ``lamp_off`` (lamp
    ``lamp`` of the renderer's lamps off from t0 to t1) or ``bump`` (the camera knocked: it shakes
    from t0 and rests from t1 at ``shift`` = (dx mm, dy mm, yaw degrees) from where it was)."""

    kind: str
    t0_s: float
    t1_s: float
    gain: float = 1.0
    rig: Optional[Any] = None
    detail: str = ""
    lamp: int = -1
    shift: Tuple[float, float, float] = (0.0, 0.0, 0.0)


class World:
    """Plans and evaluates a table session. rng drives layouts, strikes, timing and players."""

    def __init__(self, modality: Modality, tier: TierParams, rng: np.random.Generator, layout: Optional[str] = None,
                 physics: PhysicsParams = PhysicsParams()):
        self.modality = modality
        self.tier = tier
        self.rng = rng
        self.physics_params = physics
        self.radius_mm = np.array([b.radius_mm for b in modality.balls], dtype=np.float64)
        self.ids = [b.id for b in modality.balls]
        pos, on, kind = initial_layout(modality, rng, layout)
        self.init_pos, self.init_on, self.init_layout = pos, on, kind
        self.shots: List[ShotPlan] = []
        self.disturbances: List[Disturbance] = []
        self.hand_moves: List[HandMove] = []
        self.horizon_s = 0.0
        self._player = (SLEEVES[int(rng.integers(len(SLEEVES)))], SKINS[int(rng.integers(len(SKINS)))],
                        HAIRS[int(rng.integers(len(HAIRS)))], float(rng.choice([-1.0, 1.0])))
        self._players = [self._player]  # club sessions add the opponent (World.add_player)

    def add_player(self) -> int:
        """A second look (another sleeve, skin and hair, bridging on a seeded side); its index
        for plan_shot's ``player``. Draws from rng only when called (calm sessions never do)."""
        rng = self.rng
        s0 = self._player[0]
        sleeves = [c for c in SLEEVES if c != s0]
        self._players.append((sleeves[int(rng.integers(len(sleeves)))], SKINS[int(rng.integers(len(SKINS)))],
                              HAIRS[int(rng.integers(len(HAIRS)))], float(rng.choice([-1.0, 1.0]))))
        return len(self._players) - 1

    # ----- planning -----
    def _state_after_last(self) -> Tuple[np.ndarray, np.ndarray]:
        if not self.shots:
            return self.init_pos.copy(), self.init_on.copy()
        s = self.shots[-1]
        pos = s.physics.pos_mm[-1].copy()
        on = s.physics.on_table[-1].copy() & s.start_on
        return pos, on

    def _rig(self, cue_pos, direction, t_enter, t_address, t_strike, t_leave, t_gone, with_cue=True, reach=None,
             player: int = 0) -> ArmRig:
        sleeve, skin, hair, side = self._players[player]
        return ArmRig(tuple(map(float, cue_pos)), tuple(map(float, direction)), float(self.radius_mm.max()), side,
                      t_enter, t_address, t_strike, t_leave, t_gone, reach=self.tier.arm_reach if reach is None else reach,
                      with_cue=with_cue, sleeve_bgr=sleeve, skin_bgr=skin, hair_bgr=hair, shirt_bgr=sleeve,
                      feather_hz=float(self.rng.uniform(1.1, 1.8)),
                      table_mm=(self.modality.table.length_mm, self.modality.table.width_mm),
                      rail_mm=self.modality.table.cushion_width_mm + self.modality.table.rail_width_mm)

    def _respot(self, pos: np.ndarray, on: np.ndarray, t: float, placed: list) -> None:
        """Put back what the rules put back: a potted cue ball, snooker colours while reds remain."""
        m = self.modality
        if m.name == "snooker":
            reds_on = any(on[i] for i, b in enumerate(m.balls) if b.colour == "red")
            sp = snooker_spots(m.table.length_mm, m.table.width_mm)
            for c in SNOOKER_COLOUR_ORDER:
                if c in self.ids and reds_on:
                    i = self.ids.index(c)
                    if not on[i]:
                        pos[i] = self._spot_or_near(sp[c], pos, on, i)
                        on[i] = True
                        placed.append((c, t))
        if CUE_BALL_ID in self.ids:
            i = self.ids.index(CUE_BALL_ID)
            if not on[i]:
                pos[i] = respot_cue_ball(m, pos, on, self.rng)
                on[i] = True
                placed.append((CUE_BALL_ID, t))

    def _spot_or_near(self, spot, pos: np.ndarray, on: np.ndarray, i: int) -> np.ndarray:
        """The spot if it is free, else the nearest free point behind it along the table
        (towards the top cushion, then the other way), else any free place."""
        r = self.radius_mm
        L = self.modality.table.length_mm
        for dx in list(np.arange(0.0, L, 4.0)) + list(-np.arange(4.0, L, 4.0)):
            p = np.asarray(spot, dtype=np.float64) + np.array([dx, 0.0])
            if not (r[i] + 1.0 <= p[0] <= L - r[i] - 1.0):
                continue
            if not on.any() or np.all(np.hypot(*(pos[on] - p).T) >= r[on] + r[i] + 1.0):
                return p
        return respot_cue_ball(self.modality, pos, on, self.rng)

    def frame_over(self, on: np.ndarray) -> bool:
        """No object ball left (or, in blackball, the black potted): the next shot is a re-rack."""
        cue = self.ids.index(CUE_BALL_ID) if CUE_BALL_ID in self.ids else 0
        on_count = int(on.sum())
        return on_count - (1 if on[cue] else 0) < 1 or (self.modality.name == "blackball" and not on[self.ids.index("black")])

    def plan_shot(self, still_before_s: float, lead_s: Optional[float] = None, fps: float = 20.0,
                  rig_timing: Optional[RigTiming] = None, player: int = 0) -> ShotPlan:
        """Append a shot after ``still_before_s`` seconds of still table from the horizon. The
        player enters during the last part of that still time (tiers with an arm), or as
        rig_timing says. Balls carried by hand since the last shot (``hand_moves`` not yet
        released) start where they were put; the shot's t_from_s is the last of those."""
        rng = self.rng
        pos, on = self._state_after_last()
        pending = [h for h in self.hand_moves if not np.isfinite(h.t_release_s)]
        for h in pending:
            pos[h.ball] = h.rig.to_mm
            on[h.ball] = True
        placed: List[Tuple[str, float]] = []
        t0 = self.horizon_s
        kind = self.init_layout if not self.shots else "midgame"
        if self.shots and self.frame_over(on):
            pos, on = rack_layout(self.modality, rng)  # frame over: re-rack
            kind = "rack"
            placed += [(self.ids[i], t0 + 0.2) for i in range(len(self.ids))]
        t_arrive = t0 + max(still_before_s - (lead_s if lead_s is not None else 1.6), 0.0)
        self._respot(pos, on, t_arrive + 0.3, placed)
        is_break = kind == "rack" and not self.shots
        tier = self.tier
        strike = choose_strike(self.modality, pos, on, rng, tier.break_speed_mps if is_break else tier.speed_mps, is_break)
        vel, roll = strike.velocities(len(self.ids))
        phys = simulate_motion(self.modality.table, self.radius_mm, pos, vel, roll, on, self.physics_params)
        t_strike = t0 + still_before_s + float(rng.uniform(0.05, 0.95)) / fps
        pot = phys.pot_t_s[np.isfinite(phys.pot_t_s)]
        t_end = t_strike + max(phys.duration_s, float(pot.max()) + SINK_S if len(pot) else 0.0)
        rig = None
        if tier.arm:
            if rig_timing is None:
                t_enter = max(t_strike - (lead_s if lead_s is not None else 1.6) + 0.1, t0)
                rig_timing = RigTiming(t_enter, t_enter + 0.55)
            t_leave = t_strike + rig_timing.stay_s
            rig = self._rig(pos[strike.ball], strike.direction, rig_timing.enter_s, rig_timing.address_s, t_strike,
                            t_leave, t_leave + rig_timing.withdraw_s, player=player)
            # the tip follows through less far than the cue ball runs away from it
            follow = float(np.clip(0.5 * strike.speed_mm_s * 0.18, 15.0, 110.0))
            rig = dataclasses.replace(rig, follow_mm=follow)
        t_from = min([t for _, t in placed], default=t0)
        if pending:
            t_from = max([t_from] + [h.rig.t_place_s for h in pending])
            for h in pending:
                h.t_release_s = t_from
        placed = [(b, t_from) for b, _ in placed]
        shot = ShotPlan(len(self.shots), t_from, t_strike, t_end, pos, on, strike, phys, rig, kind, placed)
        self.shots.append(shot)
        self.horizon_s = t_end
        return shot

    def add_lights(self, t0: float, duration_s: float, gain: float) -> Disturbance:
        d = Disturbance("lights", t0, t0 + duration_s, gain=gain, detail="room lights switched")
        self.disturbances.append(d)
        return d

    def add_idle_arm(self, t0: float, duration_s: float) -> Disturbance:
        """A player addresses the cue ball (or reaches over the table) and leaves without a strike."""
        pos, on = self._state_after_last()
        cue = self.ids.index(CUE_BALL_ID) if CUE_BALL_ID in self.ids else 0
        target = pos[cue] if on[cue] else np.array([self.modality.table.length_mm / 2, self.modality.table.width_mm / 2])
        ang = self.rng.uniform(0, 2 * np.pi)
        direction = (np.cos(ang), np.sin(ang))
        with_cue = bool(self.rng.uniform() < 0.7)
        rig = self._rig(target, direction, t0, t0 + 0.6, None, t0 + duration_s - 0.9, t0 + duration_s, with_cue=with_cue,
                        reach=max(self.tier.arm_reach, 1.0))
        d = Disturbance("arm", t0, t0 + duration_s, rig=rig, detail="cue and arm over the table, no strike" if with_cue else "arm over the table")
        self.disturbances.append(d)
        return d

    def add_hand_move(self, kind: str, ball: int, from_mm, to_mm, t_pick_s: float, from_pocket: bool,
                      player: int = 0) -> HandMove:
        """A hand carries ball ``ball`` from from_mm (a pocket when from_pocket) to to_mm, picking
        it up at t_pick_s at CARRY_SPEED_MM_S (at least 0.6 s); the next planned shot starts with
        it there. Returns the move (its rig's t_gone_s is when the hand has left)."""
        from molt_core.sim.people import CARRY_SPEED_MM_S
        a, b = np.asarray(from_mm, dtype=np.float64), np.asarray(to_mm, dtype=np.float64)
        carry = max(0.6, float(np.hypot(*(b - a))) / CARRY_SPEED_MM_S)
        sleeve, skin, _, _ = self._players[player]
        t = self.modality.table
        rig = HandCarry((float(a[0]), float(a[1])), (float(b[0]), float(b[1])), float(t_pick_s), float(t_pick_s + carry),
                        float(self.radius_mm[ball]), (t.length_mm, t.width_mm), t.cushion_width_mm + t.rail_width_mm,
                        sleeve_bgr=sleeve, skin_bgr=skin)
        move = HandMove(kind, int(ball), bool(from_pocket), rig)
        self.hand_moves.append(move)
        return move

    def extend(self, dt_s: float) -> None:
        self.horizon_s += dt_s

    # ----- evaluation -----
    def shot_index_at(self, t: float) -> int:
        """Position in ``shots`` of the shot whose states apply at time t, or -1 before any."""
        cur = -1
        for k, s in enumerate(self.shots):
            if s.t_from_s <= t:
                cur = k
            else:
                break
        return cur

    def states_at(self, times_s: np.ndarray):
        """Ball states at times (m,): centres (m, n, 3) world mm (z down), z_mm (m, n) height
        offset (0 on the baize, negative sinking), potted (m, n) bool, vis, bright, shrink
        (m, n) render factors; potted also covers balls not on the table."""
        times = np.asarray(times_s, dtype=np.float64).ravel()
        m, n = len(times), len(self.ids)
        xy = np.zeros((m, n, 2))
        z = np.zeros((m, n))
        potted = np.zeros((m, n), dtype=bool)
        vis = np.ones((m, n))
        bright = np.ones((m, n))
        shrink = np.ones((m, n))
        groups = {}
        for j, t in enumerate(times):
            groups.setdefault(self.shot_index_at(t), []).append(j)
        for k, idx in groups.items():
            idx = np.asarray(idx)
            if k < 0:
                xy[idx] = self.init_pos[None]
                off = ~self.init_on
                potted[np.ix_(idx, np.flatnonzero(off))] = True
                vis[np.ix_(idx, np.flatnonzero(off))] = 0.0
                continue
            s = self.shots[k]
            tt = times[idx] - s.t_strike_s
            xy[idx] = s.physics.positions_at(tt)
            for i in range(n):
                if not s.start_on[i]:
                    potted[idx, i] = True
                    vis[idx, i] = 0.0
                    continue
                tp = s.pot_time_s(i)
                if not np.isfinite(tp):
                    continue
                pk = self.modality.table.pockets()[int(s.physics.pot_pocket[i])]
                c = np.asarray(pk.centre_mm)
                e = s.physics.pos_mm[-1, i]
                tau = (times[idx] - tp) / SINK_S
                sink = tau >= 0
                ts = np.clip(tau, 0.0, 1.0)
                ease = ts * ts * (3 - 2 * ts)
                xy[idx[sink], i] = e[None] + (c - e)[None] * ease[sink, None]
                z[idx[sink], i] = -2.0 * self.radius_mm[i] * ts[sink] ** 2
                potted[idx[sink], i] = True
                bright[idx[sink], i] = 1.0 - 0.85 * ts[sink]
                shrink[idx[sink], i] = 1.0 - 0.45 * ts[sink]
                vis[idx[tau >= 1.0], i] = 0.0
        for h in self.hand_moves:
            # the carry: drawn in the hand from the pick-up; put down on to_mm until the next shot takes over
            held = (times >= h.rig.t_pick_s) & (times < h.t_release_s)
            for j in np.flatnonzero(held):
                t = times[j]
                if t <= h.rig.t_place_s:
                    xy[j, h.ball], z[j, h.ball] = h.rig.ball_at(t)
                else:
                    xy[j, h.ball], z[j, h.ball] = h.rig.to_mm, 0.0
                vis[j, h.ball] = bright[j, h.ball] = shrink[j, h.ball] = 1.0
        centres = np.concatenate([xy, (-(self.radius_mm[None, :] + z))[..., None]], axis=2)
        return centres, z, potted, vis, bright, shrink

    def rigs(self) -> List[ArmRig]:
        out = [s.rig for s in self.shots if s.rig is not None]
        out += [d.rig for d in self.disturbances if d.rig is not None]
        out += [h.rig for h in self.hand_moves]
        return out

    def player_parts(self, t: float):
        parts = []
        for rig in self.rigs():
            if rig.active(t):
                parts += rig.parts(t)
        return parts

    def light_gain(self, t: float) -> float:
        g = 1.0
        for d in self.disturbances:
            if d.kind == "lights" and d.t0_s <= t < d.t1_s:
                g *= d.gain
        return g

    def lamps_off(self, t: float) -> Tuple[int, ...]:
        """Indices of the lamps switched off at t (``lamp_off`` disturbances)."""
        return tuple(sorted({d.lamp for d in self.disturbances if d.kind == "lamp_off" and d.t0_s <= t < d.t1_s}))

    def camera_shift(self, t: float) -> Tuple[float, float, float]:
        """(dx mm, dy mm, yaw degrees) of the camera at t from where it was mounted: the sum of
        the bumps before t, each a damped shake between its t0 and t1, then at rest."""
        out = np.zeros(3)
        for d in self.disturbances:
            if d.kind != "bump" or t < d.t0_s:
                continue
            u = (t - d.t0_s) / max(d.t1_s - d.t0_s, 1e-6)
            # the mount swings past the new pose and back, twice, dying away
            k = 1.0 if u >= 1.0 else 1.0 - np.exp(-3.0 * u) * np.cos(2.0 * np.pi * 2.0 * u)
            out += k * np.asarray(d.shift, dtype=np.float64)
        return float(out[0]), float(out[1]), float(out[2])

    def forget_before(self, t: float) -> None:
        """Drop shots and disturbances wholly before t (keeps the live table's memory bounded)."""
        while len(self.shots) > 1 and self.shots[1].t_from_s < t and self.shots[0].t_end_s < t and \
                (self.shots[0].rig is None or self.shots[0].rig.t_gone_s < t):
            self.shots.pop(0)
        self.disturbances = [d for d in self.disturbances if d.t1_s >= t]
        self.hand_moves = [h for h in self.hand_moves if h.rig.t_gone_s >= t or h.t_release_s >= t]
