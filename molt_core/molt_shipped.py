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
   ball always, another ball only when it is moving, when a moving ball came close enough to
   hit it (a ball at rest does not move by itself, so a ball hidden under an arm stays where it
   was), or when it has been lost for ``P_LOSTWIDE`` frames. The radius grows with the frames
   lost (recovery).
4. Refinement to sub-pixel centres (``refine_centre``); locks on still balls; velocities; pots.
   A lock reports a fixed centre while the measured centre stays within ``lock_tol`` of the
   mean measurement of the lock (a lock made at the reset reports the reset centre, whatever the
   measurement's bias, e.g. a green ball's pull towards its shadow); a locked ball other than
   the cue ball unlocks only when something touched it. A ball whose measured path enters a
   pocket mouth while moving sinks (potted); one that vanishes on a path into a pocket mouth is
   potted after ``pot_confirm`` frames (the caller back-dates it); one that vanishes elsewhere
   is held and marked uncertain until it is found again.
"""
import math

import numpy as np
from numba import njit

from molt_core.molt_kernels import N_BINS
from molt_core.molt_search import (G_MM2PX, G_NPK, G_PK, G_PX2MM, T_LIKE, T_STREAK, refine_centre,
                                   search_population, site_zone, to_mm, to_px)

# ball_f columns
F_X, F_Y, F_VX, F_VY, F_Z, F_R, F_RE, F_LX, F_LY, F_LN, F_H, F_SX, F_SY = range(13)
F_B = 13  # six values: the three best sites of the last search
F_DIAM, F_OX, F_OY, F_RMM, F_MX, F_MY, F_DX, F_DY = 19, 20, 21, 22, 23, 24, 25, 26
NF = 27
# ball_i columns
I_OFF, I_N, I_STATE, I_LOST, I_K, I_HALF, I_CUE, I_FOUND, I_POCKET, I_SWAP, I_LOCKED, I_SEEN = range(12)
# I_SEEN: 0 while a ball is lost after something touched it (it keeps searching widely)
I_INPOCKET = 12  # consecutive frames seen inside a pocket mouth after a path into it
NI = 13
ON_TABLE, POTTED, SINKING = 0, 1, 2
# params
P_ALPHA, P_HFOUND, P_HLOST, P_RSMIN, P_RSSPEED, P_SIGMIN, P_EXPOSURE, P_LOCKTOL = range(8)
P_FLAGS, P_GAP, P_BLURW, P_POTN, P_CONTACT, P_GROW, P_SINK, P_SIGWIDE = range(8, 16)
P_LOSTWIDE = 16
P_GEO = 20  # geo block as in molt_search.site_zone
# flags
HARD, MOTION, BLUR, SUBPX, LOCK, POTPATH, RECOVER = 1, 2, 4, 8, 16, 32, 64
LOCK_FREEZE = 8.0  # frames after which a lock's reported centre no longer moves
BODY = 0.9  # a lost ball's window may not sit within BODY * (r1 + r2) of an accepted ball
# out columns
O_X, O_Y, O_Z, O_POTTED, O_UNCERTAIN, O_H, O_LOCKED, O_FOUND, O_INPOCKET = range(9)
NO = 9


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
def _fill_search(sv, b, ball_f, ball_i, params, ax, ay, vx, vy, rs, sigma, use_fg):
    """The search vector of ball b: from (ax, ay) along (vx, vy), the box of half-size rs
    about the middle of that path."""
    sv[0] = ball_i[b, I_K]
    sv[1] = ball_i[b, I_HALF]
    sv[2] = ball_i[b, I_OFF]
    sv[3] = ball_i[b, I_N]
    sv[4] = ax + 0.5 * vx
    sv[5] = ay + 0.5 * vy
    sv[14] = ax
    sv[15] = ay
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
def _predict(geo, ax, ay, vx, vy, r_mm):
    """Where a ball at pixel (ax, ay) moving (vx, vy) px this frame gap will be: straight on,
    reflected off a cushion it would cross (not where it heads into a pocket mouth)."""
    mx, my = to_mm(geo[G_PX2MM:G_PX2MM + 9], ax + vx, ay + vy)
    if _nearest_pocket(geo, mx, my, 0.0) >= 0:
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
def _conflicts(x, y, b, ball_f, acc, accx, accy, nb):
    for o in range(nb):
        if o != b and acc[o]:
            lim = 0.8 * (ball_f[b, F_R] + ball_f[o, F_R])  # loose: pass-one centres are whole pixels
            if (x - accx[o]) ** 2 + (y - accy[o]) ** 2 < lim * lim:
                return True
    return False


@njit(cache=True, nogil=True)
def _nearest_pocket(geo, xmm, ymm, slack_mm):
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
def _weights(tabs, b, streak, blur_w, wts):
    """Refinement weights of ball b: its colour likelihood, plus not-baize for a streak."""
    for q in range(N_BINS):
        wts[q] = tabs[b, T_LIKE, q]
        if streak and blur_w * tabs[b, T_STREAK, q] > wts[q]:
            wts[q] = blur_w * tabs[b, T_STREAK, q]


@njit(cache=True, nogil=True)
def _neighbours(b, x, y, ball_f, ball_i, acc, accx, accy, others):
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


def anchor_locks(frame, lut, tabs, ball_f, ball_i, params):
    """At the reset: measure every ball where the caller says it is and lock it there."""
    _anchor_locks(frame, lut, tabs, ball_f, ball_i, params)


@njit(cache=True, nogil=True)
def _anchor_locks(frame, lut, tabs, ball_f, ball_i, params):
    nb = ball_f.shape[0]
    geo = params[P_GEO:]
    others = np.zeros((nb, 2))
    wts = np.zeros(N_BINS)
    acc = np.ones(nb, np.bool_)
    accx = ball_f[:, F_X].copy()
    accy = ball_f[:, F_Y].copy()
    for b in range(nb):
        x = ball_f[b, F_X]
        y = ball_f[b, F_Y]
        mx = x
        my = y
        if (int(params[P_FLAGS]) & SUBPX) != 0:
            m = _neighbours(b, x, y, ball_f, ball_i, acc, accx, accy, others)
            _weights(tabs, b, False, params[P_BLURW], wts)
            rx, ry, mass = refine_centre(frame, lut, wts, geo, x, y, ball_f[b, F_R], 0.0, 0.0, others[:m], 6)
            if mass > 0.0:
                mx = rx
                my = ry
        ball_f[b, F_MX] = mx
        ball_f[b, F_MY] = my
        ball_f[b, F_DX] = x - mx
        ball_f[b, F_DY] = y - my
        ball_f[b, F_LX] = x
        ball_f[b, F_LY] = y
        ball_f[b, F_LN] = LOCK_FREEZE  # the caller's centre is reported as long as the ball is still
        ball_i[b, I_LOCKED] = 1 if (int(params[P_FLAGS]) & LOCK) != 0 else 0


@njit(cache=True, nogil=True)
def _shipped_frame(frame, lut, tabs, ball_f, ball_i, params, ctr, sat, memo, out):
    """One frame for every ball; arrays as built by ``molt_core.molt_cores.ShippedCore``."""
    nb = ball_f.shape[0]
    flags = int(params[P_FLAGS])
    gap = params[P_GAP]
    geo = params[P_GEO:]
    hard = (flags & HARD) != 0
    motion = (flags & MOTION) != 0
    blur = (flags & BLUR) != 0
    recover = (flags & RECOVER) != 0
    lock = (flags & LOCK) != 0
    sv = np.zeros(22)
    predx = np.zeros(nb)
    predy = np.zeros(nb)
    pvx = np.zeros(nb)
    pvy = np.zeros(nb)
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
        if ball_i[b, I_LOCKED] == 1 and lock:
            ax = ball_f[b, F_LX]
            ay = ball_f[b, F_LY]
        else:
            ax = ball_f[b, F_X]
            ay = ball_f[b, F_Y]
        if motion and (vx != 0.0 or vy != 0.0):
            ex, ey = _predict(geo, ax, ay, vx, vy, ball_f[b, F_RMM])
            vx = ex - ax
            vy = ey - ay
        predx[b] = ax + vx
        predy[b] = ay + vy
        pvx[b] = vx
        pvy[b] = vy
        speed = math.hypot(vx, vy)
        if motion:
            # the path from here to the prediction, and room to be deflected off it
            rs = min(0.5 * speed + params[P_RSMIN] + params[P_RSSPEED] * speed, ball_f[b, F_RE])
            sigma = max(params[P_SIGMIN], 0.25 * speed)
        else:
            rs = ball_f[b, F_RE]
            sigma = params[P_SIGWIDE]
        if not recover and ball_i[b, I_LOST] > 0:
            rs = ball_f[b, F_RE]
        use_fg = blur and speed * params[P_EXPOSURE] > 0.5 * ball_f[b, F_R]
        _fill_search(sv, b, ball_f, ball_i, params, ax, ay, vx, vy, rs, sigma, use_fg)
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
    # contact: which still balls could have been hit this frame
    endx = np.zeros(nb)
    endy = np.zeros(nb)
    for o in range(nb):
        endx[o] = accx[o] if acc[o] else predx[o]
        endy[o] = accy[o] if acc[o] else predy[o]
    touched = np.zeros(nb, np.bool_)
    for b in range(nb):
        if ball_i[b, I_STATE] == ON_TABLE:
            touched[b] = (not hard) or ball_i[b, I_CUE] == 1 or ball_i[b, I_LOCKED] == 0 \
                or ball_i[b, I_SEEN] == 0 or _hit_by_other(b, ball_f, ball_i, endx, endy, params[P_CONTACT])
    # 3. wide pass for the others, accepted bodies excluded
    excl = np.zeros((nb, 3))
    for oi in range(nb):
        b = order[oi]
        if ball_i[b, I_STATE] != ON_TABLE or acc[b]:
            continue
        if not recover and not hard:
            continue
        if not (touched[b] or ball_i[b, I_LOST] >= int(params[P_LOSTWIDE])):
            continue
        ne = 0
        if hard:
            for o in range(nb):
                if acc[o]:
                    excl[ne, 0] = accx[o]
                    excl[ne, 1] = accy[o]
                    excl[ne, 2] = BODY * (ball_f[b, F_R] + ball_f[o, F_R])
                    ne += 1
        grow = 1.0 + params[P_GROW] * ball_i[b, I_LOST]
        rs = min(ball_f[b, F_RE] * grow, 2.0 * ball_f[b, F_RE])
        vx = pvx[b]
        vy = pvy[b]
        _fill_search(sv, b, ball_f, ball_i, params, predx[b] - vx, predy[b] - vy, vx, vy, rs, params[P_SIGWIDE], blur)
        x, y, h, tot = search_population(frame, lut, tabs[b], sv, geo, ctr, sat, memo, excl[:ne])
        for j in range(6):
            ball_f[b, F_B + j] = sv[16 + j]
        # a ball searched only because it has been lost a while must match as well as a found one
        need = params[P_HLOST] if touched[b] else params[P_HFOUND]
        if h >= need or not recover:
            acc[b] = True
            accx[b] = x
            accy[b] = y
            h1[b] = h
            touched[b] = True
    # 4. refine, lock, velocities, pots
    others = np.zeros((nb, 2))
    wts = np.zeros(N_BINS)
    still = np.zeros(nb, np.bool_)
    for b in range(nb):
        if ball_i[b, I_STATE] != ON_TABLE or not acc[b]:
            continue
        x = accx[b]
        y = accy[b]
        locked = ball_i[b, I_LOCKED] == 1 and lock
        if (flags & SUBPX) != 0:
            m = _neighbours(b, x, y, ball_f, ball_i, acc, accx, accy, others)
            span = gap * (ball_i[b, I_LOST] + 1)
            dvx = (x - ball_f[b, F_SX]) / span
            dvy = (y - ball_f[b, F_SY]) / span
            streak = blur and math.hypot(dvx, dvy) * params[P_EXPOSURE] > 0.5 * ball_f[b, F_R]
            _weights(tabs, b, streak, params[P_BLURW], wts)
            done = False
            if locked:
                # a still ball: one centroid step from its measured centre tells if it is there
                mx = ball_f[b, F_MX]
                my = ball_f[b, F_MY]
                rx, ry, mass = refine_centre(frame, lut, wts, geo, mx, my, ball_f[b, F_R], 0.0, 0.0, others[:m], 1)
                if mass > 0.0 and (rx - mx) ** 2 + (ry - my) ** 2 < (0.5 * params[P_LOCKTOL]) ** 2:
                    x = rx
                    y = ry
                    done = True
                    still[b] = True
                elif not touched[b]:
                    # it did not move by itself: a hand, the cue or a shadow is over it
                    x = mx
                    y = my
                    done = True
                    still[b] = True
            if not done:
                # the capsule spans one and a half frame intervals: longer than any streak, with
                # room for a start off its middle, so the centroid is the streak's middle
                # whatever the exposure
                svx = 1.5 * dvx if streak else 0.0
                svy = 1.5 * dvy if streak else 0.0
                rx, ry, mass = refine_centre(frame, lut, wts, geo, x, y, ball_f[b, F_R], svx, svy, others[:m], 6)
                if mass > 0.0:
                    x = rx
                    y = ry
        elif locked and not touched[b]:
            still[b] = True
            x = ball_f[b, F_MX]
            y = ball_f[b, F_MY]
        accx[b] = x
        accy[b] = y
    for b in range(nb):
        st = ball_i[b, I_STATE]
        if st == POTTED or st == SINKING:
            if st == SINKING:
                ball_f[b, F_Z] -= params[P_SINK]
                if ball_f[b, F_Z] <= -ball_f[b, F_DIAM]:
                    ball_f[b, F_Z] = -ball_f[b, F_DIAM]
                    ball_i[b, I_STATE] = POTTED
            _write_out(out, b, ball_f[b, F_OX], ball_f[b, F_OY], ball_f[b, F_Z], 1.0, 0.0, 0.0, 0.0, 0.0)
            out[b, O_INPOCKET] = 0.0
            continue
        if acc[b]:
            _update_found(b, accx[b], accy[b], h1[b], still[b], ball_f, ball_i, params, gap, flags, geo, predx[b], predy[b])
            uncertain = 0.0
        else:
            if touched[b]:
                ball_i[b, I_SEEN] = 0  # lost after a touch: it may be anywhere it could have been sent
            _update_lost(b, ball_f, ball_i, params, gap, flags, geo)
            uncertain = 0.0 if ball_i[b, I_STATE] != ON_TABLE else 1.0
        potted = 1.0 if ball_i[b, I_STATE] != ON_TABLE else 0.0
        _write_out(out, b, ball_f[b, F_OX], ball_f[b, F_OY], ball_f[b, F_Z], potted, uncertain,
                   h1[b] if acc[b] else 0.0, float(ball_i[b, I_LOCKED]), 1.0 if acc[b] else 0.0)
        out[b, O_INPOCKET] = 1.0 if ball_i[b, I_INPOCKET] > 0 else 0.0


@njit(cache=True, nogil=True)
def _write_out(out, b, x, y, z, potted, uncertain, h, locked, found):
    out[b, O_X] = x
    out[b, O_Y] = y
    out[b, O_Z] = z
    out[b, O_POTTED] = potted
    out[b, O_UNCERTAIN] = uncertain
    out[b, O_H] = h
    out[b, O_LOCKED] = locked
    out[b, O_FOUND] = found


@njit(cache=True, nogil=True)
def _update_found(b, x, y, h, still, ball_f, ball_i, params, gap, flags, geo, px, py):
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
    pk = _nearest_pocket(geo, mx, my, 0.0)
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
def _update_lost(b, ball_f, ball_i, params, gap, flags, geo):
    """State of a ball not seen this frame: held (locked) or coasting; potted near a pocket."""
    ball_i[b, I_LOST] += 1
    locked = ball_i[b, I_LOCKED] == 1 and (flags & LOCK) != 0
    if locked:
        rep_x = ball_f[b, F_LX]
        rep_y = ball_f[b, F_LY]
    else:
        ox = ball_f[b, F_X]
        oy = ball_f[b, F_Y]
        nx, ny = _predict(geo, ox, oy, ball_f[b, F_VX] * gap, ball_f[b, F_VY] * gap, ball_f[b, F_RMM])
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
    p = ball_i[b, I_POCKET] if ball_i[b, I_INPOCKET] > 0 else _nearest_pocket(geo, sx, sy, slack)
    if p < 0:
        p = _nearest_pocket(geo, ex, ey, slack)
    ball_i[b, I_POCKET] = p
    if p >= 0 and ball_i[b, I_LOST] >= int(params[P_POTN]):
        ball_i[b, I_STATE] = POTTED
        ball_f[b, F_Z] = -ball_f[b, F_DIAM]
        ball_f[b, F_OX] = ball_f[b, F_SX]
        ball_f[b, F_OY] = ball_f[b, F_SY]
