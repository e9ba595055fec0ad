"""Cushion contacts of slow balls that show no velocity jump (for ``molt_core.insights.events``).

A fast ball's bounce is a jump in its fitted velocity, and ``bounces.jump_cushions`` reads it. A slow
ball's is not: at 20 fps a ball arriving at a few mm per frame turns round within a frame or two,
the partition cuts that stretch into short pieces joined with continuous velocity (kinks), and
the fit bends smoothly through the turn. Friction only slows a ball along its own motion; it
never turns the motion towards a cushion line into motion away from it. So:

- turn: the fitted normal velocity at a line goes from towards it (at least
  ``EventParams.turn_min_mm_s``) to away from it (as much) within ``TURN_WINDOW_FRAMES`` while the
  centre touches the line (the cushion tolerance), away from the boundaries the jump reading
  handles: a cushion at the turn (the normal velocity crossing zero);
- rest against a cushion: a ball that came to rest on a line (the median of its first
  ``REST_SAMPLES`` or more samples at rest within ``REST_TOL_SIGMAS`` noise sigmas or
  ``REST_TOL_BALL`` radii of it) after rolling into it (the normal velocity a frame before it
  got there at least ``turn_min_mm_s``, mostly along the normal): a cushion when its path reached
  the line (within ``ARRIVE_SIGMAS`` noise sigmas of where it rests; at most ``APPROACH_FRAMES``
  before the stop).

Neither reading is made on a track whose noise is over ``NOISY_BALL`` radii (a ball the tracker
lost wanders by more than these turns). Everything in table mm and frames, as in
``molt_core.insights.events``.
"""
from typing import List, Optional, Tuple

import numpy as np

from molt_core.insights.ball_motion import JUMP, START, STOP, BallMotion
from molt_core.insights.smooth import MOVING

# Outward normals of the cushion lines (top, right, bottom, left), as ``events._NORMALS``.
NORMALS = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
TURN_WINDOW_FRAMES = 3.0   # the normal velocity is read this far either side of the turn
SLOW_TWIN_FRAMES = TURN_WINDOW_FRAMES + 1.0  # a turn this near a bounce the jumps show on that line is that bounce
CLEAR_OF_JUMPS_FRAMES = 1.0  # turns this near a start, jump or stop are that boundary's to explain
GRID_FRAMES = 0.1
REST_TOL_SIGMAS = 4.0
REST_TOL_BALL = 0.15
NOISY_BALL = 0.15          # a track noisier than this (sigma, radii) shows no turn smaller than a jump
ARRIVE_SIGMAS = 2.0        # the path within this many sigmas of its rest has arrived
REST_SAMPLES = 5           # samples of the rest that say where it is
APPROACH_FRAMES = 10.0     # how far before a stop its arrival at the cushion is looked for


def _gaps(p: np.ndarray, r: float, length_mm: float, width_mm: float) -> np.ndarray:
    """(m, 4) distances of centres p (m, 2) from the four cushion lines."""
    return np.column_stack([p[:, 1] - r, length_mm - r - p[:, 0], width_mm - r - p[:, 1], p[:, 0] - r])


