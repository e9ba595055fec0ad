"""The shipped MOLT frame kernel: the paper's populations plus hard bodies, a motion prior,
sub-pixel centres, still-ball locks, pots from the path, and recovery of lost balls.

Private to the tracker (``molt_core.molt`` builds the arrays and reads the results). One call
per frame does every ball, so the per-frame Python cost is one dispatch.

Per frame:

1. Narrow pass. Each ball on the table searches about where it is heading (last centre plus its
   velocity times the frame gap), over a radius that grows with its speed; a locked still ball
   searches a few pixels. Populations are the paper's (three best carried, 50/30/20 % redrawn).
2. Acceptance, best histogram weight first. A ball whose window matches (h >= h_found) and does
   not sit on a ball already accepted is placed; a population that converged on a neighbour is
   refused (counted as a swap corrected) and searches again in step 3.
3. Wide pass for the rest, with the bodies of accepted balls excluded from their search: the cue
   ball always, another ball only when it is moving or a moving ball came close enough to hit it
   (a ball at rest does not move by itself -- so a ball hidden under an arm stays where it was).
   A lost ball searches a radius that grows with the frames it has been lost (recovery).
4. Refinement to sub-pixel centres (``refine_centre``), locks for still balls (the mean of
   their still frames), velocities, and pots: a ball that vanishes on a path into a pocket mouth
   is potted after ``pot_confirm`` frames; one that vanishes elsewhere is held and marked
   uncertain until it is found again.
"""
import math

import numpy as np
from numba import njit

from molt_core.molt_search import (N_TAB, T_FG, T_LIKE, refine_centre, search_population, site_zone, to_mm)
from molt_core.molt_kernels import N_BINS

# ball_f columns
F_X, F_Y, F_VX, F_VY, F_Z, F_R, F_RE, F_LX, F_LY, F_LN, F_H, F_SX, F_SY = range(13)
F_B = 13  # six values: the three best sites of the last search
F_DIAM, F_OX, F_OY, F_RMM = 19, 20, 21, 22
NF = 23
# ball_i columns
I_OFF, I_N, I_STATE, I_LOST, I_K, I_HALF, I_CUE, I_FOUND, I_POCKET, I_SWAP, I_LOCKED, I_SEEN = range(12)
NI = 12
ON_TABLE, POTTED, SINKING = 0, 1, 2
# params
P_ALPHA, P_HFOUND, P_HLOST, P_RSMIN, P_RSSPEED, P_SIGMIN, P_EXPOSURE, P_LOCKTOL = range(8)
P_FLAGS, P_GAP, P_BLURW, P_POTN, P_CONTACT, P_GROW, P_SINK, P_SIGWIDE = range(8, 16)
P_GEO = 16  # geo block as in molt_search.site_zone
# flags
HARD, MOTION, BLUR, SUBPX, LOCK, POTPATH, RECOVER = 1, 2, 4, 8, 16, 32, 64
# out columns
O_X, O_Y, O_Z, O_POTTED, O_UNCERTAIN, O_H, O_LOCKED, O_FOUND = range(8)
NO = 8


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
def _hit_by_other(b, ball_f, ball_i, endx, endy, margin):
    """True when some other moving ball's path this frame (last reported centre to endx/endy:
    where it was accepted this frame, else its prediction) passes within touching distance of b."""
    bx = ball_f[b, F_OX]
    by = ball_f[b, F_OY]
    for o in range(ball_f.shape[0]):
        if o == b or ball_i[o, I_STATE] != ON_TABLE:
            continue
        sp = math.hypot(endx[o] - ball_f[o, F_OX], endy[o] - ball_f[o, F_OY])
        if ball_i[o, I_LOCKED] == 1 and sp < 0.3:
            continue
        reach = ball_f[b, F_R] + ball_f[o, F_R] + margin + 0.5 * sp
        if _seg_dist2(bx, by, ball_f[o, F_OX], ball_f[o, F_OY], endx[o], endy[o]) < reach * reach:
            return True
    return False


@njit(cache=True, nogil=True)
def _fill_search(sv, b, ball_f, ball_i, params, cx, cy, rs, sigma, vx, vy, use_fg):
    sv[0] = ball_i[b, I_K]
    sv[1] = ball_i[b, I_HALF]
    sv[2] = ball_i[b, I_OFF]
    sv[3] = ball_i[b, I_N]
    sv[4] = cx
    sv[5] = cy
    sv[6] = rs
    sv[7] = sigma
    sv[8] = params[P_ALPHA]
    sv[9] = vx
    sv[10] = vy
    sv[11] = params[P_BLURW]
    sv[12] = 0.8 * ball_f[b, F_RMM]
    sv[13] = 1.0 if use_fg else 0.0
    for j in range(6):
        sv[16 + j] = ball_f[b, F_B + j]


