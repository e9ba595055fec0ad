"""Search strategies and physical priors of the shipped MOLT kernel (shipped.py).

Private to the tracker: where a ball can be (a prediction reflected off cushions, the velocity
a hitter gives a struck ball, the direction a cue sends the cue ball), how the frame's light
compares with the empty table, and the wide searches of a frame's third step.
"""
import math

import numpy as np
from numba import njit

from molt_core.tracker.kernels import N_BINS
from molt_core.tracker.layout import (
    BLUR,
    CUE_MIN_PX,
    CUE_REACH,
    F_B,
    F_CUEN,
    F_CUEX,
    F_CUEY,
    F_LX,
    F_LY,
    F_OX,
    F_OY,
    F_R,
    F_RE,
    F_RMM,
    F_SHS,
    F_SHX,
    F_SHY,
    F_SX,
    F_SY,
    F_VX,
    F_VY,
    I_CUE,
    I_HALF,
    I_K,
    I_LOCKED,
    I_LOST,
    I_N,
    I_OFF,
    I_STATE,
    I_STRUCK,
    MOTION,
    ON_TABLE,
    P_ALPHA,
    P_BLURW,
    P_FGTHR,
    P_FLAGS,
    P_GAP,
    P_GEO,
    P_GROW,
    P_HLOST,
    P_RSMIN,
    P_SAMPLES,
    P_SIGMIN,
    P_SIGWIDE,
    STRUCK_FRAMES,
)
from molt_core.tracker.search import (
    G_MM2PX,
    G_NPK,
    G_PK,
    G_PX2MM,
    M_BG,
    N_BANDS,
    PATH_LAMBDA,
    S_ALPHA,
    S_AX,
    S_AY,
    S_BEST,
    S_BLURW,
    S_CX,
    S_CY,
    S_FGTHR,
    S_GAIN,
    S_GATE,
    S_HALF,
    S_K,
    S_LAMBDA,
    S_MARGIN,
    S_N,
    S_OFF,
    S_RS,
    S_SIGMA,
    S_USEFG,
    S_VX,
    S_VY,
    T_LIKE,
    T_STREAK,
    search_population,
    to_mm,
    to_px,
)


@njit(cache=True, nogil=True)
def _seg_dist2(px, py, ax, ay, bx, by):
    """Squared distance from point p to segment a-b."""
    ux = bx - ax
    uy = by - ay
    l2 = ux * ux + uy * uy
    t = 0.0
    if l2 > 0.0:
        t = min(max(((px - ax) * ux + (py - ay) * uy) / l2, 0.0), 1.0)
    dx = px - (ax + t * ux)
    dy = py - (ay + t * uy)
    return dx * dx + dy * dy


@njit(cache=True, nogil=True)
def frame_light(frame, memo, params, ball_f, ball_i, sv):
    """The frame's light against the empty-table background, per row band, from the sample
    pixels of the baize (params[P_SAMPLES] points at [n, x0, y0, x1, y1, ...]) that no ball is
    near: into sv[S_GAIN:], with the foreground threshold into sv[S_FGTHR]."""
    h = frame.shape[0]
    off = int(params[P_SAMPLES])
    n = int(params[off])
    sf = np.zeros(N_BANDS)
    sb = np.zeros(N_BANDS)
    for i in range(n):
        x = int(params[off + 1 + 2 * i])
        y = int(params[off + 2 + 2 * i])
        near = False
        for b in range(ball_f.shape[0]):
            if ball_i[b, I_STATE] == ON_TABLE:
                rr = 2.5 * ball_f[b, F_R]
                if (x - ball_f[b, F_OX]) ** 2 + (y - ball_f[b, F_OY]) ** 2 < rr * rr:
                    near = True
                    break
        if near:
            continue
        k = y * N_BANDS // h
        for c in range(3):
            sf[k] += frame[y, x, c]
            sb[k] += memo[y, x, M_BG + c]
    for k in range(N_BANDS):
        sv[S_GAIN + k] = sf[k] / sb[k] if sb[k] > 0.0 else 1.0
    sv[S_FGTHR] = params[P_FGTHR]


