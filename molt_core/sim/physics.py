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
from typing import List

import numpy as np

from molt_core.sim.physics_kernel import EV_COLLISION, EV_CUSHION, EV_POT, EV_REST, integrate
from molt_core.table import TableSpec

__all__ = ["EV_COLLISION", "EV_CUSHION", "EV_POT", "EV_REST", "CUSHION_NAMES", "G_MM_S2", "PhysicsParams", "Event",
           "PhysicsResult", "cushion_segments", "pocket_array", "pocket_line_array", "simulate_motion"]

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
    either side of the middle of the long sides: the segment end points are the jaws. The
    jaws are measured from each pocket's point on the cushion lines (``PocketSpec.line_mm``,
    as ``molt_core.insights.pockets.jaw_points`` reads them), so a hole set back from the line
    (``TableSpec.*_pocket_setback_mm``) moves the hole, not the cushion ends.
    """
    L, W = table.length_mm, table.width_mm
    if not table.has_pockets:
        return np.array([[0.0, 0.0, L, 0.0, 0], [L, 0.0, L, W, 1], [L, W, 0.0, W, 2], [0.0, W, 0.0, 0.0, 3]], dtype=np.float64)
    ac = 1.35 * table.corner_pocket_radius_mm
    a_s = table.side_pocket_radius_mm
    # the corners' line points are the rectangle's corners; the side pockets' (TableSpec.pockets()
    # 4 and 5, on y = 0 and y = W) the long sides' middles
    xs = [p.line_mm[0] for p in table.pockets() if p.kind == "side"]
    segs = []
    if a_s > 0.0:
        segs += [[ac, 0.0, xs[0] - a_s, 0.0, 0], [xs[0] + a_s, 0.0, L - ac, 0.0, 0]]
        segs += [[L - ac, W, xs[1] + a_s, W, 2], [xs[1] - a_s, W, ac, W, 2]]
    else:
        segs += [[ac, 0.0, L - ac, 0.0, 0], [L - ac, W, ac, W, 2]]
    segs += [[L, ac, L, W - ac, 1], [0.0, W - ac, 0.0, ac, 3]]
    return np.array(segs, dtype=np.float64)


def pocket_array(table: TableSpec) -> np.ndarray:
    """(P, 3) float64: pocket centre x, y and mouth radius in mm, in TableSpec.pockets() order
    (the hole's centre: beyond the cushion line when the table sets it back)."""
    pk = table.pockets()
    if not pk:
        return np.zeros((0, 3), dtype=np.float64)
    return np.array([[p.centre_mm[0], p.centre_mm[1], p.radius_mm] for p in pk], dtype=np.float64)


def pocket_line_array(table: TableSpec) -> np.ndarray:
    """(P, 2) float64: each pocket's point on the cushion lines, in TableSpec.pockets() order
    (equal to its centre unless the hole is set back)."""
    pk = table.pockets()
    return np.array([p.line_mm for p in pk], dtype=np.float64).reshape(-1, 2)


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
    pk_line = pocket_line_array(table)
    for i in np.flatnonzero(act):
        x, y = pos[i]
        within = rad[i] - 1e-6 <= x <= L - rad[i] + 1e-6 and rad[i] - 1e-6 <= y <= W - rad[i] + 1e-6
        # a ball may also rest in a pocket's mouth (about the pocket's point on the lines), past
        # the cushion line but not in the hole (about its centre, set back or not)
        if len(pockets):
            dp = np.hypot(pockets[:, 0] - x, pockets[:, 1] - y)
            dm = np.hypot(pk_line[:, 0] - x, pk_line[:, 1] - y)
            in_mouth = 0.0 <= x <= L and 0.0 <= y <= W and not np.any(dp < pockets[:, 2]) and \
                bool(np.any(dm < 1.35 * pockets[:, 2] + rad[i]))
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
    counts = integrate(pos.copy(), vel.copy(), roll.copy(), act.copy(), rad, geo, segs, pockets,
                       pk_line, params.as_array(), every, out_pos, out_vel, out_act, ev_f, ev_i, pot_t, pot_k)
    n_out, n_ev, t_end_s = int(counts[0]), int(counts[1]), float(counts[2])
    if n_ev >= ev_f.shape[0]:
        raise RuntimeError("physics: event table overflowed (a ball trapped between others?)")
    events = [Event(int(ev_i[k, 0]), float(ev_f[k, 0]), int(ev_i[k, 1]), int(ev_i[k, 2]), float(ev_f[k, 1]), float(ev_f[k, 2]))
              for k in range(n_ev)]
    t = np.arange(n_out, dtype=np.float64) * params.sample_dt_s
    return PhysicsResult(t, out_pos[:n_out].copy(), out_vel[:n_out].copy(), out_act[:n_out].copy(), pot_t, pot_k, t_end_s, events)