def slow_cushions(m: BallMotion, r: float, length_mm: float, width_mm: float, tol_mm: float,
                  turn_min_mm_frame: float) -> List[Tuple[float, int, np.ndarray]]:
    """Cushion contacts the velocity jumps do not show: [(time in frames, cushion index 0-3
    (top, right, bottom, left), centre (2,) mm)], by time. m: the ball's motion; r: its radius
    (mm); tol_mm: how far from a line a touching centre may be read; turn_min_mm_frame: the
    normal speed (mm per frame) that counts as moving towards or away from a line."""
    out: List[Tuple[float, int, np.ndarray]] = []
    mot = m.motion
    if not m.moved or len(m.t) < 2 or m.sigma > NOISY_BALL * r:
        return out
    ts = np.arange(float(m.t[0]), float(m.t[-1]) + 1e-9, GRID_FRAMES)
    pos = mot.position(ts)[:, :2]
    vel = mot.velocity(ts)[:, :2]
    moving = mot.kinds[mot.piece_of(ts)] == MOVING
    gaps = _gaps(pos, r, length_mm, width_mm)
    vn = vel @ NORMALS.T                                          # (G, 4) towards each line > 0
    marks = np.array([bd.tau for bd in m.boundaries if bd.label in (START, JUMP, STOP)])
    w = int(round(TURN_WINDOW_FRAMES / GRID_FRAMES))
    for k in range(4):
        cross = np.flatnonzero((vn[:-1, k] > 0.0) & (vn[1:, k] <= 0.0) & moving[:-1] & moving[1:])
        for i in cross:
            if not -tol_mm <= min(gaps[i, k], gaps[i + 1, k]) <= tol_mm:
                continue
            if len(marks) and np.min(np.abs(marks - ts[i])) <= CLEAR_OF_JUMPS_FRAMES:
                continue
            before, after = vn[max(i - w, 0):i + 1, k], vn[i + 1:i + 1 + w, k]
            if np.max(before) < turn_min_mm_frame or np.min(after) > -turn_min_mm_frame:
                continue
            # The contact is the turn: where the normal velocity crosses zero.
            tau = float(ts[i] + GRID_FRAMES * vn[i, k] / max(vn[i, k] - vn[i + 1, k], 1e-12))
            out.append((tau, k, mot.position(np.array([tau]))[0, :2]))
    for bd in m.boundaries:
        if bd.label != STOP:
            continue
        # Where it rests, from the samples (the fit's end of a creep to rest can overshoot them).
        after = m.y[(m.t > bd.tau) & (m.t <= bd.tau + APPROACH_FRAMES)]
        if len(after) < REST_SAMPLES:
            continue
        gap_rest = _gaps(np.median(after, axis=0)[None, :], r, length_mm, width_mm)[0]
        k = int(np.argmin(gap_rest))
        near = max(REST_TOL_SIGMAS * m.sigma, REST_TOL_BALL * r)
        if abs(gap_rest[k]) > near:
            continue
        # When the path came within ARRIVE_SIGMAS of its rest along the normal: the contact
        # (looking back at most APPROACH_FRAMES; it may have crept on along the cushion).
        span = ts[(ts >= max(bd.tau - APPROACH_FRAMES, float(m.t[0]))) & (ts <= bd.tau)]
        if not len(span):
            continue
        g = _gaps(mot.position(span, side="left")[:, :2], r, length_mm, width_mm)[:, k]
        at = np.flatnonzero(g <= gap_rest[k] + ARRIVE_SIGMAS * m.sigma)
        tau = float(span[at[0]]) if len(at) else float(bd.tau)
        # It came in along the normal, at a speed the cushion stopped: read a frame before.
        v_in = mot.velocity(np.array([max(tau - 1.0, float(m.t[0]))]), side="left")[0, :2]
        if v_in @ NORMALS[k] < max(turn_min_mm_frame, 0.7 * float(np.linalg.norm(v_in))):
            continue
        out.append((tau, k, mot.position(np.array([tau]), side="left")[0, :2]))
    out.sort(key=lambda c: c[0])
    return out


# A ball pushed into a cushion farther than two radii away and seen only on its way back: the
# reflected push must be this close to its way out (``pushed_along``).
FAR_BOUNCE_COS = 0.9


def pushed_along(v_out: np.ndarray, push: np.ndarray, rest: np.ndarray, r: float, table,
                 tol: float, travel: float = 0.0) -> Tuple[bool, Optional[int]]:
    """Does a ball leave along ``push`` (its rest position minus the hitting ball's centre)?
    A ball resting near a cushion may be pushed into it and leave reflected before the next
    frame: then (True, that cushion's index), when the reflected push is nearer its way out than
    the push itself (a fit across the hidden bounce leaves a way out between the two). travel
    (mm): how far it can have gone between the contact and its first seen motion (its speed
    times that time); a cushion that far beyond two radii of its rest counts too when the
    reflected push is close to its way out (cosine at least FAR_BOUNCE_COS). Pushed into a
    corner, it leaves along the push reversed (off both lines): the line reached first."""
    scale = float(np.linalg.norm(v_out) * np.linalg.norm(push))
    if scale <= 0.0:
        return False, None
    direct = float(v_out @ push) / scale
    gaps = table.cushion_gaps(rest, r)
    best: Optional[Tuple[float, int]] = None
    for k in np.argsort(gaps):
        n = NORMALS[k]
        near = gaps[k] <= 2.0 * r + tol
        if not (near or gaps[k] <= 2.0 * r + tol + travel) or push @ n <= 0.0:
            continue
        mirrored = float(v_out @ (push - 2.0 * (push @ n) * n)) / scale
        if mirrored > max(direct, 0.3 if near else FAR_BOUNCE_COS) and (best is None or mirrored > best[0]):
            best = (mirrored, int(k))
    if best is not None:
        return True, best[1]
    # Into a corner (or a corner pocket's jaws) and off both lines within the frame: the way out
    # is the push reversed. The cushion reported is the line the push reaches first.
    for k in range(4):
        k2 = (k + 1) % 4
        n1, n2 = NORMALS[k], NORMALS[k2]
        reach = 2.0 * r + tol + travel
        if push @ n1 <= 0.0 or push @ n2 <= 0.0 or gaps[k] > reach or gaps[k2] > reach:
            continue
        if -float(v_out @ push) / scale > max(direct, FAR_BOUNCE_COS):
            first = k if max(gaps[k], 0.0) / (push @ n1) <= max(gaps[k2], 0.0) / (push @ n2) else k2
            return True, int(first)
    return direct > 0.3, None


