"""People at the table who are not striking: a hand that carries a ball (a colour re-spotted, the
cue ball in hand), a second person walking past along a long rail, and someone standing over
the table for minutes without striking (``PoseChain``).

All answer the renderer as ``molt_core.sim.arm.ArmRig`` does: ``active(t)``, ``parts(t)`` (body
parts in table millimetres, heights above the baize) and ``t_enter_s`` / ``t_gone_s``.
"""
from dataclasses import dataclass
from typing import Any, List, Tuple

import numpy as np

Part = Tuple[str, np.ndarray, np.ndarray, Tuple[int, int, int]]
HAND_REACH_S = 0.6      # from outside the rail to the ball, and back
HAND_HOLD_S = 0.2       # the ball is let go this long before the hand withdraws
CARRY_LIFT_MM = 40.0    # how far the carried ball is raised above the baize
CARRY_SPEED_MM_S = 900.0


def _ease(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def _p(v2: np.ndarray, h: float) -> np.ndarray:
    return np.array([float(v2[0]), float(v2[1]), float(h)])


def rail_outside(point_mm: np.ndarray, table_mm: Tuple[float, float], rail_mm: float, out_mm: float) -> Tuple[np.ndarray, np.ndarray]:
    """(point, outward unit normal): the place ``out_mm`` beyond the outer edge of the rail
    nearest to point_mm (table mm), along that rail's outward normal."""
    x, y = float(point_mm[0]), float(point_mm[1])
    L, W = table_mm
    d = {(0.0, -1.0): y, (0.0, 1.0): W - y, (-1.0, 0.0): x, (1.0, 0.0): L - x}
    n = min(d, key=lambda k: d[k])
    nv = np.array(n)
    p = np.array([x, y])
    if n[1] != 0.0:
        p[1] = -rail_mm - out_mm if n[1] < 0 else W + rail_mm + out_mm
    else:
        p[0] = -rail_mm - out_mm if n[0] < 0 else L + rail_mm + out_mm
    return p, nv


@dataclass(frozen=True)
class HandCarry:
    """A hand reaches in from the nearest rail, picks a ball up at from_mm (a pocket, or where
    the ball lies), carries it to to_mm, lets go and withdraws.

    t_pick_s: the ball leaves from_mm; t_place_s: it is down at to_mm. The hand arrives
    HAND_REACH_S before t_pick_s and is gone HAND_HOLD_S + HAND_REACH_S after t_place_s.
    ball_radius_mm: the carried ball's. table_mm: baize (length, width); rail_mm: cushion plus
    rail width.
    """

    from_mm: Tuple[float, float]
    to_mm: Tuple[float, float]
    t_pick_s: float
    t_place_s: float
    ball_radius_mm: float
    table_mm: Tuple[float, float]
    rail_mm: float
    sleeve_bgr: Tuple[int, int, int] = (60, 40, 30)
    skin_bgr: Tuple[int, int, int] = (120, 150, 205)

    @property
    def t_enter_s(self) -> float:
        return self.t_pick_s - HAND_REACH_S

    @property
    def t_gone_s(self) -> float:
        return self.t_place_s + HAND_HOLD_S + HAND_REACH_S

    def active(self, t: float) -> bool:
        return self.t_enter_s <= t <= self.t_gone_s

    def ball_at(self, t: float) -> Tuple[np.ndarray, float]:
        """(centre (2,) table mm, lift mm above resting) of the carried ball at t in
        [t_pick_s, t_place_s]: raised at the start, moved, lowered at the end."""
        a, b = np.asarray(self.from_mm, float), np.asarray(self.to_mm, float)
        span = max(self.t_place_s - self.t_pick_s, 1e-6)
        u = (t - self.t_pick_s) / span
        xy = a + (b - a) * _ease(u)
        lift = CARRY_LIFT_MM * min(1.0, 4.0 * u, 4.0 * (1.0 - u)) if 0.0 < u < 1.0 else 0.0
        return xy, float(lift)

    def _hand_xy(self, t: float) -> Tuple[np.ndarray, float]:
        """The palm's centre and its height."""
        r = self.ball_radius_mm
        top = 2.0 * r + 8.0
        if t < self.t_pick_s:
            home, _ = rail_outside(np.asarray(self.from_mm, float), self.table_mm, self.rail_mm, 300.0)
            u = _ease((t - self.t_enter_s) / HAND_REACH_S)
            return home + (np.asarray(self.from_mm, float) - home) * u, top + 200.0 * (1.0 - u)
        if t <= self.t_place_s + HAND_HOLD_S:
            xy, lift = self.ball_at(min(t, self.t_place_s))
            return xy, top + lift
        home, _ = rail_outside(np.asarray(self.to_mm, float), self.table_mm, self.rail_mm, 300.0)
        u = _ease((t - self.t_place_s - HAND_HOLD_S) / HAND_REACH_S)
        b = np.asarray(self.to_mm, float)
        return b + (home - b) * u, top + 200.0 * u

    def parts(self, t: float) -> List[Part]:
        """Forearm, upper arm, palm and fingers over the ball (the camera sees part of it)."""
        if not self.active(t):
            return []
        hand, h = self._hand_xy(t)
        shoulder, nv = rail_outside(hand, self.table_mm, self.rail_mm, 220.0)
        to_body = shoulder - hand
        ln = float(np.hypot(*to_body)) or 1.0
        d = to_body / ln                     # from the hand towards the body
        perp = np.array([-d[1], d[0]])
        r = self.ball_radius_mm
        palm = hand + d * 0.55 * r           # the palm sits behind the ball, the fingers over it
        wrist = palm + d * 70.0
        elbow = 0.5 * (wrist + shoulder) + perp * 40.0
        out: List[Part] = [
            ("capsule", np.array([_p(wrist, h + 20.0), _p(elbow, h + 140.0)]), np.array([62.0, 82.0]), self.sleeve_bgr),
            ("capsule", np.array([_p(elbow, h + 140.0), _p(shoulder, h + 330.0)]), np.array([90.0, 105.0]), self.sleeve_bgr),
            ("ellipse", np.array([_p(palm, h + 15.0), _p(palm + d * 45.0, h + 15.0)]), np.array([78.0, 0.0]), self.skin_bgr),
        ]
        for f in (-1.0, -0.33, 0.33, 1.0):
            base = palm + perp * 22.0 * f
            tip = hand - d * 0.35 * r + perp * 26.0 * f
            out.append(("capsule", np.array([_p(base, h + 10.0), _p(tip, h - 0.25 * r)]), np.array([17.0, 14.0]), self.skin_bgr))
        return out


@dataclass(frozen=True)
class Walker:
    """Someone walking past along a long rail, the near shoulder and a trailing hand over the
    rail and the cushion. side: -1 along y = 0 (the first long side), +1 along y = width.
    direction: +1 walking towards +x. speed_mm_s: walking speed."""

    t_enter_s: float
    side: float
    direction: float
    speed_mm_s: float
    table_mm: Tuple[float, float]
    rail_mm: float
    shirt_bgr: Tuple[int, int, int] = (40, 40, 150)
    skin_bgr: Tuple[int, int, int] = (90, 120, 170)
    hair_bgr: Tuple[int, int, int] = (30, 55, 90)
    reach_mm: float = 90.0   # how far the trailing hand comes over the rail's inner edge

    @property
    def start_x_mm(self) -> float:
        return -700.0 if self.direction > 0 else self.table_mm[0] + 700.0

    @property
    def t_gone_s(self) -> float:
        return self.t_enter_s + (self.table_mm[0] + 1400.0) / self.speed_mm_s

    def active(self, t: float) -> bool:
        return self.t_enter_s <= t <= self.t_gone_s

    def parts(self, t: float) -> List[Part]:
        if not self.active(t):
            return []
        L, W = self.table_mm
        x = self.start_x_mm + self.direction * self.speed_mm_s * (t - self.t_enter_s)
        inward = -self.side                   # towards the table across the rail
        edge = 0.0 if self.side < 0 else W    # the baize edge on this side
        rail_out = edge + self.side * self.rail_mm
        yc = rail_out + self.side * 150.0     # the body's centre line, outside the rail
        step = np.sin(2.0 * np.pi * 0.9 * (t - self.t_enter_s))
        fwd = np.array([self.direction, 0.0])
        inner_sh = np.array([x, yc + inward * 210.0])
        outer_sh = np.array([x, yc - inward * 210.0])
        head = np.array([x + self.direction * 25.0, yc])
        hand = np.array([x - self.direction * 180.0 + 40.0 * step, edge + inward * self.reach_mm])
        elbow = 0.5 * (inner_sh + hand) + fwd * 30.0
        swing = outer_sh + fwd * 170.0 * step + np.array([0.0, -inward * 40.0])
        return [
            ("capsule", np.array([_p(hand, 70.0), _p(elbow, 260.0)]), np.array([60.0, 80.0]), self.shirt_bgr),
            ("capsule", np.array([_p(elbow, 260.0), _p(inner_sh, 520.0)]), np.array([85.0, 100.0]), self.shirt_bgr),
            ("ellipse", np.array([_p(hand, 60.0), _p(hand - fwd * 50.0, 60.0)]), np.array([75.0, 0.0]), self.skin_bgr),
            ("capsule", np.array([_p(outer_sh, 520.0), _p(swing, 300.0)]), np.array([95.0, 80.0]), self.shirt_bgr),
            ("capsule", np.array([_p(inner_sh, 540.0), _p(outer_sh, 540.0)]), np.array([220.0, 220.0]), self.shirt_bgr),
            ("ellipse", np.array([_p(head, 640.0), _p(head + fwd * 105.0, 640.0)]), np.array([155.0, 0.0]), self.hair_bgr),
        ]


@dataclass(frozen=True)
class PoseChain:
    """Someone over the table for a long while without striking: one pose after another (each
    an ``ArmRig`` with no strike: leaning in over a ball, the cue feathering or an arm resting
    on the cloth), each coming in as the one before gets up, so the person never leaves the
    table between them. Answers the renderer as an ArmRig does."""

    poses: Tuple[Any, ...]

    @property
    def t_enter_s(self) -> float:
        return float(self.poses[0].t_enter_s)

    @property
    def t_gone_s(self) -> float:
        return float(self.poses[-1].t_gone_s)

    def active(self, t: float) -> bool:
        return self.t_enter_s <= t <= self.t_gone_s

    def parts(self, t: float) -> List[Part]:
        out: List[Part] = []
        for p in self.poses:
            if p.active(t):
                out += p.parts(t)
        return out
