"""Ball physics on a billiards table: sliding, rolling, ball-ball and cushion collisions, pots.

Units are table millimetres and seconds, origin at the baize corner (0, 0), x along the long
side, y across (the frame of ``molt_core.table``). Each ball carries its centre velocity ``v``
and its "rolling velocity" ``u = omega x R`` (the centre velocity at which its current spin
would be pure rolling), both (2,) mm/s. The contact slip is ``v - u``:

- sliding (slip != 0): friction ``mu_slide * g`` opposes the slip; it slows ``v`` and spins up
  ``u`` at 5/2 the rate (a solid sphere), until ``v == u`` (natural roll at (5v + 2u) / 7);
- rolling: rolling resistance ``mu_roll * g`` slows ``v`` (``u`` follows) until the ball stops.

Inside each fixed time step (``dt_s``, 0.5 ms by default) motion is linear and the step is
processed event by event: the earliest ball-ball contact, cushion contact (a segment of the
cushion line, with the pocket mouths left open), jaw contact (the end points of those
segments) or pocket entry (ball centre crossing the pocket mouth circle) is found exactly,
resolved and recorded with its time, then the rest of the step continues. Friction acts at
the end of each step. The whole integration is one numba kernel; it is deterministic.
"""
from dataclasses import dataclass
from typing import List, Tuple

import numpy as np
from numba import njit

from molt_core.table import TableSpec

# Event kinds in the kernel's event table.
EV_COLLISION = 1
EV_CUSHION = 2
EV_POT = 3
EV_REST = 4

CUSHION_NAMES = ("top", "right", "bottom", "left")

G_MM_S2 = 9810.0


@dataclass(frozen=True)
class PhysicsParams:
    """Friction and restitution constants (dimensionless unless a unit is named)."""

    mu_slide: float = 0.2
    mu_roll: float = 0.01
    e_ball: float = 0.95
    e_cushion: float = 0.78
    cushion_tangent_loss: float = 0.05
    cushion_roll_fraction: float = 0.3
    dt_s: float = 0.0005
    sample_dt_s: float = 0.001
    t_max_s: float = 40.0

    def __post_init__(self) -> None:
        checks = (("mu_slide", 0.01, 1.0), ("mu_roll", 0.001, 0.1), ("e_ball", 0.1, 1.0),
                  ("e_cushion", 0.1, 1.0), ("cushion_tangent_loss", 0.0, 0.9),
                  ("cushion_roll_fraction", 0.0, 1.0), ("dt_s", 1e-5, 0.005),
                  ("sample_dt_s", 1e-4, 0.05), ("t_max_s", 0.1, 600.0))
        for name, lo, hi in checks:
            value = getattr(self, name)
            if not (lo <= value <= hi):
                raise ValueError(f"PhysicsParams.{name}={value} must be in [{lo}, {hi}]")
        ratio = self.sample_dt_s / self.dt_s
        if abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(f"PhysicsParams.sample_dt_s={self.sample_dt_s} must be a whole multiple of dt_s={self.dt_s}")

    def as_array(self) -> np.ndarray:
        """(9,) float64 for the kernel: mu_slide, mu_roll, g, e_ball, e_cushion, tangent loss,
        roll fraction, dt_s, t_max_s."""
        return np.array([self.mu_slide, self.mu_roll, G_MM_S2, self.e_ball, self.e_cushion,
                         self.cushion_tangent_loss, self.cushion_roll_fraction, self.dt_s,
                         self.t_max_s], dtype=np.float64)


@dataclass(frozen=True)
class Event:
    """One physical event. ``t_s`` from the strike; ``a`` a ball index; ``b`` the other ball
    (collision), the cushion index 0-3 (top, right, bottom, left) or the pocket index (pot)."""

    kind: int
    t_s: float
    a: int
    b: int
    x_mm: float
    y_mm: float


