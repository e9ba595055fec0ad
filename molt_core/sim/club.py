"""Sessions as a club plays them: the next player leans in soon after the balls stop
and aims for seconds, someone may be at the table from the first frame, people walk past,
balls are put back by hand, a shot can follow the last one within two seconds.

``ClubPlanner`` schedules shots on a ``World`` as ``session.SessionPlanner`` does; which
behaviours a session shows is drawn from the World's seeded stream unless ``ClubOptions``
forces them on (True: at least once where the session allows it) or off (False: never).

Behaviours (``CLUB_BEHAVIOURS``):
- ``lean_in``: the next player starts leaning in 0.3-1 s after the balls stop (or after the
  hand that put a ball back has left) and aims for 2-10 s, the cue tip feathering to and fro
  near the cue ball; without it, the table is empty and still for 2.5-5 s first.
- ``in_view_at_start``: the first player is already down on the shot at frame 0.
- ``passer_by``: someone walks along a long rail while the balls roll, a shoulder and a hand
  over the rail and the cushion.
- ``quick_follow_up``: a strike 1.2-1.9 s after the balls stopped (no aim to speak of).
- ``respot_by_hand``: a hand carries a ball onto its spot (a potted snooker colour from its
  pocket; forced with nothing potted: a colour, carom's red or a blackball object ball lifted
  from where it lies). Off: potted colours reappear on their spots without a hand.
- ``ball_in_hand``: the cue ball picked up (from its pocket when potted) and placed (the D,
  baulk, anywhere in carom). Off: a potted cue ball reappears without a hand.
- ``follow_through``: the striker stays down 1-2.5 s after the strike, the arm and cue over
  the table while the balls still roll (never past 0.2 s before they stop).

Faults of the room (``CLUB_FAULTS``), never drawn by the seed: only forced on, each once, in the
gap before shot 1, 2, ... in turn (before shot 0 in a one-shot session), after any hand moves
and before the next player comes to the table; their timing comes from a stream of their own,
so a session that forces none renders as before:
- ``stand_over``: someone over the table for 2-2.5 minutes (``stand_over_s``) without
  striking: leaning in over one ball after another, the cue feathering or an arm on the cloth,
  shifting from pose to pose without leaving the table;
- ``lights``: the lamps over the table switched off for 1.5-3 s (the room's light left) and on;
- ``lamp_off``: one lamp of the table's lamps switched off for the rest of the session;
- ``bump``: the camera knocked: it shakes for 0.4 s and rests moved 15-40 mm and turned
  0.3-1 degree.
"""
from dataclasses import dataclass, fields
from typing import Any, Dict, List, Optional, Sequence

import numpy as np

from molt_core.sim.people import HAND_REACH_S, PoseChain, Walker
from molt_core.sim.scenario import SNOOKER_COLOUR_ORDER, respot_cue_ball, snooker_spots
from molt_core.sim.timeline import HAIRS, SKINS, SLEEVES, Disturbance, RigTiming, World
from molt_core.table import CUE_BALL_ID

CLUB_BEHAVIOURS = ("lean_in", "in_view_at_start", "passer_by", "quick_follow_up", "respot_by_hand", "ball_in_hand",
                   "follow_through")
CLUB_FAULTS = ("stand_over", "lights", "lamp_off", "bump")
STAND_OVER_S = (120.0, 150.0)
POSE_S = (6.0, 20.0)      # one pose of someone standing over the table
# seeded chances when a behaviour is not forced: per gap (lean_in), per shot (follow_through),
# per session (the others; a potted ball is always put back by hand unless forced off)
CHANCE = {"lean_in": 0.85, "in_view_at_start": 0.5, "passer_by": 0.4, "quick_follow_up": 0.4, "respot_by_hand": 0.3,
          "ball_in_hand": 0.3, "follow_through": 0.4}
ADDRESS_S = 0.55        # from the start of the lean to the cue at the ball
QUICK_GAP_S = (1.2, 1.9)


