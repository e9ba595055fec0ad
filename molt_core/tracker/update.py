"""Shipped MOLT per-ball bookkeeping after a frame's searches: velocity, locks, pots, output.

Private to the tracker (shipped.py calls these once per ball per frame).
"""
import math

from numba import njit

from molt_core.tracker.layout import (
    F_DIAM,
    F_DX,
    F_DY,
    F_H,
    F_LN,
    F_LX,
    F_LY,
    F_MX,
    F_MY,
    F_OX,
    F_OY,
    F_R,
    F_RMM,
    F_SX,
    F_SY,
    F_VX,
    F_VY,
    F_X,
    F_Y,
    F_Z,
    I_INPOCKET,
    I_LOCKED,
    I_LOST,
    I_POCKET,
    I_SEEN,
    I_STATE,
    LOCK,
    LOCK_FREEZE,
    MOTION,
    O_FOUND,
    O_H,
    O_LOCKED,
    O_POTTED,
    O_UNCERTAIN,
    O_X,
    O_Y,
    O_Z,
    P_LOCKTOL,
    P_POTN,
    POTPATH,
    POTTED,
    SINKING,
)
from molt_core.tracker.priors import nearest_pocket, predict
from molt_core.tracker.search import G_PX2MM, to_mm


@njit(cache=True, nogil=True)
def write_out(out, b, x, y, z, potted, uncertain, h, locked, found):
    out[b, O_X] = x
    out[b, O_Y] = y
    out[b, O_Z] = z
    out[b, O_POTTED] = potted
    out[b, O_UNCERTAIN] = uncertain
    out[b, O_H] = h
    out[b, O_LOCKED] = locked
    out[b, O_FOUND] = found


@njit(cache=True, nogil=True)
def update_found(b, x, y, h, still, ball_f, ball_i, params, gap, flags, geo, px, py):
    """State of a ball seen this frame at (x, y): velocity, lock, pot by path."""
    motion = (flags & MOTION) != 0
    lost = ball_i[b, I_LOST]
    span = gap * (lost + 1) if lost > 0 else gap
    ox = ball_f[b, F_SX] if lost > 0 else ball_f[b, F_X]
    oy = ball_f[b, F_SY] if lost > 0 else ball_f[b, F_Y]
    if motion:
        ball_f[b, F_VX] = (x - ox) / span
        ball_f[b, F_VY] = (y - oy) / span
    ball_f[b, F_X] = x
    ball_f[b, F_Y] = y
    ball_f[b, F_SX] = x
    ball_f[b, F_SY] = y
    ball_i[b, I_LOST] = 0
    ball_i[b, I_SEEN] = 1
    if still and (flags & LOCK) != 0:
        ball_f[b, F_H] = 0.8 * ball_f[b, F_H] + 0.2 * h   # how well this still ball usually matches
    else:
        ball_f[b, F_H] = h
    rep_x = x
    rep_y = y
    if (flags & LOCK) != 0:
        tol = params[P_LOCKTOL]
        n = ball_f[b, F_LN]
        if still or (n > 0.0 and (x - ball_f[b, F_MX]) ** 2 + (y - ball_f[b, F_MY]) ** 2 < tol * tol):
            if not (still and x == ball_f[b, F_MX] and y == ball_f[b, F_MY]):
                ball_f[b, F_MX] = (ball_f[b, F_MX] * n + x) / (n + 1.0)
                ball_f[b, F_MY] = (ball_f[b, F_MY] * n + y) / (n + 1.0)
                ball_f[b, F_LN] = min(n + 1.0, 50.0)
        else:
            ball_f[b, F_MX] = x
            ball_f[b, F_MY] = y
            ball_f[b, F_DX] = 0.0
            ball_f[b, F_DY] = 0.0
            ball_f[b, F_LN] = 1.0
        if ball_f[b, F_LN] < LOCK_FREEZE:
            # the reported centre settles over the first frames of a lock, then stays put
            ball_f[b, F_LX] = ball_f[b, F_MX] + ball_f[b, F_DX]
            ball_f[b, F_LY] = ball_f[b, F_MY] + ball_f[b, F_DY]
        if ball_f[b, F_LN] >= 2.0:
            ball_i[b, I_LOCKED] = 1
            ball_f[b, F_VX] = 0.0
            ball_f[b, F_VY] = 0.0
            ball_f[b, F_X] = ball_f[b, F_MX]
            ball_f[b, F_Y] = ball_f[b, F_MY]
            rep_x = ball_f[b, F_LX]
            rep_y = ball_f[b, F_LY]
        else:
            ball_i[b, I_LOCKED] = 0
    else:
        ball_i[b, I_LOCKED] = 1 if (ball_f[b, F_VX] ** 2 + ball_f[b, F_VY] ** 2) < 0.01 else 0
    ball_f[b, F_OX] = rep_x
    ball_f[b, F_OY] = rep_y
    mx, my = to_mm(geo[G_PX2MM:G_PX2MM + 9], rep_x, rep_y)
    pk = nearest_pocket(geo, mx, my, 0.0)
    if pk < 0:
        ball_i[b, I_INPOCKET] = 0
        return
    if (flags & POTPATH) == 0:
        # the paper's rule: a centre over a pocket starts sinking
        ball_i[b, I_STATE] = SINKING
        ball_i[b, I_POCKET] = pk
        return
    # into the mouth on its path (moving, and where its motion said it would be): the pot is
    # decided when it then vanishes, or stays in the mouth while it sinks
    speed = math.hypot(ball_f[b, F_VX], ball_f[b, F_VY])
    jump = math.hypot(x - px, y - py)
    if ball_i[b, I_INPOCKET] > 0 or (ball_i[b, I_LOCKED] == 0 and speed > 0.5
                                      and jump < max(2.0 * ball_f[b, F_R], 0.75 * speed * gap)):
        ball_i[b, I_INPOCKET] += 1
        ball_i[b, I_POCKET] = pk
        if ball_i[b, I_INPOCKET] > int(params[P_POTN]) + 2:
            ball_i[b, I_STATE] = SINKING