@dataclass
class PhysicsResult:
    """Sampled motion from the strike (t = 0) until every ball is still.

    t_s: (T,) float64 sample times. pos_mm: (T, n, 2) float64 ball centres (a potted ball keeps
    its pocket-entry point). vel_mm_s: (T, n, 2) float32. on_table: (T, n) bool.
    pot_t_s, pot_pocket: (n,) float64 / int64, NaN / -1 for balls not potted in this shot.
    duration_s: time the last ball stopped or dropped. events: in time order.
    """

    t_s: np.ndarray
    pos_mm: np.ndarray
    vel_mm_s: np.ndarray
    on_table: np.ndarray
    pot_t_s: np.ndarray
    pot_pocket: np.ndarray
    duration_s: float
    events: List[Event]

    def position_at(self, t_s: float) -> np.ndarray:
        """(n, 2) float64 centres at time ``t_s`` (linear between samples, clamped to the ends)."""
        t = float(t_s)
        if t <= self.t_s[0]:
            return self.pos_mm[0].copy()
        if t >= self.t_s[-1]:
            return self.pos_mm[-1].copy()
        dt = self.t_s[1] - self.t_s[0]
        k = int((t - self.t_s[0]) / dt)
        k = min(k, len(self.t_s) - 2)
        w = (t - self.t_s[k]) / dt
        return self.pos_mm[k] + (self.pos_mm[k + 1] - self.pos_mm[k]) * w  # exact for a ball at rest

    def positions_at(self, times_s: np.ndarray) -> np.ndarray:
        """(m,) times -> (m, n, 2) float64 centres, linear interpolation, clamped."""
        times = np.asarray(times_s, dtype=np.float64).ravel()
        dt = self.t_s[1] - self.t_s[0] if len(self.t_s) > 1 else 1.0
        f = np.clip((times - self.t_s[0]) / dt, 0.0, len(self.t_s) - 1.0)
        k = np.minimum(f.astype(np.int64), max(len(self.t_s) - 2, 0))
        w = (f - k)[:, None, None]
        if len(self.t_s) == 1:
            return np.repeat(self.pos_mm[:1], len(times), axis=0)
        return self.pos_mm[k] + (self.pos_mm[k + 1] - self.pos_mm[k]) * w

    def speeds_at(self, times_s: np.ndarray) -> np.ndarray:
        """(m,) times -> (m, n) float64 speeds in mm/s (nearest sample)."""
        times = np.asarray(times_s, dtype=np.float64).ravel()
        dt = self.t_s[1] - self.t_s[0] if len(self.t_s) > 1 else 1.0
        k = np.clip(np.round((times - self.t_s[0]) / dt).astype(np.int64), 0, len(self.t_s) - 1)
        v = self.vel_mm_s[k].astype(np.float64)
        return np.sqrt((v ** 2).sum(axis=2))


def cushion_segments(table: TableSpec) -> np.ndarray:
    """(S, 5) float64 cushion segments on the baize edge: x0, y0, x1, y1, cushion index.

    Without pockets each cushion is one full side. With pockets the corner mouths leave the
    first ``1.35 * corner radius`` of each side open and the side pockets ``side radius``
    either side of the middle of the long sides: the segment end points are the jaws.
    """
    L, W = table.length_mm, table.width_mm
    if not table.has_pockets:
        return np.array([[0.0, 0.0, L, 0.0, 0], [L, 0.0, L, W, 1], [L, W, 0.0, W, 2], [0.0, W, 0.0, 0.0, 3]], dtype=np.float64)
    ac = 1.35 * table.corner_pocket_radius_mm
    a_s = table.side_pocket_radius_mm
    segs = []
    if a_s > 0.0:
        segs += [[ac, 0.0, L / 2 - a_s, 0.0, 0], [L / 2 + a_s, 0.0, L - ac, 0.0, 0]]
        segs += [[L - ac, W, L / 2 + a_s, W, 2], [L / 2 - a_s, W, ac, W, 2]]
    else:
        segs += [[ac, 0.0, L - ac, 0.0, 0], [L - ac, W, ac, W, 2]]
    segs += [[L, ac, L, W - ac, 1], [0.0, W - ac, 0.0, ac, 3]]
    return np.array(segs, dtype=np.float64)


def pocket_array(table: TableSpec) -> np.ndarray:
    """(P, 3) float64: pocket centre x, y and mouth radius in mm, in TableSpec.pockets() order."""
    pk = table.pockets()
    if not pk:
        return np.zeros((0, 3), dtype=np.float64)
    return np.array([[p.centre_mm[0], p.centre_mm[1], p.radius_mm] for p in pk], dtype=np.float64)