@dataclass(frozen=True)
class ClubOptions:
    """Each behaviour: None (seeded choice), True (forced on) or False (forced off)."""

    lean_in: Optional[bool] = None
    in_view_at_start: Optional[bool] = None
    passer_by: Optional[bool] = None
    quick_follow_up: Optional[bool] = None
    respot_by_hand: Optional[bool] = None
    ball_in_hand: Optional[bool] = None
    follow_through: Optional[bool] = None
    # faults (CLUB_FAULTS): True forces one on; None and False both mean none
    stand_over: Optional[bool] = None
    lights: Optional[bool] = None
    lamp_off: Optional[bool] = None
    bump: Optional[bool] = None
    stand_over_s: Optional[float] = None   # how long someone stands over the table (None: 120-150 s)

    def __post_init__(self) -> None:
        if self.stand_over_s is not None and not (5.0 <= float(self.stand_over_s) <= 3600.0):
            raise ValueError(f"ClubOptions.stand_over_s={self.stand_over_s!r} must be in [5, 3600] s")

    @classmethod
    def from_names(cls, force: Sequence[str] = (), forbid: Sequence[str] = ()) -> "ClubOptions":
        """Options forcing the behaviours named in force on and those in forbid off; ValueError
        naming an unknown behaviour (and the allowed ones) or one named in both."""
        for name in list(force) + list(forbid):
            if name not in CLUB_BEHAVIOURS + CLUB_FAULTS:
                allowed = ", ".join(CLUB_BEHAVIOURS + CLUB_FAULTS)
                raise ValueError(f"unknown club behaviour {name!r}; allowed: {allowed}")
        both = sorted(set(force) & set(forbid))
        if both:
            raise ValueError(f"club behaviour {both[0]!r} is both forced on and off")
        return cls(**{n: True for n in force}, **{n: False for n in forbid})

    def as_dict(self) -> Dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def _seed_seq(rng: np.random.Generator) -> np.random.SeedSequence:
    bg = rng.bit_generator
    return getattr(bg, "seed_seq", None) or bg._seed_seq