@njit(cache=True, nogil=True)
def contact(b, ball_f, ball_i, endx, endy, margin, gap, vel):
    """The moving ball whose path this frame came closest to touching b (index, or -1), and in
    vel the velocity it would give b: along the line of centres at contact, the hitter's
    velocity component along it (equal masses, px per frame). A ball's path runs from its last
    reported centre to endx/endy (the caller puts a still ball's end on its centre)."""
    bx = ball_f[b, F_OX]
    by = ball_f[b, F_OY]
    best = -1
    bd = 1e30
    vel[0] = 0.0
    vel[1] = 0.0
    for o in range(ball_f.shape[0]):
        if o == b or ball_i[o, I_STATE] != ON_TABLE:
            continue
        ax = ball_f[o, F_OX]
        ay = ball_f[o, F_OY]
        ux = endx[o] - ax
        uy = endy[o] - ay
        sp = math.hypot(ux, uy)
        if ball_i[o, I_LOCKED] == 1 and sp <= 0.0:
            continue  # a still ball hits nothing
        reach = ball_f[b, F_R] + ball_f[o, F_R] + margin + 0.5 * sp
        d2 = _seg_dist2(bx, by, ax, ay, endx[o], endy[o])
        if d2 < reach * reach and d2 < bd:
            bd = d2
            best = o
            l2 = ux * ux + uy * uy
            t = 0.0
            if l2 > 0.0:
                t = min(max(((bx - ax) * ux + (by - ay) * uy) / l2, 0.0), 1.0)
            nx = bx - (ax + t * ux)
            ny = by - (ay + t * uy)
            nn = math.hypot(nx, ny)
            if nn > 0.0:
                nx /= nn
                ny /= nn
                along = (ux * nx + uy * ny) / gap
                if along > 0.0:
                    vel[0] = nx * along
                    vel[1] = ny * along
    if best >= 0:
        _incoming_contact(b, best, ball_f, vel)
    return best


@njit(cache=True, nogil=True)
def _incoming_contact(b, o, ball_f, vel):
    """The velocity hitter o gives b, from o's path as it came in (its velocity before this
    frame, from its last reported centre), where that path first touches b: the line of
    centres there, not where o ended the frame (a hitter that stops or turns at the contact
    ends it beside b, off the line of centres). Leaves vel as it is when the incoming path
    never touches b, or touched it already at its start."""
    vx = ball_f[o, F_VX]
    vy = ball_f[o, F_VY]
    vv = vx * vx + vy * vy
    if vv <= 0.0:
        return
    dx = ball_f[o, F_OX] - ball_f[b, F_OX]
    dy = ball_f[o, F_OY] - ball_f[b, F_OY]
    rr = ball_f[b, F_R] + ball_f[o, F_R]
    du = dx * vx + dy * vy
    disc = du * du - vv * (dx * dx + dy * dy - rr * rr)
    if disc < 0.0:
        return
    t = (-du - math.sqrt(disc)) / vv
    if t <= 0.0 or t > 1.0:
        return
    nx = -(dx + t * vx)
    ny = -(dy + t * vy)
    nn = math.hypot(nx, ny)
    if nn <= 0.0:
        return
    nx /= nn
    ny /= nn
    along = vx * nx + vy * ny
    if along > 0.0:
        vel[0] = nx * along
        vel[1] = ny * along


@njit(cache=True, nogil=True)
def fill_search(sv, b, ball_f, ball_i, params, ax, ay, vx, vy, rs, sigma, use_fg, lam=PATH_LAMBDA):
    """The search vector of ball b: from (ax, ay) along (vx, vy), the box of half-size rs
    about the middle of that path; use_fg 0, 1 (streak colours) or 2 (foreground)."""
    sv[S_K] = ball_i[b, I_K]
    sv[S_HALF] = ball_i[b, I_HALF]
    sv[S_OFF] = ball_i[b, I_OFF]
    sv[S_N] = ball_i[b, I_N]
    sv[S_CX] = ax + 0.5 * vx
    sv[S_CY] = ay + 0.5 * vy
    sv[S_AX] = ax
    sv[S_AY] = ay
    sv[S_RS] = rs
    sv[S_SIGMA] = sigma
    sv[S_ALPHA] = params[P_ALPHA]
    sv[S_VX] = vx
    sv[S_VY] = vy
    sv[S_BLURW] = params[P_BLURW]
    sv[S_MARGIN] = 0.8 * ball_f[b, F_RMM]
    sv[S_USEFG] = float(use_fg)
    sv[S_LAMBDA] = lam
    # narrow searches rank by the paper's total weight alone; wider ones only credit nearness
    # to windows that would be accepted
    sv[S_GATE] = 0.0 if rs <= params[P_RSMIN] + 1.5 * math.hypot(vx, vy) else params[P_HLOST]
    for j in range(6):
        sv[S_BEST + j] = ball_f[b, F_B + j]