def simulate_motion(table: TableSpec, radius_mm: np.ndarray, pos_mm: np.ndarray, vel_mm_s: np.ndarray,
                    roll_mm_s: np.ndarray, on_table: np.ndarray, params: PhysicsParams = PhysicsParams()) -> PhysicsResult:
    """Integrate a shot from its initial state until every ball is still.

    radius_mm: (n,) float64. pos_mm: (n, 2) float64 centres. vel_mm_s: (n, 2) centre velocities
    just after the strike. roll_mm_s: (n, 2) rolling velocities (0 for a centre-ball stun hit,
    positive along v for top spin, negative for screw). on_table: (n,) bool, balls already off
    the table take no part. Raises ValueError on bad shapes, NaNs or balls off the baize.
    """
    pos = np.ascontiguousarray(pos_mm, dtype=np.float64)
    n = pos.shape[0] if pos.ndim == 2 else -1
    if pos.ndim != 2 or pos.shape[1] != 2 or n < 1:
        raise ValueError(f"pos_mm must have shape (n, 2), got {np.shape(pos_mm)}")
    rad = np.ascontiguousarray(radius_mm, dtype=np.float64).reshape(-1)
    vel = np.ascontiguousarray(vel_mm_s, dtype=np.float64)
    roll = np.ascontiguousarray(roll_mm_s, dtype=np.float64)
    act = np.ascontiguousarray(on_table, dtype=np.bool_).reshape(-1)
    for name, arr, shape in (("radius_mm", rad, (n,)), ("vel_mm_s", vel, (n, 2)), ("roll_mm_s", roll, (n, 2)), ("on_table", act, (n,))):
        if arr.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    for name, arr in (("pos_mm", pos), ("vel_mm_s", vel), ("roll_mm_s", roll), ("radius_mm", rad)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or infinite values")
    if np.any(rad <= 0.0):
        raise ValueError("radius_mm must be positive")
    L, W = table.length_mm, table.width_mm
    segs = cushion_segments(table)
    pockets = pocket_array(table)
    for i in np.flatnonzero(act):
        x, y = pos[i]
        within = rad[i] - 1e-6 <= x <= L - rad[i] + 1e-6 and rad[i] - 1e-6 <= y <= W - rad[i] + 1e-6
        # a ball may also rest in a pocket's mouth, past the cushion line but not in the pocket
        if len(pockets):
            dp = np.hypot(pockets[:, 0] - x, pockets[:, 1] - y)
            in_mouth = 0.0 <= x <= L and 0.0 <= y <= W and not np.any(dp < pockets[:, 2]) and \
                bool(np.any(dp < 1.35 * pockets[:, 2] + rad[i]))
        else:
            in_mouth = False
        if not (within or in_mouth):
            raise ValueError(f"ball {i} at ({x:.1f}, {y:.1f}) mm is not on the baize [r, {L} - r] x [r, {W} - r]")
    geo = np.array([L, W], dtype=np.float64)
    every = int(round(params.sample_dt_s / params.dt_s))
    n_samples = int(params.t_max_s / params.sample_dt_s) + 2
    out_pos = np.zeros((n_samples, n, 2), dtype=np.float64)
    out_vel = np.zeros((n_samples, n, 2), dtype=np.float32)
    out_act = np.zeros((n_samples, n), dtype=np.bool_)
    ev_f = np.zeros((8192, 3), dtype=np.float64)   # t, x, y
    ev_i = np.zeros((8192, 3), dtype=np.int64)     # kind, a, b
    pot_t = np.full(n, np.nan)
    pot_k = np.full(n, -1, dtype=np.int64)
    counts = _integrate(pos.copy(), vel.copy(), roll.copy(), act.copy(), rad, geo, segs, pockets,
                        params.as_array(), every, out_pos, out_vel, out_act, ev_f, ev_i, pot_t, pot_k)
    n_out, n_ev, t_end_s = int(counts[0]), int(counts[1]), float(counts[2])
    if n_ev >= ev_f.shape[0]:
        raise RuntimeError("physics: event table overflowed (a ball trapped between others?)")
    events = [Event(int(ev_i[k, 0]), float(ev_f[k, 0]), int(ev_i[k, 1]), int(ev_i[k, 2]), float(ev_f[k, 1]), float(ev_f[k, 2]))
              for k in range(n_ev)]
    t = np.arange(n_out, dtype=np.float64) * params.sample_dt_s
    return PhysicsResult(t, out_pos[:n_out].copy(), out_vel[:n_out].copy(), out_act[:n_out].copy(), pot_t, pot_k, t_end_s, events)


@njit(cache=True, nogil=True)
def _toi_ball(px, py, vx, vy, qx, qy, wx, wy, rsum):
    """Earliest t >= 0 at which two linearly moving discs touch while approaching, else inf."""
    dx = qx - px
    dy = qy - py
    rx = wx - vx
    ry = wy - vy
    b = dx * rx + dy * ry
    if b >= 0.0:
        return np.inf
    c = dx * dx + dy * dy - rsum * rsum
    if c <= 0.0:
        return 0.0
    a = rx * rx + ry * ry
    disc = b * b - a * c
    if disc < 0.0:
        return np.inf
    return (-b - np.sqrt(disc)) / a


@njit(cache=True, nogil=True)
def _record(ev_f, ev_i, n_ev, kind, t, a, b, x, y):
    if n_ev < ev_f.shape[0]:
        ev_f[n_ev, 0] = t
        ev_f[n_ev, 1] = x
        ev_f[n_ev, 2] = y
        ev_i[n_ev, 0] = kind
        ev_i[n_ev, 1] = a
        ev_i[n_ev, 2] = b
    return n_ev + 1


@njit(cache=True, nogil=True)
def _integrate(pos, vel, roll, act, rad, geo, segs, pockets, prm, every,
               out_pos, out_vel, out_act, ev_f, ev_i, pot_t, pot_k):
    mu_s = prm[0]
    mu_r = prm[1]
    g = prm[2]
    e_b = prm[3]
    e_c = prm[4]
    t_loss = prm[5]
    roll_frac = prm[6]
    dt = prm[7]
    t_max = prm[8]
    n = pos.shape[0]
    n_seg = segs.shape[0]
    n_pk = pockets.shape[0]
    L = geo[0]
    W = geo[1]
    moving = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        moving[i] = act[i] and (vel[i, 0] != 0.0 or vel[i, 1] != 0.0 or roll[i, 0] != 0.0 or roll[i, 1] != 0.0)
    n_ev = 0
    n_out = 0
    step = 0
    t = 0.0
    t_end = 0.0
    while True:
        if step % every == 0:
            if n_out < out_pos.shape[0]:
                for i in range(n):
                    out_pos[n_out, i, 0] = pos[i, 0]
                    out_pos[n_out, i, 1] = pos[i, 1]
                    out_vel[n_out, i, 0] = vel[i, 0]
                    out_vel[n_out, i, 1] = vel[i, 1]
                    out_act[n_out, i] = act[i]
                n_out += 1
        any_moving = False
        for i in range(n):
            if moving[i]:
                any_moving = True
        if (not any_moving and step % every == 0) or t >= t_max or n_out >= out_pos.shape[0]:
            break  # (the last sample, taken above, shows every ball still)
        # --- event-driven linear motion inside [t, t + dt] ---
        rem = dt
        t_in = t
        n_step_events = 0
        while n_step_events < 256:
            best = rem
            kind = 0
            ia = -1
            ib = -1
            for i in range(n):
                if not moving[i]:
                    continue
                vx = vel[i, 0]
                vy = vel[i, 1]
                r = rad[i]
                for s in range(n_seg):
                    x0 = segs[s, 0]
                    y0 = segs[s, 1]
                    ex = segs[s, 2] - x0
                    ey = segs[s, 3] - y0
                    ln = np.sqrt(ex * ex + ey * ey)
                    tx = ex / ln
                    ty = ey / ln
                    nx = ty   # inward normal: the segments run clockwise round the table
                    ny = -tx
                    nx = -nx
                    ny = -ny
                    dist = (pos[i, 0] - x0) * nx + (pos[i, 1] - y0) * ny
                    vn = vx * nx + vy * ny
                    if vn < 0.0 and dist > 0.0:
                        tc = (dist - r) / (-vn)
                        if tc < 0.0:
                            tc = 0.0
                        if tc < best:
                            cx = pos[i, 0] + vx * tc - x0
                            cy = pos[i, 1] + vy * tc - y0
                            along = cx * tx + cy * ty
                            if 0.0 <= along <= ln:
                                best = tc
                                kind = EV_CUSHION
                                ia = i
                                ib = s
                    if n_pk > 0:
                        # the two jaw points (segment ends) as fixed discs of radius 0
                        for e in range(2):
                            jx = segs[s, 2 * e]
                            jy = segs[s, 2 * e + 1]
                            tc = _toi_ball(pos[i, 0], pos[i, 1], vx, vy, jx, jy, 0.0, 0.0, r)
                            if tc < best:
                                best = tc
                                kind = EV_CUSHION + 100 + e
                                ia = i
                                ib = s
                for k in range(n_pk):
                    dx = pos[i, 0] - pockets[k, 0]
                    dy = pos[i, 1] - pockets[k, 1]
                    rp = pockets[k, 2]
                    c = dx * dx + dy * dy - rp * rp
                    bb = dx * vx + dy * vy
                    if c <= 0.0:
                        tc = 0.0
                    elif bb < 0.0:
                        a = vx * vx + vy * vy
                        disc = bb * bb - a * c
                        tc = np.inf
                        if disc >= 0.0:
                            tc = (-bb - np.sqrt(disc)) / a
                    else:
                        tc = np.inf
                    if tc < best:
                        best = tc
                        kind = EV_POT
                        ia = i
                        ib = k
                for j in range(n):
                    if j == i or not act[j]:
                        continue
                    if moving[j] and j < i:
                        continue  # the pair was examined from j
                    tc = _toi_ball(pos[i, 0], pos[i, 1], vx, vy, pos[j, 0], pos[j, 1], vel[j, 0], vel[j, 1], r + rad[j])
                    if tc < best:
                        best = tc
                        kind = EV_COLLISION
                        ia = i
                        ib = j
            if kind == 0:
                break
            # advance everything to the event
            for i in range(n):
                if moving[i]:
                    pos[i, 0] += vel[i, 0] * best
                    pos[i, 1] += vel[i, 1] * best
            rem -= best
            t_ev = t_in + (dt - rem)
            n_step_events += 1
            if kind == EV_COLLISION:
                i = ia
                j = ib
                dx = pos[j, 0] - pos[i, 0]
                dy = pos[j, 1] - pos[i, 1]
                d = np.sqrt(dx * dx + dy * dy)
                nx = dx / d
                ny = dy / d
                app = (vel[i, 0] - vel[j, 0]) * nx + (vel[i, 1] - vel[j, 1]) * ny
                if app > 0.0:
                    imp = 0.5 * (1.0 + e_b) * app
                    vel[i, 0] -= imp * nx
                    vel[i, 1] -= imp * ny
                    vel[j, 0] += imp * nx
                    vel[j, 1] += imp * ny
                    moving[j] = True
                    moving[i] = True
                    a_id = i
                    b_id = j
                    if j < i:
                        a_id = j
                        b_id = i
                    n_ev = _record(ev_f, ev_i, n_ev, EV_COLLISION, t_ev, a_id, b_id,
                                   pos[i, 0] + nx * rad[i], pos[i, 1] + ny * rad[i])
            elif kind == EV_POT:
                i = ia
                act[i] = False
                moving[i] = False
                vel[i, 0] = 0.0
                vel[i, 1] = 0.0
                roll[i, 0] = 0.0
                roll[i, 1] = 0.0
                pot_t[i] = t_ev
                pot_k[i] = ib
                if t_ev > t_end:
                    t_end = t_ev
                n_ev = _record(ev_f, ev_i, n_ev, EV_POT, t_ev, i, ib, pos[i, 0], pos[i, 1])
            else:
                i = ia
                s = ib
                if kind == EV_CUSHION:
                    ex = segs[s, 2] - segs[s, 0]
                    ey = segs[s, 3] - segs[s, 1]
                    ln = np.sqrt(ex * ex + ey * ey)
                    nx = -ey / ln
                    ny = ex / ln
                else:
                    e = kind - EV_CUSHION - 100
                    nx = pos[i, 0] - segs[s, 2 * e]
                    ny = pos[i, 1] - segs[s, 2 * e + 1]
                    d = np.sqrt(nx * nx + ny * ny)
                    nx /= d
                    ny /= d
                vn = vel[i, 0] * nx + vel[i, 1] * ny
                if vn < 0.0:
                    vtx = vel[i, 0] - vn * nx
                    vty = vel[i, 1] - vn * ny
                    vn2 = -e_c * vn
                    vel[i, 0] = vtx * (1.0 - t_loss) + vn2 * nx
                    vel[i, 1] = vty * (1.0 - t_loss) + vn2 * ny
                    un = roll[i, 0] * nx + roll[i, 1] * ny
                    utx = roll[i, 0] - un * nx
                    uty = roll[i, 1] - un * ny
                    roll[i, 0] = utx + roll_frac * vn2 * nx
                    roll[i, 1] = uty + roll_frac * vn2 * ny
                    n_ev = _record(ev_f, ev_i, n_ev, EV_CUSHION, t_ev, i, int(segs[s, 4]), pos[i, 0], pos[i, 1])
        for i in range(n):
            if moving[i]:
                pos[i, 0] += vel[i, 0] * rem
                pos[i, 1] += vel[i, 1] * rem
        # a ball pushed over the baize edge (a squeezed jaw) drops into the nearest pocket
        if n_pk > 0:
            for i in range(n):
                if act[i] and (pos[i, 0] < 0.0 or pos[i, 0] > L or pos[i, 1] < 0.0 or pos[i, 1] > W):
                    kbest = 0
                    dbest = np.inf
                    for k in range(n_pk):
                        d = (pos[i, 0] - pockets[k, 0]) ** 2 + (pos[i, 1] - pockets[k, 1]) ** 2
                        if d < dbest:
                            dbest = d
                            kbest = k
                    act[i] = False
                    moving[i] = False
                    vel[i, 0] = 0.0
                    vel[i, 1] = 0.0
                    pot_t[i] = t + dt
                    pot_k[i] = kbest
                    t_end = max(t_end, t + dt)
                    n_ev = _record(ev_f, ev_i, n_ev, EV_POT, t + dt, i, kbest, pos[i, 0], pos[i, 1])
        t += dt
        step += 1
        # --- friction over the step ---
        for i in range(n):
            if not moving[i]:
                continue
            sx = vel[i, 0] - roll[i, 0]
            sy = vel[i, 1] - roll[i, 1]
            slip = np.sqrt(sx * sx + sy * sy)
            if slip > 3.5 * mu_s * g * dt:
                dv = mu_s * g * dt / slip
                vel[i, 0] -= dv * sx
                vel[i, 1] -= dv * sy
                roll[i, 0] += 2.5 * dv * sx
                roll[i, 1] += 2.5 * dv * sy
            else:
                vx = (5.0 * vel[i, 0] + 2.0 * roll[i, 0]) / 7.0
                vy = (5.0 * vel[i, 1] + 2.0 * roll[i, 1]) / 7.0
                sp = np.sqrt(vx * vx + vy * vy)
                dec = mu_r * g * dt
                if sp <= dec:
                    t_rest = t - dt + sp / (mu_r * g)
                    vel[i, 0] = 0.0
                    vel[i, 1] = 0.0
                    roll[i, 0] = 0.0
                    roll[i, 1] = 0.0
                    moving[i] = False
                    if t_rest > t_end:
                        t_end = t_rest
                    n_ev = _record(ev_f, ev_i, n_ev, EV_REST, t_rest, i, -1, pos[i, 0], pos[i, 1])
                else:
                    f = (sp - dec) / sp
                    vel[i, 0] = vx * f
                    vel[i, 1] = vy * f
                    roll[i, 0] = vel[i, 0]
                    roll[i, 1] = vel[i, 1]
    res = np.zeros(3)
    res[0] = n_out
    res[1] = n_ev
    res[2] = t_end
    return res