class ClubPlanner:
    """Schedules a club session on a World: ``plan_next()`` until ``done()`` (never, with
    shots None: an endless table). Records what happened in ``happened`` and the strikers'
    appearances in ``players`` (World-clock seconds)."""

    def __init__(self, world: World, fps: float, shots: Optional[int], options: ClubOptions = ClubOptions()):
        self.world = world
        self.fps = float(fps)
        self.shots = shots
        self.options = options
        self.planned = 0
        rng = world.rng
        self.opponent = world.add_player()
        self._striker = 0
        n = shots if shots is not None else 0
        self._chosen = {name: self._decide(name) for name in CLUB_BEHAVIOURS}
        # where the once-per-session behaviours go (or the first chance after, when that place
        # cannot have it): a gap before shot 1..n-1, a shot 0..n-1, hand moves before shot 0..n-1
        # (1..n-1 when the first player is down on the shot from frame 0)
        self._quick_gap = int(rng.integers(1, n)) if n >= 2 else None
        self._passer_shot = int(rng.integers(0, n)) if n >= 1 else None
        first = 1 if self._chosen["in_view_at_start"] and n >= 2 else 0
        hand_gaps = [g for g in range(first, max(n, 1)) if g != self._quick_gap] or [first]
        self._hand_gap = {"respot_by_hand": int(hand_gaps[int(rng.integers(len(hand_gaps)))]),
                          "ball_in_hand": int(hand_gaps[int(rng.integers(len(hand_gaps)))])}
        self.happened: Dict[str, int] = {name: 0 for name in CLUB_BEHAVIOURS}
        self.players: List[dict] = []
        self._shot_player: Dict[int, int] = {}
        # the faults: forced ones only, in turn over the gaps, timed from a stream of their own
        # (spawned from the World's seed, so the World's own draws are untouched)
        forced = [f for f in CLUB_FAULTS if getattr(options, f)]
        gaps = list(range(1, n)) or [0]
        self._fault_gap = {f: gaps[j % len(gaps)] for j, f in enumerate(forced)}
        self._fault_rng = np.random.default_rng(_seed_seq(rng).spawn(1)[0])
        self.happened.update({f: 0 for f in forced})

    def _decide(self, name: str) -> bool:
        v = getattr(self.options, name)
        draw = float(self.world.rng.uniform())  # drawn either way: forcing one keeps the others' choices
        return bool(v) if v is not None else draw < CHANCE[name]

    def done(self) -> bool:
        return self.shots is not None and self.planned >= self.shots

    def _maybe(self, name: str) -> bool:
        """Per gap or per shot: forced on, forced off, or the seeded chance."""
        v = getattr(self.options, name)
        draw = float(self.world.rng.uniform())
        return bool(v) if v is not None else draw < CHANCE[name]

    def _once_here(self, name: str, k: int, slot: Optional[int]) -> bool:
        """A once-per-session behaviour is due at k: chosen, its place reached, not had yet."""
        if self.shots is None:
            return self._maybe(name)
        return self._chosen[name] and slot is not None and k >= slot and self.happened[name] == 0

    # ----- hand moves -----
    def _pocket_of(self, i: int) -> Optional[np.ndarray]:
        w = self.world
        if not w.shots:
            return None
        s = w.shots[-1]
        if not np.isfinite(s.physics.pot_t_s[i]):
            return None
        return np.asarray(w.modality.table.pockets()[int(s.physics.pot_pocket[i])].centre_mm, dtype=np.float64)

    def _spot_pairs(self, pos: np.ndarray, on: np.ndarray) -> List[tuple]:
        """(ball, spot) candidates for a re-spot by hand of a ball that lies on the table."""
        w = self.world
        m = w.modality
        L, W = m.table.length_mm, m.table.width_mm
        ids = w.ids
        out = []
        if m.name == "snooker":
            sp = snooker_spots(L, W)
            out = [(ids.index(c), sp[c]) for c in SNOOKER_COLOUR_ORDER if c in ids]
        elif m.name == "carom":
            out = [(i, (0.75 * L, W / 2.0)) for i, b in enumerate(m.balls) if b.colour == "red"]
            out += [(i, (0.25 * L, W / 2.0)) for i, b in enumerate(m.balls) if b.colour == "yellow"]
        else:
            out = [(i, (0.75 * L, W / 2.0)) for i, b in enumerate(m.balls) if b.id not in (CUE_BALL_ID, "black")]
        r = float(w.radius_mm.max())
        return [(i, s) for i, s in out if on[i] and float(np.hypot(*(pos[i] - np.asarray(s)))) > 3.0 * r]

    def _hand_moves(self, k: int, t: float) -> float:
        """Balls put back by hand before shot k, from time t on; returns when the last hand has
        gone (t when none)."""
        w = self.world
        rng = w.rng
        pos, on = w._state_after_last()
        if w.shots and w.frame_over(on):
            return t  # a re-rack: the balls are laid out, not carried
        m = w.modality
        ids = w.ids
        cue = ids.index(CUE_BALL_ID) if CUE_BALL_ID in ids else 0
        moves = []  # (kind, ball, from, to, from_pocket)
        if m.name == "snooker" and self.options.respot_by_hand is not False:
            reds_on = any(on[i] for i, b in enumerate(m.balls) if b.colour == "red")
            sp = snooker_spots(m.table.length_mm, m.table.width_mm)
            for c in SNOOKER_COLOUR_ORDER:
                i = ids.index(c) if c in ids else -1
                if i >= 0 and reds_on and not on[i] and self._pocket_of(i) is not None:
                    to = w._spot_or_near(sp[c], pos, on, i)
                    moves.append(("respot_by_hand", i, self._pocket_of(i), to, True))
                    pos[i], on[i] = to, True
        if not on[cue] and self.options.ball_in_hand is not False and self._pocket_of(cue) is not None:
            to = respot_cue_ball(m, pos, on, rng)
            moves.append(("ball_in_hand", cue, self._pocket_of(cue), to, True))
            pos[cue], on[cue] = to, True
        kinds = {mv[0] for mv in moves}
        if "respot_by_hand" not in kinds and self._once_here("respot_by_hand", k, self._hand_gap["respot_by_hand"]):
            pairs = self._spot_pairs(pos, on)
            if pairs:
                i, spot = pairs[int(rng.integers(len(pairs)))]
                on_wo = on.copy()
                on_wo[i] = False
                to = w._spot_or_near(spot, pos, on_wo, i)
                moves.append(("respot_by_hand", i, pos[i].copy(), to, False))
                pos[i] = to
        if "ball_in_hand" not in kinds and on[cue] and self._once_here("ball_in_hand", k, self._hand_gap["ball_in_hand"]):
            on_wo = on.copy()
            on_wo[cue] = False
            to = respot_cue_ball(m, pos, on_wo, rng)
            moves.append(("ball_in_hand", cue, pos[cue].copy(), to, False))
            pos[cue] = to
        for kind, i, a, b, from_pocket in moves:
            t_pick = t + float(rng.uniform(0.4, 1.0)) + HAND_REACH_S
            mv = w.add_hand_move("respot" if kind == "respot_by_hand" else "ball_in_hand", i, a, b, t_pick, from_pocket,
                                 player=self._striker)
            self.happened[kind] += 1
            t = mv.rig.t_gone_s
        return t

    # ----- shots -----
    def plan_next(self) -> None:
        w = self.world
        rng = w.rng
        k = self.planned
        t = w.horizon_s
        prev = w.shots[-1] if w.shots else None
        if prev is not None:
            # the striker goes on after a pot, else the opponent comes to the table
            potted = bool(np.any(np.isfinite(prev.physics.pot_t_s) & prev.start_on))
            if not potted:
                self._striker = self.opponent if self._striker == 0 else 0
        in_view = prev is None and self._chosen["in_view_at_start"]
        t_hands = t if in_view else self._hand_moves(k, t)
        if not in_view:
            t_hands = self._faults(k, t_hands)
        lean = self._maybe("lean_in")
        quick = t_hands == t and prev is not None and self._once_here("quick_follow_up", k, self._quick_gap)
        if in_view:
            t_enter = -2.0
            t_strike = float(rng.uniform(1.0, 5.0))
            self.happened["in_view_at_start"] += 1
        elif quick:
            t_enter = t + 0.3
            t_strike = t + float(rng.uniform(*QUICK_GAP_S))
            self.happened["quick_follow_up"] += 1
        else:
            if prev is None:
                wait = float(rng.uniform(0.3, 2.0)) if lean else float(rng.uniform(2.5, 5.0))
            else:
                wait = float(rng.uniform(0.3, 1.0)) if lean else float(rng.uniform(2.5, 5.0))
            if lean and prev is not None:
                self.happened["lean_in"] += 1
            t_enter = t_hands + wait
            aim = 2.0 + 8.0 * float(rng.uniform()) ** 3  # 2-10 s, mean 4
            t_strike = t_enter + ADDRESS_S + aim
        if prev is not None and prev.rig is not None and self._striker == self._rig_player(prev):
            t_enter = max(t_enter, prev.rig.t_gone_s)  # the same player cannot lean in before getting up
            t_strike = max(t_strike, t_enter + ADDRESS_S + 0.3)
        address = t_enter + (ADDRESS_S if not quick else 0.45)
        follow = self._maybe("follow_through")
        stay = float(rng.uniform(1.0, 2.5)) if follow else 0.35
        still = max(t_strike - w.horizon_s, 0.05)
        shot = w.plan_shot(still_before_s=still, fps=self.fps, rig_timing=RigTiming(t_enter, address, stay),
                           player=self._striker)
        if shot.rig is not None:
            if follow and shot.rig.t_leave_s - shot.t_strike_s >= 0.9:
                self.happened["follow_through"] += 1
            self.players.append({"shot": k, "player": self._striker, "t_enter_s": shot.rig.t_enter_s,
                                 "t_address_s": shot.rig.t_address_s, "t_strike_s": shot.t_strike_s,
                                 "t_leave_s": shot.rig.t_leave_s, "t_gone_s": shot.rig.t_gone_s})
        self._shot_player[k] = self._striker
        if self._once_here("passer_by", k, self._passer_shot):
            self._add_walker(shot)
        self.planned += 1

    # ----- faults of the room -----
    def _faults(self, k: int, t: float) -> float:
        """The forced faults due in the gap before shot k, from time t (the balls at rest);
        returns when the last is over."""
        w = self.world
        rng = self._fault_rng
        for name in CLUB_FAULTS:
            if self._fault_gap.get(name) != k or self.happened.get(name, 0):
                continue
            t0 = t + float(rng.uniform(0.5, 1.5))
            if name == "lights":
                dur = float(rng.uniform(1.5, 3.0))
                w.add_lights(t0, dur, float(rng.uniform(0.1, 0.2)))
                w.disturbances[-1].detail = "the lamps over the table switched off, the room's light left, and on again"
                t = t0 + dur + 0.5
            elif name == "lamp_off":
                lamp = int(rng.integers(4))  # of the renderer's canopy (modulo its lamps)
                w.disturbances.append(Disturbance("lamp_off", t0, float("inf"), lamp=lamp,
                                                  detail=f"lamp {lamp} of the table's lamps switched off for good"))
                t = t0 + 0.5
            elif name == "bump":
                ang = float(rng.uniform(0.0, 2.0 * np.pi))
                d = float(rng.uniform(15.0, 40.0))
                yaw = float(rng.uniform(0.3, 1.0) * rng.choice([-1.0, 1.0]))
                shift = (d * float(np.cos(ang)), d * float(np.sin(ang)), yaw)
                what = f"the camera knocked: moved {d:.0f} mm and turned {yaw:+.2f} deg"
                w.disturbances.append(Disturbance("bump", t0, t0 + 0.4, shift=shift, detail=what))
                t = t0 + 0.4 + 0.5
            else:
                t = self._stand_over(t0)
            self.happened[name] += 1
        return t

    def _stand_over(self, t0: float) -> float:
        """Someone over the table from t0 for stand_over_s without striking, pose after pose
        over the balls at rest; returns when they have gone."""
        w = self.world
        rng = self._fault_rng
        lo, hi = STAND_OVER_S
        given = self.options.stand_over_s
        total = float(given) if given is not None else float(rng.uniform(lo, hi))
        pos, on = w._state_after_last()
        for h in w.hand_moves:
            if not np.isfinite(h.t_release_s):
                pos[h.ball], on[h.ball] = h.rig.to_mm, True
        balls = np.flatnonzero(on)
        who = self.opponent if self._striker == 0 else 0
        poses = []
        t = t0
        end = t0 + total
        while t < end - 1.0:
            length = min(float(rng.uniform(*POSE_S)), end - t)
            length = max(length, 2.0)
            target = pos[int(balls[int(rng.integers(len(balls)))])] if len(balls) else \
                np.array([w.modality.table.length_mm / 2, w.modality.table.width_mm / 2])
            ang = float(rng.uniform(0.0, 2.0 * np.pi))
            with_cue = bool(rng.uniform() < 0.7)
            rig = w._rig(target, (np.cos(ang), np.sin(ang)), t, t + 0.6, None, t + length - 0.9, t + length,
                         with_cue=with_cue, reach=float(rng.uniform(1.0, 1.6)), player=who)
            poses.append(rig)
            t += length - 0.9 + float(rng.uniform(0.1, 0.4))  # the next pose comes in as this one gets up
        chain = PoseChain(tuple(poses))
        w.disturbances.append(Disturbance("stand_over", chain.t_enter_s, chain.t_gone_s, rig=chain,
                                          detail=f"someone over the table for {chain.t_gone_s - chain.t_enter_s:.0f} s "
                                                 f"without striking ({len(poses)} poses)"))
        return chain.t_gone_s

    def _rig_player(self, shot) -> int:
        return self._shot_player.get(shot.index, 0)

    def _add_walker(self, shot) -> None:
        w = self.world
        rng = w.rng
        t = w.modality.table
        speed = float(rng.uniform(1000.0, 1500.0))
        side = float(rng.choice([-1.0, 1.0]))
        direction = float(rng.choice([-1.0, 1.0]))
        # over the rail's middle while the balls roll
        cross_s = (t.length_mm + 1400.0) / speed
        mid = shot.t_strike_s + float(rng.uniform(0.2, 0.7)) * max(shot.t_end_s - shot.t_strike_s, 0.5)
        t0 = mid - cross_s / 2.0
        worn = {p[0] for p in w._players}
        shirts = [c for c in SLEEVES if c not in worn] or list(SLEEVES)
        walker = Walker(t0, side, direction, speed, (t.length_mm, t.width_mm), t.cushion_width_mm + t.rail_width_mm,
                        shirt_bgr=shirts[int(rng.integers(len(shirts)))], skin_bgr=SKINS[int(rng.integers(len(SKINS)))],
                        hair_bgr=HAIRS[int(rng.integers(len(HAIRS)))], reach_mm=float(rng.uniform(40.0, 140.0)))
        w.disturbances.append(Disturbance("passer_by", t0, walker.t_gone_s, rig=walker,
                                          detail="someone walking past along the rail, over the rail and cushion"))
        self.happened["passer_by"] += 1