def in_mouth(p: np.ndarray, r: float, table) -> bool:
    """A centre over a pocket's mouth (within the hole's radius plus the ball's of its centre):
    no cushion line there."""
    c = table.pockets_mm
    return bool(len(c)) and bool(np.any(np.linalg.norm(c[:, :2] - p, axis=1) <= c[:, 2] + r))


SAMPLE_BOUNCE_FRAMES = 1.5   # a short jump's samples this near it are read for the bounce
MAX_BALL_M_S = 12.0          # faster than any struck ball


def sample_bounce(m: BallMotion, tau: float, r: float, length_mm: float, width_mm: float, tol_mm: float,
                  turn_min_mm_frame: float, fps: float) -> Optional[Tuple[float, int, np.ndarray]]:
    """The cushion contact a velocity jump placed by short pieces (one or two samples: a ball
    hit and off a cushion within a frame or two) may sit off: among the ball's samples within
    SAMPLE_BOUNCE_FRAMES of ``tau``, the one nearest a line, when it is within ``tol_mm`` of it
    and the samples either side show the motion towards the line (at least
    ``turn_min_mm_frame`` per frame) and away from it, no faster than a ball goes
    (MAX_BALL_M_S; a track flipping between two balls does). Returns (its time, cushion index,
    its centre (2,) mm) or None."""
    t, y = m.t, m.y
    near = np.flatnonzero(np.abs(t - tau) <= SAMPLE_BOUNCE_FRAMES)
    near = near[(near > 0) & (near < len(t) - 1)]
    if not len(near):
        return None
    gaps = _gaps(y[near], r, length_mm, width_mm)
    j, k = np.unravel_index(int(np.argmin(np.abs(gaps))), gaps.shape)
    i = int(near[j])
    if abs(gaps[j, k]) > tol_mm:
        return None
    v_in = (y[i] - y[i - 1]) @ NORMALS[k] / max(t[i] - t[i - 1], 1e-9)
    v_out = (y[i + 1] - y[i]) @ NORMALS[k] / max(t[i + 1] - t[i], 1e-9)
    if v_in < turn_min_mm_frame or v_out > -turn_min_mm_frame:
        return None
    top = MAX_BALL_M_S * 1000.0 / fps
    if np.linalg.norm(y[i] - y[i - 1]) > top * (t[i] - t[i - 1]) or np.linalg.norm(y[i + 1] - y[i]) > top * (t[i + 1] - t[i]):
        return None
    return float(t[i]), int(k), y[i].copy()


BLUR_SPAN_FRAMES = 2.5     # short pieces this long round a jump are a blurred bounce's, not motion
BLUR_REACH_FRAMES = 2.0    # how far the paths either side are carried to the line
BLUR_MEET_FRAMES = 0.5     # the way in and the way out reach the line this close in time


def _line_time(c: np.ndarray, mid: float, k: int, r: float, length_mm: float, width_mm: float,
               lo: float, hi: float) -> Optional[float]:
    """First time in [lo, hi] a piece's polynomial c (3, >=2) with origin mid touches cushion
    line k (its gap reaches 0), or None."""
    ts = np.arange(lo, hi + 1e-9, 0.02)
    u = (ts - mid)[:, None]
    p = c[0, :2] + c[1, :2] * u + c[2, :2] * u * u
    g = _gaps(p, r, length_mm, width_mm)[:, k]
    hit = np.flatnonzero(g <= 0.0)
    return float(ts[hit[0]]) if len(hit) else None