@njit(cache=True, nogil=True)
def predict(geo, ax, ay, vx, vy, r_mm):
    """Where a ball at pixel (ax, ay) moving (vx, vy) px this frame gap will be: straight on,
    reflected off a cushion it would cross (not where it heads into a pocket mouth)."""
    mx, my = to_mm(geo[G_PX2MM:G_PX2MM + 9], ax + vx, ay + vy)
    if nearest_pocket(geo, mx, my, 0.0) >= 0:
        return ax + vx, ay + vy
    lo = r_mm
    hx = geo[0] - r_mm
    hy = geo[1] - r_mm
    moved = False
    if mx < lo:
        mx = 2.0 * lo - mx
        moved = True
    elif mx > hx:
        mx = 2.0 * hx - mx
        moved = True
    if my < lo:
        my = 2.0 * lo - my
        moved = True
    elif my > hy:
        my = 2.0 * hy - my
        moved = True
    if not moved:
        return ax + vx, ay + vy
    return to_px(geo[G_MM2PX:G_MM2PX + 9], mx, my)


@njit(cache=True, nogil=True)
def conflicts(x, y, b, ball_f, acc, accx, accy, nb):
    for o in range(nb):
        if o != b and acc[o]:
            lim = 0.8 * (ball_f[b, F_R] + ball_f[o, F_R])  # loose: pass-one centres are whole pixels
            if (x - accx[o]) ** 2 + (y - accy[o]) ** 2 < lim * lim:
                return True
    return False


@njit(cache=True, nogil=True)
def nearest_pocket(geo, xmm, ymm, slack_mm):
    npk = int(geo[G_NPK])
    best = -1
    bd = 1e30
    for p in range(npk):
        d = math.hypot(xmm - geo[G_PK + 3 * p], ymm - geo[G_PK + 1 + 3 * p])
        if d <= geo[G_PK + 2 + 3 * p] + slack_mm and d < bd:
            bd = d
            best = p
    return best


@njit(cache=True, nogil=True)
def refine_weights(tabs, b, streak, blur_w, wts):
    """Refinement weights of ball b: its colour likelihood, plus not-baize for a streak."""
    for q in range(N_BINS):
        wts[q] = tabs[b, T_LIKE, q]
        if streak and blur_w * tabs[b, T_STREAK, q] > wts[q]:
            wts[q] = blur_w * tabs[b, T_STREAK, q]


@njit(cache=True, nogil=True)
def neighbours(b, x, y, ball_f, ball_i, acc, accx, accy, others):
    """Fill others with the centres of balls near (x, y); returns how many."""
    m = 0
    for o in range(ball_f.shape[0]):
        if o != b and ball_i[o, I_STATE] == ON_TABLE:
            ox = accx[o] if acc[o] else ball_f[o, F_OX]
            oy = accy[o] if acc[o] else ball_f[o, F_OY]
            lim = 2.0 * (ball_f[b, F_R] + ball_f[o, F_R]) + 4.0
            if (ox - x) ** 2 + (oy - y) ** 2 < lim * lim:
                others[m, 0] = ox
                others[m, 1] = oy
                m += 1
    return m