@njit(cache=True, nogil=True)
def update_lost(b, ball_f, ball_i, params, gap, flags, geo):
    """State of a ball not seen this frame: held (locked) or coasting; potted near a pocket."""
    ball_i[b, I_LOST] += 1
    locked = ball_i[b, I_LOCKED] == 1 and (flags & LOCK) != 0
    if locked:
        rep_x = ball_f[b, F_LX]
        rep_y = ball_f[b, F_LY]
    else:
        ox = ball_f[b, F_X]
        oy = ball_f[b, F_Y]
        nx, ny = predict(geo, ox, oy, ball_f[b, F_VX] * gap, ball_f[b, F_VY] * gap, ball_f[b, F_RMM])
        ball_f[b, F_X] = nx
        ball_f[b, F_Y] = ny
        ball_f[b, F_VX] = 0.8 * (nx - ox) / gap
        ball_f[b, F_VY] = 0.8 * (ny - oy) / gap
        rep_x = ball_f[b, F_X]
        rep_y = ball_f[b, F_Y]
    ball_f[b, F_OX] = rep_x
    ball_f[b, F_OY] = rep_y
    if (flags & POTPATH) == 0 or locked:
        return
    # where it was last seen, and where it could be a frame and a half on: not further, or a ball
    # coasting on a guessed velocity would "reach" a pocket it never went near
    sx, sy = to_mm(geo[G_PX2MM:G_PX2MM + 9], ball_f[b, F_SX], ball_f[b, F_SY])
    reach = min(float(ball_i[b, I_LOST]), 1.5) * gap / 0.8 ** ball_i[b, I_LOST]
    ex, ey = to_mm(geo[G_PX2MM:G_PX2MM + 9], ball_f[b, F_SX] + ball_f[b, F_VX] * reach,
                   ball_f[b, F_SY] + ball_f[b, F_VY] * reach)
    slack = 2.0 * ball_f[b, F_RMM]
    p = ball_i[b, I_POCKET] if ball_i[b, I_INPOCKET] > 0 else nearest_pocket(geo, sx, sy, slack)
    if p < 0:
        p = nearest_pocket(geo, ex, ey, slack)
    ball_i[b, I_POCKET] = p
    if p >= 0 and ball_i[b, I_LOST] >= int(params[P_POTN]):
        ball_i[b, I_STATE] = POTTED
        ball_f[b, F_Z] = -ball_f[b, F_DIAM]
        ball_f[b, F_OX] = ball_f[b, F_SX]
        ball_f[b, F_OY] = ball_f[b, F_SY]