@njit(cache=True, nogil=True)
def _conflicts(x, y, b, ball_f, acc, accx, accy, nb):
    for o in range(nb):
        if o != b and acc[o]:
            lim = 0.8 * (ball_f[b, F_R] + ball_f[o, F_R])
            if (x - accx[o]) ** 2 + (y - accy[o]) ** 2 < lim * lim:
                return True
    return False


@njit(cache=True, nogil=True)
def _nearest_pocket(geo, xmm, ymm, slack_mm):
    npk = int(geo[11])
    best = -1
    bd = 1e30
    for p in range(npk):
        d = math.hypot(xmm - geo[12 + 3 * p], ymm - geo[13 + 3 * p])
        if d <= geo[14 + 3 * p] + slack_mm and d < bd:
            bd = d
            best = p
    return best


@njit(cache=True, nogil=True)
def _shipped_frame(frame, lut, tabs, ball_f, ball_i, params, ctr, sat, memo, out):
    """One frame for every ball; arrays as described in ``molt_core.molt`` (MoltTracker._alloc)."""
    nb = ball_f.shape[0]
    flags = int(params[P_FLAGS])
    gap = params[P_GAP]
    geo = params[P_GEO:]
    hard = (flags & HARD) != 0
    motion = (flags & MOTION) != 0
    blur = (flags & BLUR) != 0
    recover = (flags & RECOVER) != 0
    sv = np.zeros(22)
    predx = np.zeros(nb)
    predy = np.zeros(nb)
    h1 = np.full(nb, -1.0)
    cx1 = np.zeros(nb)
    cy1 = np.zeros(nb)
    acc = np.zeros(nb, np.bool_)
    accx = np.zeros(nb)
    accy = np.zeros(nb)
    no_excl = np.zeros((0, 3))
    # 1. narrow pass about the prediction
    for b in range(nb):
        ball_i[b, I_SWAP] = 0
        if ball_i[b, I_STATE] != ON_TABLE:
            continue
        vx = ball_f[b, F_VX] * gap if motion else 0.0
        vy = ball_f[b, F_VY] * gap if motion else 0.0
        if ball_i[b, I_LOCKED] == 1 and (flags & LOCK) != 0:
            px = ball_f[b, F_LX]
            py = ball_f[b, F_LY]
        else:
            px = ball_f[b, F_X] + vx
            py = ball_f[b, F_Y] + vy
        predx[b] = px
        predy[b] = py
        speed = math.hypot(vx, vy)
        if motion:
            rs = min(params[P_RSMIN] + params[P_RSSPEED] * speed, ball_f[b, F_RE])
            sigma = max(params[P_SIGMIN], 0.5 * rs)
        else:
            rs = ball_f[b, F_RE]
            sigma = params[P_SIGWIDE]
        if not recover and ball_i[b, I_LOST] > 0:
            rs = ball_f[b, F_RE]
        use_fg = blur and speed * params[P_EXPOSURE] > 0.5 * ball_f[b, F_R]
        _fill_search(sv, b, ball_f, ball_i, params, px, py, rs, sigma, vx, vy, use_fg)
        x, y, h, tot = search_population(frame, lut, tabs[b], sv, geo, ctr, sat, memo, no_excl)
        for j in range(6):
            ball_f[b, F_B + j] = sv[16 + j]
        h1[b] = h
        cx1[b] = x
        cy1[b] = y
    order = np.argsort(-h1)
    # 2. accept the good matches, best first, refusing a ball placed on another
    for oi in range(nb):
        b = order[oi]
        if ball_i[b, I_STATE] != ON_TABLE:
            continue
        if recover and h1[b] < params[P_HFOUND]:
            continue
        if hard and _conflicts(cx1[b], cy1[b], b, ball_f, acc, accx, accy, nb):
            ball_i[b, I_SWAP] = 1
            continue
        acc[b] = True
        accx[b] = cx1[b]
        accy[b] = cy1[b]
    # 3. wide pass for the others, accepted bodies excluded
    excl = np.zeros((nb, 3))
    endx = np.zeros(nb)
    endy = np.zeros(nb)
    for oi in range(nb):
        b = order[oi]
        if ball_i[b, I_STATE] != ON_TABLE or acc[b]:
            continue
        if not recover and not hard:
            continue
        allowed = True
        if hard:
            moving = ball_i[b, I_LOCKED] == 0
            for o in range(nb):
                endx[o] = accx[o] if acc[o] else predx[o]
                endy[o] = accy[o] if acc[o] else predy[o]
            allowed = ball_i[b, I_CUE] == 1 or moving or _hit_by_other(b, ball_f, ball_i, endx, endy, params[P_CONTACT])
        if not allowed:
            continue
        ne = 0
        if hard:
            for o in range(nb):
                if acc[o]:
                    excl[ne, 0] = accx[o]
                    excl[ne, 1] = accy[o]
                    excl[ne, 2] = 0.8 * (ball_f[b, F_R] + ball_f[o, F_R])
                    ne += 1
        grow = 1.0 + params[P_GROW] * ball_i[b, I_LOST]
        rs = min(ball_f[b, F_RE] * grow, 2.0 * ball_f[b, F_RE])
        vx = ball_f[b, F_VX] * gap if motion else 0.0
        vy = ball_f[b, F_VY] * gap if motion else 0.0
        _fill_search(sv, b, ball_f, ball_i, params, predx[b], predy[b], rs, params[P_SIGWIDE], vx, vy, blur)
        x, y, h, tot = search_population(frame, lut, tabs[b], sv, geo, ctr, sat, memo, excl[:ne])
        for j in range(6):
            ball_f[b, F_B + j] = sv[16 + j]
        if h >= params[P_HLOST] or not recover:
            acc[b] = True
            accx[b] = x
            accy[b] = y
            h1[b] = h
    # 4. refine, lock, velocities, pots
    others = np.zeros((nb, 2))
    wts = np.zeros(N_BINS)
    for b in range(nb):
        if ball_i[b, I_STATE] != ON_TABLE:
            continue
        x = accx[b] if acc[b] else predx[b]
        y = accy[b] if acc[b] else predy[b]
        if acc[b] and (flags & SUBPX) != 0:
            m = 0
            for o in range(nb):
                if o != b and ball_i[o, I_STATE] == ON_TABLE:
                    ox = accx[o] if acc[o] else ball_f[o, F_OX]
                    oy = accy[o] if acc[o] else ball_f[o, F_OY]
                    lim = 2.0 * (ball_f[b, F_R] + ball_f[o, F_R]) + 4.0
                    if (ox - x) ** 2 + (oy - y) ** 2 < lim * lim:
                        others[m, 0] = ox
                        others[m, 1] = oy
                        m += 1
            dvx = (x - ball_f[b, F_X]) / gap
            dvy = (y - ball_f[b, F_Y]) / gap
            svx = 0.0
            svy = 0.0
            streak = blur and math.hypot(dvx, dvy) * params[P_EXPOSURE] > 0.5 * ball_f[b, F_R]
            for q in range(N_BINS):
                wts[q] = tabs[b, T_LIKE, q]
                if streak and params[P_BLURW] * tabs[b, T_FG, q] > wts[q]:
                    wts[q] = params[P_BLURW] * tabs[b, T_FG, q]
            if blur:
                svx = dvx * params[P_EXPOSURE]
                svy = dvy * params[P_EXPOSURE]
            done = False
            if ball_i[b, I_LOCKED] == 1 and (flags & LOCK) != 0 and not streak:
                # a still ball: one centroid step from its lock tells whether it is still there
                lx = ball_f[b, F_LX]
                ly = ball_f[b, F_LY]
                rx, ry, mass = refine_centre(frame, lut, wts, geo, lx, ly, ball_f[b, F_R], 0.0, 0.0, others[:m], 1)
                if mass > 0.0 and (rx - lx) ** 2 + (ry - ly) ** 2 < (0.5 * params[P_LOCKTOL]) ** 2:
                    x = rx
                    y = ry
                    done = True
            if not done:
                rx, ry, mass = refine_centre(frame, lut, wts, geo, x, y, ball_f[b, F_R], svx, svy, others[:m], 4)
                if mass > 0.0:
                    x = rx
                    y = ry
        accx[b] = x
        accy[b] = y
    for b in range(nb):
        st = ball_i[b, I_STATE]
        if st == POTTED:
            out[b, O_X] = ball_f[b, F_OX]
            out[b, O_Y] = ball_f[b, F_OY]
            out[b, O_Z] = ball_f[b, F_Z]
            out[b, O_POTTED] = 1.0
            out[b, O_UNCERTAIN] = 0.0
            out[b, O_H] = 0.0
            out[b, O_LOCKED] = 0.0
            out[b, O_FOUND] = 0.0
            continue
        if st == SINKING:
            ball_f[b, F_Z] -= params[P_SINK]
            if ball_f[b, F_Z] <= -ball_f[b, F_DIAM]:
                ball_i[b, I_STATE] = POTTED
            out[b, O_X] = ball_f[b, F_OX]
            out[b, O_Y] = ball_f[b, F_OY]
            out[b, O_Z] = ball_f[b, F_Z]
            out[b, O_POTTED] = 1.0 if ball_i[b, I_STATE] == POTTED else 0.0
            out[b, O_UNCERTAIN] = 0.0
            out[b, O_H] = 0.0
            out[b, O_LOCKED] = 0.0
            out[b, O_FOUND] = 0.0
            continue
        x = accx[b]
        y = accy[b]
        uncertain = 0.0
        if acc[b]:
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
            ball_f[b, F_H] = h1[b]
            rep_x = x
            rep_y = y
            if (flags & LOCK) != 0:
                tol = params[P_LOCKTOL]
                if ball_f[b, F_LN] > 0.0 and (x - ball_f[b, F_LX]) ** 2 + (y - ball_f[b, F_LY]) ** 2 < tol * tol:
                    n = ball_f[b, F_LN]
                    ball_f[b, F_LX] = (ball_f[b, F_LX] * n + x) / (n + 1.0)
                    ball_f[b, F_LY] = (ball_f[b, F_LY] * n + y) / (n + 1.0)
                    ball_f[b, F_LN] = min(n + 1.0, 50.0)
                else:
                    ball_f[b, F_LX] = x
                    ball_f[b, F_LY] = y
                    ball_f[b, F_LN] = 1.0
                if ball_f[b, F_LN] >= 2.0:
                    ball_i[b, I_LOCKED] = 1
                    ball_f[b, F_VX] = 0.0
                    ball_f[b, F_VY] = 0.0
                    rep_x = ball_f[b, F_LX]
                    rep_y = ball_f[b, F_LY]
                else:
                    ball_i[b, I_LOCKED] = 0
            else:
                ball_i[b, I_LOCKED] = 1 if (ball_f[b, F_VX] ** 2 + ball_f[b, F_VY] ** 2) < 0.01 else 0
            if (flags & POTPATH) == 0:
                # the paper's rule: a centre over a pocket starts sinking
                if site_zone(geo, rep_x, rep_y, 0.0) == 1:
                    ball_i[b, I_STATE] = SINKING
                    ball_f[b, F_Z] -= params[P_SINK]
        else:
            uncertain = 1.0
            ball_i[b, I_LOST] += 1
            locked = ball_i[b, I_LOCKED] == 1 and (flags & LOCK) != 0
            if locked:
                rep_x = ball_f[b, F_LX]
                rep_y = ball_f[b, F_LY]
            else:
                ball_f[b, F_X] = x
                ball_f[b, F_Y] = y
                ball_f[b, F_VX] *= 0.9
                ball_f[b, F_VY] *= 0.9
                rep_x = x
                rep_y = y
            if (flags & POTPATH) != 0 and not locked:
                mx, my = to_mm(geo[2:11], ball_f[b, F_SX], ball_f[b, F_SY])
                ex, ey = to_mm(geo[2:11], rep_x, rep_y)
                p = _nearest_pocket(geo, mx, my, ball_f[b, F_RMM])
                if p < 0:
                    p = _nearest_pocket(geo, ex, ey, ball_f[b, F_RMM])
                ball_i[b, I_POCKET] = p
                if p >= 0 and ball_i[b, I_LOST] >= int(params[P_POTN]):
                    ball_i[b, I_STATE] = POTTED
                    ball_f[b, F_Z] = -ball_f[b, F_DIAM]
                    rep_x = ball_f[b, F_SX]
                    rep_y = ball_f[b, F_SY]
                    uncertain = 0.0
        ball_f[b, F_OX] = rep_x
        ball_f[b, F_OY] = rep_y
        out[b, O_X] = rep_x
        out[b, O_Y] = rep_y
        out[b, O_Z] = ball_f[b, F_Z]
        out[b, O_POTTED] = 1.0 if ball_i[b, I_STATE] == POTTED else 0.0
        out[b, O_UNCERTAIN] = uncertain
        out[b, O_H] = h1[b] if acc[b] else 0.0
        out[b, O_LOCKED] = float(ball_i[b, I_LOCKED])
        out[b, O_FOUND] = 1.0 if acc[b] else 0.0