@njit(cache=True, nogil=True)
def wide_search(frame, lut, tabs, ball_f, ball_i, params, ctr, sat, memo, sv, excl, b, phase, was_hit, tmp):
    """The searches of step 3 for ball b, in order until one matches; returns (x, y, h, how).

    phase 1 scores the ball's colours (its streak colours when blurred), phase 2 anything on the
    cloth (foreground), and so only runs along a line a strike or a hit fixes:

    - a cue ball the cue was seen behind, not yet struck (still at its lock, or just off it by
      less than half a radius, a hard strike's first part-frame move): away from the cue;
    - a ball sent off lately by a hit or a strike (I_STRUCK, direction F_SH*): on along that
      line, as far as it could have gone since, whether it has been seen since or not;
    - a moving ball: on along its velocity;
    - otherwise (phase 1 only): all round within the exploration radius, growing while lost.

    tmp[b]: predicted centre, predicted path; the path of a directed search that matched is
    written to tmp[b, 6:8] (``how`` 2: refine along it; 3: a strike found off the lock, refined
    about the window).
    """
    gap = params[P_GAP]
    flags = int(params[P_FLAGS])
    motion = (flags & MOTION) != 0
    mode = (1 if phase == 1 else 2) if (flags & BLUR) != 0 else 0
    h = -1.0
    x = 0.0
    y = 0.0
    how = 1
    lost = ball_i[b, I_LOST]
    # (the cue's direction is forgotten, F_CUEN < 0, once the strike has been seen; a ball off
    # its lock by more than half a radius a frame is followed along its own line below)
    strike = motion and ball_i[b, I_CUE] == 1 and ball_f[b, F_CUEN] >= CUE_MIN_PX and \
        (ball_i[b, I_LOCKED] == 1 or (lost == 0 and math.hypot(tmp[b, 2], tmp[b, 3]) <= 0.5 * ball_f[b, F_R]))
    fresh = motion and 1 <= ball_i[b, I_STRUCK] <= STRUCK_FRAMES
    if strike:
        # the strike: the cue ball leaves away from the cue and the hand behind it (and nowhere
        # else: the cue's tip, where the ball was, looks like it)
        nn = math.hypot(ball_f[b, F_CUEX], ball_f[b, F_CUEY])
        reach = CUE_REACH * ball_f[b, F_RE] * gap * (1.0 + lost)   # gap: frames a step spans
        vx = -ball_f[b, F_CUEX] / nn * reach
        vy = -ball_f[b, F_CUEY] / nn * reach
        fill_search(sv, b, ball_f, ball_i, params, ball_f[b, F_LX], ball_f[b, F_LY], vx, vy,
                     min(reach + params[P_RSMIN], 2.0 * ball_f[b, F_RE]), 0.35 * reach, mode, 0.0)
        x, y, h, tot = search_population(frame, lut, tabs[b], sv, params[P_GEO:], ctr, sat, memo, excl)
        # from the lock: refine along the line (what moved from the lock); already off it (the
        # cue's tip may have followed through behind it): refine about the window found
        how = 2 if ball_i[b, I_LOCKED] == 1 else 3
        tmp[b, 6] = vx
        tmp[b, 7] = vy
    elif fresh and (ball_i[b, I_LOCKED] == 1 or lost > 0):
        # sent off lately and not seen since: from where it was hit, on along the line
        reach = max(ball_f[b, F_SHS], 2.0 * ball_f[b, F_R]) * gap * (1.0 + lost)
        reach = min(reach, 2.0 * ball_f[b, F_RE])
        vx = ball_f[b, F_SHX] * reach
        vy = ball_f[b, F_SHY] * reach
        fill_search(sv, b, ball_f, ball_i, params, ball_f[b, F_SX], ball_f[b, F_SY], vx, vy,
                     min(reach + params[P_RSMIN], 2.0 * ball_f[b, F_RE]), max(params[P_SIGMIN], 0.35 * reach), mode,
                     0.0)
        x, y, h, tot = search_population(frame, lut, tabs[b], sv, params[P_GEO:], ctr, sat, memo, excl)
        how = 2 if lost == 0 else 1
        tmp[b, 6] = vx
        tmp[b, 7] = vy
    elif motion and ball_i[b, I_LOCKED] == 0 and lost == 0:
        # moving, and not where it was heading at its speed: further on along its line (a
        # just-struck ball is faster than its first, part-frame, displacement says; its line is
        # the one the strike or hit gave it)
        sp = math.hypot(tmp[b, 2], tmp[b, 3])
        ux = 0.0
        uy = 0.0
        if fresh:
            ux = ball_f[b, F_SHX]
            uy = ball_f[b, F_SHY]
        elif sp > 0.5 * ball_f[b, F_R]:
            ux = tmp[b, 2] / sp
            uy = tmp[b, 3] / sp
        if ux != 0.0 or uy != 0.0:
            reach = max(2.0 * sp, CUE_REACH * ball_f[b, F_RE])
            vx = ux * reach
            vy = uy * reach
            fill_search(sv, b, ball_f, ball_i, params, tmp[b, 0] - tmp[b, 2], tmp[b, 1] - tmp[b, 3], vx, vy,
                         min(reach + params[P_RSMIN], 2.0 * ball_f[b, F_RE]), 0.35 * reach, mode)
            x, y, h, tot = search_population(frame, lut, tabs[b], sv, params[P_GEO:], ctr, sat, memo, excl)
            how = 1
    if h < params[P_HLOST] and phase == 1 and not strike and not fresh:
        how = 1
        grow = 1.0 + params[P_GROW] * lost
        rs = min(ball_f[b, F_RE] * grow, 2.0 * ball_f[b, F_RE])
        fill_search(sv, b, ball_f, ball_i, params, tmp[b, 0] - tmp[b, 2], tmp[b, 1] - tmp[b, 3], tmp[b, 2], tmp[b, 3],
                     rs, params[P_SIGWIDE], mode)
        x, y, h, tot = search_population(frame, lut, tabs[b], sv, params[P_GEO:], ctr, sat, memo, excl)
    return x, y, h, how