def blurred_bounce(m: BallMotion, b: int, r: float, length_mm: float, width_mm: float,
                   tol_mm: float) -> List[Tuple[float, int, np.ndarray]]:
    """The cushion contacts of a fast ball whose bounce the exposure blurred: the sample over
    the bounce is the average of the way in and the way out, off the line, and the pieces
    through it are short and point neither way. The long pieces either side of boundary b, each
    carried to a cushion line, must meet there: the way in reaches line k when the way out
    leaves it (within BLUR_MEET_FRAMES, within tol_mm plus a radius of the same point), moving
    towards it and away. In a corner, the way in reflected off the first line must reach the
    second where the way out leaves that. [(time in frames, cushion index, centre (2,) mm)]."""
    mot = m.motion
    # the pieces either side, or the next ones out when those are a short piece's (one or two
    # samples over the blur): the meeting at the line decides
    for pin in (b, b - 1):
        for pout in (b + 1, b + 2):
            if 0 <= pin < pout < len(mot.kinds) and mot.kinds[pin] == MOVING and mot.kinds[pout] == MOVING \
                    and all(mot.kinds[q] == MOVING for q in range(pin, pout + 1)):
                got = _meet(m, pin, pout, r, length_mm, width_mm, tol_mm)
                if got:
                    return got
    return []


def _meet(m: BallMotion, pin: int, pout: int, r: float, length_mm: float, width_mm: float,
          tol_mm: float) -> List[Tuple[float, int, np.ndarray]]:
    """``blurred_bounce`` for the way in on piece pin and the way out on piece pout."""
    mot = m.motion
    edges = np.concatenate([[float(m.t[0])], mot.taus, [float(m.t[-1])]])
    t_end, t_start = edges[pin + 1], edges[pout]
    cin, cout = mot.coef[pin], mot.coef[pout]
    lo, hi = t_end - 0.5, t_start + 0.5
    if hi - lo > BLUR_SPAN_FRAMES + 1.0:
        return []

    def pos(c, mid, t):
        u = t - mid
        return c[0, :2] + c[1, :2] * u + c[2, :2] * u * u

    def vel(c, mid, t):
        return c[1, :2] + 2.0 * c[2, :2] * (t - mid)

    out: List[Tuple[float, int, np.ndarray]] = []
    for k in range(4):
        n = NORMALS[k]
        t_in = _line_time(cin, mot.mids[pin], k, r, length_mm, width_mm, t_end - 0.5, t_end + BLUR_REACH_FRAMES)
        if t_in is None or vel(cin, mot.mids[pin], t_in) @ n <= 0.0:
            continue
        p_in = pos(cin, mot.mids[pin], t_in)
        # the way out, carried back to the line it left
        for k2 in ((k + 1) % 4, (k + 3) % 4, k):   # a corner first: its first line alone fits too
            ts = np.arange(t_start + 0.5, t_start - BLUR_REACH_FRAMES - 1e-9, -0.02)
            u = (ts - mot.mids[pout])[:, None]
            pb = cout[0, :2] + cout[1, :2] * u + cout[2, :2] * u * u
            g = _gaps(pb, r, length_mm, width_mm)[:, k2]
            hit = np.flatnonzero(g <= 0.0)
            if not len(hit):
                continue
            t_out = float(ts[hit[0]])
            p_out = pb[hit[0]]
            if vel(cout, mot.mids[pout], t_out) @ NORMALS[k2] >= 0.0:
                continue
            if k2 == k:
                if abs(t_out - t_in) <= BLUR_MEET_FRAMES and np.linalg.norm(p_out - p_in) <= tol_mm + r:
                    out.append((0.5 * (t_in + t_out), k, 0.5 * (p_in + p_out)))
                    return out
                continue
            # corner: the way in reflected off line k, on to line k2
            v1 = vel(cin, mot.mids[pin], t_in)
            v1 = v1 - 2.0 * (v1 @ n) * n
            vn2 = v1 @ NORMALS[k2]
            if vn2 <= 0.0:
                continue
            gap2 = _gaps(p_in[None], r, length_mm, width_mm)[0, k2]
            t2 = t_in + max(gap2, 0.0) / vn2
            p2 = p_in + v1 * (t2 - t_in)
            if t2 - t_in <= BLUR_SPAN_FRAMES and abs(t_out - t2) <= BLUR_MEET_FRAMES \
                    and np.linalg.norm(p_out - p2) <= tol_mm + r:
                return [(t_in, k, p_in), (t2, k2, p2)]
    return out
