"""The shipped MOLT frame kernel: the paper's populations plus hard bodies, a motion prior,
sub-pixel centres, still-ball locks, pots from the path, and recovery of lost balls.

Private to the tracker (``molt_core.tracker`` builds the arrays and reads the results). One call
per frame does every ball, so the per-frame Python cost is one dispatch.

Per frame:

1. Narrow pass. Each ball on the table searches along where it is heading (its velocity times
   the frame gap, reflected off a cushion it would cross), in a box that grows with its speed;
   a locked still ball searches a pixel about its lock. Populations are the paper's (three best
   carried, then 50/30/20 % about the best; see ``search.search_population``).
2. Acceptance, best histogram weight first. A ball whose window matches (h >= h_found) and does
   not sit on a ball already accepted is placed; a population that converged on a neighbour is
   refused (counted as a swap corrected) and searches again in step 3. A still ball seen here
   is checked with one centroid step, so a ball pushed this frame counts as moving for step 3.
3. Wide searches for the rest (``priors.wide_search``), movers first, accepted bodies
   excluded: the cue ball always; another ball when it is moving, when a moving ball's path
   this frame came close enough to touch it (a ball at rest does not move by itself, so one
   under an arm stays where it was), or when lost for ``P_LOSTWIDE`` frames. A struck cue
   ball is looked for away from the cue (seen behind it while it was still), a hit ball along
   the line of centres, a moving one further along its line; first on its colours, then, if
   still not found, on anything that differs from the empty table along those lines.
4. Refinement to sub-pixel centres (``refine.py``), locks on still balls, velocities and
   pots (``update.py``). A lock reports a fixed centre while the measured centre stays within
   ``lock_tol`` of the lock's mean measurement (a lock made at the reset reports the reset
   centre, whatever the measurement's bias, e.g. a green ball's pull towards its shadow). A ball
   whose measured path enters a pocket mouth and vanishes (or stays in it) is potted, the caller
   back-dating the pot to the mouth; one that vanishes elsewhere is held and marked uncertain
   until it is found again, the caller interpolating the gap.
5. Bare cloth. A ball unseen on the open cloth whose window has looked like the
   empty table for ``BARE_FRAMES`` frames is not there: a lock is dropped, so it is searched for
   as lost (a ball under an arm or the cue is not bare cloth and stays held; one whose colours
   hardly differ from the baize at the reset, green on green, is never tested). A unique ball
   (``held.py``) lost so, or lost while moving and not found about its path, is looked for
   over the whole table every ``SCAN_EVERY`` frames (``search.table_scan``). A window the
   wide searches or the scan find that is bare cloth (``held.cloth_only``) is not taken.

Development note: numba's on-disk cache keys each function on its own file, so after editing
a kernel module other than the one holding a cached caller, delete
``molt_core/tracker/__pycache__/*.nb*`` (a fresh install compiles from scratch).
"""
import math

import numpy as np
from numba import njit

from molt_core.tracker.held import bare_and_unique, cloth_only, table_box
from molt_core.tracker.kernels import N_BINS
from molt_core.tracker.layout import (
    BARE_FF,
    BARE_FRAMES,
    BARE_TESTABLE,
    BLUR,
    BODY,
    CUE_IN,
    CUE_MIN_PX,
    CUE_OUT,
    F_B,
    F_CUEN,
    F_CUEX,
    F_CUEY,
    F_DIAM,
    F_DX,
    F_DY,
    F_FF0,
    F_H,
    F_LN,
    F_LX,
    F_LY,
    F_MX,
    F_MY,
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
    F_X,
    F_Y,
    F_Z,
    HARD,
    I_BARE,
    I_CUE,
    I_HALF,
    I_INPOCKET,
    I_LOCKED,
    I_LOST,
    I_SEEN,
    I_STATE,
    I_STRUCK,
    I_SWAP,
    I_UNIQUE,
    LOCK,
    LOCK_FREEZE,
    LOCK_KEEP,
    MOTION,
    O_INPOCKET,
    ON_TABLE,
    P_BLURW,
    P_CONTACT,
    P_EXPOSURE,
    P_FLAGS,
    P_GAP,
    P_GEO,
    P_HFOUND,
    P_HLOST,
    P_LOCKTOL,
    P_LOSTWIDE,
    P_RSLOCK,
    P_RSMIN,
    P_RSSPEED,
    P_SIGMIN,
    P_SIGWIDE,
    P_SINK,
    POTPATH,
    POTTED,
    RECOVER,
    SCAN,
    SCAN_EVERY,
    SINKING,
    STRUCK_FRAMES,
    SUBPX,
)
from molt_core.tracker.priors import (
    conflicts,
    contact,
    fill_search,
    frame_light,
    neighbours,
    predict,
    refine_weights,
    wide_search,
)
from molt_core.tracker.refine import fg_centroid, foreign_centroid, refine_centre
from molt_core.tracker.search import (
    N_SV,
    S_BEST,
    T_BAIZE,
    foreground_fraction,
    search_population,
    site_zone,
    table_scan,
)
from molt_core.tracker.update import update_found, update_lost, write_out


def anchor_locks(frame, lut, tabs, ball_f, ball_i, params, memo):
    """At the reset: measure every ball where the caller says it is and lock it there; note
    which balls can be told from bare cloth and which no other ball looks like."""
    _anchor_locks(frame, lut, tabs, ball_f, ball_i, params, memo)


@njit(cache=True, nogil=True)
def _anchor_locks(frame, lut, tabs, ball_f, ball_i, params, memo):
    nb = ball_f.shape[0]
    geo = params[P_GEO:]
    bare_and_unique(frame, lut, tabs, ball_f, ball_i, params, memo)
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
            m = neighbours(b, x, y, ball_f, ball_i, acc, accx, accy, others)
            refine_weights(tabs, b, False, params[P_BLURW], wts)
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
def shipped_frame(frame, lut, tabs, ball_f, ball_i, params, ctr, sat, memo, out):
    """One frame for every ball; arrays as built by ``molt_core.tracker.cores.ShippedCore``."""
    nb = ball_f.shape[0]
    flags = int(params[P_FLAGS])
    gap = params[P_GAP]
    geo = params[P_GEO:]
    hard = (flags & HARD) != 0
    motion = (flags & MOTION) != 0
    blur = (flags & BLUR) != 0
    recover = (flags & RECOVER) != 0
    lock = (flags & LOCK) != 0
    sv = np.zeros(N_SV)
    frame_light(frame, memo, params, ball_f, ball_i, sv)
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
            ex, ey = predict(geo, ax, ay, vx, vy, ball_f[b, F_RMM])
            vx = ex - ax
            vy = ey - ay
        predx[b] = ax + vx
        predy[b] = ay + vy
        pvx[b] = vx
        pvy[b] = vy
        speed = math.hypot(vx, vy)
        if motion:
            # the path from here to the prediction, and room to be deflected off it; a locked
            # ball only needs to show it is still there (its refinement sees small moves)
            rmin = params[P_RSLOCK] if (ball_i[b, I_LOCKED] == 1 and lock) else params[P_RSMIN]
            rs = min(0.5 * speed + rmin + params[P_RSSPEED] * speed, ball_f[b, F_RE])
            sigma = max(params[P_SIGMIN], 0.25 * speed)
        else:
            rs = ball_f[b, F_RE]
            sigma = params[P_SIGWIDE]
        if not recover and ball_i[b, I_LOST] > 0:
            rs = ball_f[b, F_RE]
        use_fg = 1 if (blur and speed * params[P_EXPOSURE] > 0.5 * ball_f[b, F_R]) else 0
        fill_search(sv, b, ball_f, ball_i, params, ax, ay, vx, vy, rs, sigma, use_fg)
        x, y, h, tot = search_population(frame, lut, tabs[b], sv, geo, ctr, sat, memo, no_excl)
        for j in range(6):
            ball_f[b, F_B + j] = sv[S_BEST + j]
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
        if recover and ball_i[b, I_CUE] == 1 and ball_i[b, I_LOCKED] == 1 and lock \
                and h1[b] < LOCK_KEEP * ball_f[b, F_H]:
            # the still cue ball matching much worse than it has been: the cue's tip is where it
            # was, so it has been struck, not simply still there
            continue
        if hard and conflicts(cx1[b], cy1[b], b, ball_f, acc, accx, accy, nb):
            ball_i[b, I_SWAP] = 1
            continue
        acc[b] = True
        accx[b] = cx1[b]
        accy[b] = cy1[b]
    # still balls seen in pass one: one centroid step from the measured centre of the lock tells
    # whether each is still (done before contact, so a ball pushed this frame can pass it on)
    others = np.zeros((nb, 2))
    wts = np.zeros(N_BINS)
    quick = np.zeros((nb, 2))
    q_still = np.zeros(nb, np.bool_)
    moved = np.zeros(nb, np.bool_)
    for b in range(nb):
        if acc[b] and lock and ball_i[b, I_LOCKED] == 1 and (flags & SUBPX) != 0:
            mx = ball_f[b, F_MX]
            my = ball_f[b, F_MY]
            m = neighbours(b, mx, my, ball_f, ball_i, acc, accx, accy, others)
            refine_weights(tabs, b, False, params[P_BLURW], wts)
            rx, ry, mass = refine_centre(frame, lut, wts, geo, mx, my, ball_f[b, F_R], 0.0, 0.0, others[:m], 1)
            quick[b, 0] = rx
            quick[b, 1] = ry
            if mass > 0.0 and (rx - mx) ** 2 + (ry - my) ** 2 < (0.5 * params[P_LOCKTOL]) ** 2:
                q_still[b] = True
            elif mass > 0.0:
                moved[b] = True
    # contact: which still balls could have been hit this frame
    endx = np.zeros(nb)
    endy = np.zeros(nb)
    for o in range(nb):
        if ball_i[o, I_LOCKED] == 1 and lock:
            endx[o] = quick[o, 0] + ball_f[o, F_DX] if moved[o] else ball_f[o, F_OX]
            endy[o] = quick[o, 1] + ball_f[o, F_DY] if moved[o] else ball_f[o, F_OY]
        else:
            endx[o] = accx[o] if acc[o] else predx[o]
            endy[o] = accy[o] if acc[o] else predy[o]
    touched = np.zeros(nb, np.bool_)
    hitvel = np.zeros((nb, 2))
    hitter = np.full(nb, -1, np.int64)
    for b in range(nb):
        if ball_i[b, I_STATE] == ON_TABLE:
            if hard and ball_i[b, I_CUE] == 0 and ball_i[b, I_LOCKED] == 1:
                hitter[b] = contact(b, ball_f, ball_i, endx, endy, params[P_CONTACT], gap, hitvel[b])
                sp = math.hypot(hitvel[b, 0], hitvel[b, 1])
                if hitter[b] >= 0 and sp > 0.5 and not acc[b]:
                    # hit and gone from its place: remember the line it was sent along
                    ball_i[b, I_STRUCK] = 1
                    ball_f[b, F_SHX] = hitvel[b, 0] / sp
                    ball_f[b, F_SHY] = hitvel[b, 1] / sp
                    ball_f[b, F_SHS] = sp
            touched[b] = (not hard) or ball_i[b, I_CUE] == 1 or ball_i[b, I_LOCKED] == 0 \
                or ball_i[b, I_SEEN] == 0 or hitter[b] >= 0
    # 3. wide pass for the others, accepted bodies excluded: first on colour evidence for every
    # ball, then, for those still not found, on motion evidence (anything on the cloth along
    # where a strike or a hit must have sent them)
    excl = np.zeros((nb, 3))
    how = np.zeros(nb, np.int64)        # 0 narrow pass, 1 wide search, 2 along a known path, 3 a strike off the lock
    tmp = np.zeros((nb, 8))
    for b in range(nb):
        tmp[b, 0] = predx[b]
        tmp[b, 1] = predy[b]
        tmp[b, 2] = pvx[b]
        tmp[b, 3] = pvy[b]
        tmp[b, 4] = hitvel[b, 0]
        tmp[b, 5] = hitvel[b, 1]
    # movers first (the cue ball, then balls in motion), still balls after them: a still ball's
    # hitter has then been found, and its contact is checked again on where the hitter went
    order3 = np.argsort(np.where(ball_i[:, I_LOCKED] == 1, 1.0, 0.0) - 0.5 * ball_i[:, I_CUE] - 0.01 * h1)
    for phase in range(1, 3 if blur else 2):
        for oi in range(nb):
            b = order3[oi]
            if ball_i[b, I_STATE] != ON_TABLE or acc[b]:
                continue
            if not recover and not hard:
                continue
            if hard and not touched[b] and ball_i[b, I_LOCKED] == 1 and lock:
                for o in range(nb):
                    if acc[o] and ball_i[o, I_LOCKED] == 0:
                        endx[o] = accx[o]
                        endy[o] = accy[o]
                hitter[b] = contact(b, ball_f, ball_i, endx, endy, params[P_CONTACT], gap, hitvel[b])
                if hitter[b] >= 0:
                    touched[b] = True
                    tmp[b, 4] = hitvel[b, 0]
                    tmp[b, 5] = hitvel[b, 1]
                    sp = math.hypot(hitvel[b, 0], hitvel[b, 1])
                    if sp > 0.5:
                        ball_i[b, I_STRUCK] = 1
                        ball_f[b, F_SHX] = hitvel[b, 0] / sp
                        ball_f[b, F_SHY] = hitvel[b, 1] / sp
                        ball_f[b, F_SHS] = sp
            if not (touched[b] or (ball_i[b, I_LOST] >= int(params[P_LOSTWIDE]) and not (
                    lock and ball_i[b, I_LOCKED] == 1 and foreground_fraction(
                        frame, memo, int(round(ball_f[b, F_LX])), int(round(ball_f[b, F_LY])), int(ball_i[b, I_HALF]),
                        sv) >= BARE_FF))):
                # a still ball nothing touched, unseen where it rests while something covers its
                # place (an arm, the cue: not the empty table there), stays held under it (blackball
                # hard shot02: searched for wide, a red under an arm was put on the arm and dragged
                # 75 px); once its place shows the empty table it is searched for as lost
                continue
            if (flags & POTPATH) != 0 and ball_i[b, I_INPOCKET] > 0:
                # gone from a pocket's mouth that its path led into: sunk there (a pot), not
                # somewhere else on the table that happens to look like it
                continue
            ne = 0
            if hard:
                for o in range(nb):
                    if acc[o]:
                        excl[ne, 0] = accx[o]
                        excl[ne, 1] = accy[o]
                        excl[ne, 2] = BODY * (ball_f[b, F_R] + ball_f[o, F_R])
                        ne += 1
            x, y, h, hw = wide_search(frame, lut, tabs, ball_f, ball_i, params, ctr, sat, memo, sv, excl[:ne],
                                       b, phase, hitter[b] >= 0, tmp)
            for j in range(6):
                ball_f[b, F_B + j] = sv[S_BEST + j]
            # a ball searched only because it has been lost a while must match as well as a found one
            need = params[P_HLOST] if touched[b] else params[P_HFOUND]
            if recover and phase == 1 and h < need and ball_i[b, I_UNIQUE] == 1 \
                    and ball_i[b, I_LOST] % SCAN_EVERY == 0 and (ball_i[b, I_BARE] >= BARE_FRAMES or (
                        ball_i[b, I_LOCKED] == 0 and ball_i[b, I_LOST] >= int(params[P_LOSTWIDE]))):
                # lost, and where it was is bare cloth, or lost while moving and not found about
                # its path: a ball no other looks like is somewhere on the table, so look over all
                # of it, on its colours and its streak's (as well as a found ball must match)
                fill_search(sv, b, ball_f, ball_i, params, x, y, 0.0, 0.0, 1.0, 1.0, 1 if blur else 0)
                tx0, ty0, tx1, ty1 = table_box(geo)
                sx_, sy_, sh = table_scan(frame, lut, tabs[b], sv, geo, sat, memo, excl[:ne], tx0, ty0, tx1, ty1,
                                          max(1, int(ball_i[b, I_HALF])))
                if sh >= params[P_HFOUND] and not cloth_only(frame, memo, sv, int(ball_i[b, I_HALF]), sx_, sy_):
                    x = sx_
                    y = sy_
                    h = sh
                    hw = SCAN
                    # found afresh: its motion is not known, nor how it got there
                    ball_f[b, F_X] = x
                    ball_f[b, F_Y] = y
                    ball_f[b, F_SX] = x
                    ball_f[b, F_SY] = y
                    ball_f[b, F_VX] = 0.0
                    ball_f[b, F_VY] = 0.0
                    ball_i[b, I_LOST] = 0
                    ball_i[b, I_STRUCK] = 0
                    for j in range(3):
                        ball_f[b, F_B + 2 * j] = x
                        ball_f[b, F_B + 2 * j + 1] = y
            if recover and h >= need and cloth_only(frame, memo, sv, int(ball_i[b, I_HALF]), x, y):
                h = -1.0  # a marking on the cloth matched its colours (a spot for a green on green)
            if h >= need or (not recover and phase == 1):
                acc[b] = True
                accx[b] = x
                accy[b] = y
                h1[b] = h
                how[b] = hw
                touched[b] = True
    # 4. refine, lock, velocities, pots
    still = np.zeros(nb, np.bool_)
    far = np.zeros((nb, 2))
    others = np.zeros((nb + 1, 2))
    for b in range(nb):
        if ball_i[b, I_STATE] != ON_TABLE or not acc[b]:
            continue
        x = accx[b]
        y = accy[b]
        locked = ball_i[b, I_LOCKED] == 1 and lock
        if (flags & SUBPX) != 0:
            m = neighbours(b, x, y, ball_f, ball_i, acc, accx, accy, others)
            if ball_i[b, I_CUE] == 1 and ball_f[b, F_CUEN] < 0.0 and 1 <= ball_i[b, I_STRUCK] <= STRUCK_FRAMES \
                    and m < nb:
                # just struck: the cue may still be on it (a push), so what lies beyond the ball's
                # back, towards the cue, is not ball (a virtual neighbour two radii behind)
                nn = math.hypot(ball_f[b, F_CUEX], ball_f[b, F_CUEY])
                if nn > 0.0:
                    others[m, 0] = x + 2.0 * ball_f[b, F_R] * ball_f[b, F_CUEX] / nn
                    others[m, 1] = y + 2.0 * ball_f[b, F_R] * ball_f[b, F_CUEY] / nn
                    m += 1
            span = gap * (ball_i[b, I_LOST] + 1)
            dvx = (x - ball_f[b, F_SX]) / span
            dvy = (y - ball_f[b, F_SY]) / span
            streak = blur and math.hypot(dvx, dvy) * params[P_EXPOSURE] > 0.5 * ball_f[b, F_R]
            refine_weights(tabs, b, streak, params[P_BLURW], wts)
            done = False
            if how[b] == 2 and blur:
                # struck from rest along a known line: the middle of what moved along it, from
                # where it was to as far again beyond the best window, every other ball left out
                ax = ball_f[b, F_SX]
                ay = ball_f[b, F_SY]
                ex = 2.0 * x - ax
                ey = 2.0 * y - ay
                mm = 0
                for o in range(nb):
                    if o != b and ball_i[o, I_STATE] == ON_TABLE:
                        far[mm, 0] = accx[o] if acc[o] else ball_f[o, F_OX]
                        far[mm, 1] = accy[o] if acc[o] else ball_f[o, F_OY]
                        mm += 1
                rx, ry, cnt = fg_centroid(frame, memo, sv, 0.5 * (ax + ex), 0.5 * (ay + ey),
                                          ex - ax, ey - ay, ball_f[b, F_R], far[:mm])
                if cnt >= 0.5 * math.pi * ball_f[b, F_R] ** 2:
                    x = rx
                    y = ry
                    done = True
            if not done and locked:
                # a still ball: the centroid step of pass two told whether it is there
                mx = ball_f[b, F_MX]
                my = ball_f[b, F_MY]
                if q_still[b]:
                    x = quick[b, 0]
                    y = quick[b, 1]
                    done = True
                    still[b] = True
                elif not touched[b] or (hard and hitter[b] < 0 and ball_i[b, I_CUE] == 0
                                        and (x - mx) ** 2 + (y - my) ** 2 < ball_f[b, F_R] ** 2):
                    # it did not move by itself: a hand, the cue or a shadow is over it, or its
                    # colour is weak (green on green baize) and nothing hit it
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
        if ball_i[b, I_CUE] != 1 or ball_i[b, I_STATE] != ON_TABLE or not motion or ball_f[b, F_CUEN] < 0.0:
            continue
        if not still[b]:
            continue
        # where the cue and the hand are, seen from the still cue ball (the other balls left out)
        r = ball_f[b, F_R]
        m = 0
        lim = (CUE_OUT + 1.6) * r
        for o in range(nb):
            if o != b and ball_i[o, I_STATE] == ON_TABLE:
                if (ball_f[o, F_OX] - ball_f[b, F_LX]) ** 2 + (ball_f[o, F_OY] - ball_f[b, F_LY]) ** 2 < lim * lim:
                    others[m, 0] = ball_f[o, F_OX]
                    others[m, 1] = ball_f[o, F_OY]
                    m += 1
        cx_, cy_, cn = foreign_centroid(frame, lut, tabs[b, T_BAIZE], ball_f[b, F_LX], ball_f[b, F_LY],
                                        CUE_IN * r, CUE_OUT * r, others[:m], 1.6 * r)
        ball_f[b, F_CUEX] = 0.5 * ball_f[b, F_CUEX] + 0.5 * cx_
        ball_f[b, F_CUEY] = 0.5 * ball_f[b, F_CUEY] + 0.5 * cy_
        ball_f[b, F_CUEN] = 0.5 * ball_f[b, F_CUEN] + 0.5 * cn
    for b in range(nb):
        st = ball_i[b, I_STATE]
        if st == POTTED or st == SINKING:
            if st == SINKING:
                ball_f[b, F_Z] -= params[P_SINK]
                if ball_f[b, F_Z] <= -ball_f[b, F_DIAM]:
                    ball_f[b, F_Z] = -ball_f[b, F_DIAM]
                    ball_i[b, I_STATE] = POTTED
            write_out(out, b, ball_f[b, F_OX], ball_f[b, F_OY], ball_f[b, F_Z], 1.0, 0.0, 0.0, 0.0, 0.0)
            out[b, O_INPOCKET] = 0.0
            continue
        if (how[b] == 2 or how[b] == 3) and acc[b]:
            # sent off along a line this frame (a strike or a hit): remember it for the next ones
            if ball_i[b, I_CUE] == 1:
                ball_f[b, F_CUEN] = -1.0  # struck: the cue has done its work for this shot
            if ball_i[b, I_STRUCK] == 0:
                ball_i[b, I_STRUCK] = 1
            nn = math.hypot(tmp[b, 6], tmp[b, 7])
            if nn > 0.0:
                ball_f[b, F_SHX] = tmp[b, 6] / nn
                ball_f[b, F_SHY] = tmp[b, 7] / nn
            ball_f[b, F_SHS] = math.hypot(accx[b] - ball_f[b, F_SX], accy[b] - ball_f[b, F_SY]) / gap
        if ball_i[b, I_STRUCK] > 0:
            ball_i[b, I_STRUCK] += 1
            if ball_i[b, I_STRUCK] > STRUCK_FRAMES:
                ball_i[b, I_STRUCK] = 0
        if acc[b]:
            ball_i[b, I_BARE] = 0
            was_locked = ball_i[b, I_LOCKED] == 1
            lx0 = ball_f[b, F_LX]
            ly0 = ball_f[b, F_LY]
            update_found(b, accx[b], accy[b], h1[b], still[b], ball_f, ball_i, params, gap, flags, geo, predx[b], predy[b])
            uncertain = 0.0
            if ball_i[b, I_CUE] == 1 and was_locked and ball_i[b, I_LOCKED] == 0 and ball_f[b, F_CUEN] >= 0.0 \
                    and math.hypot(accx[b] - lx0, accy[b] - ly0) > 0.5 * ball_f[b, F_R]:
                if ball_f[b, F_CUEN] >= CUE_MIN_PX and ball_i[b, I_STRUCK] == 0:
                    # the strike seen as a first small move: the shot line is away from the cue
                    nn = math.hypot(ball_f[b, F_CUEX], ball_f[b, F_CUEY])
                    ball_i[b, I_STRUCK] = 2  # this frame counted
                    ball_f[b, F_SHX] = -ball_f[b, F_CUEX] / nn
                    ball_f[b, F_SHY] = -ball_f[b, F_CUEY] / nn
                    ball_f[b, F_SHS] = math.hypot(accx[b] - lx0, accy[b] - ly0) / gap
                ball_f[b, F_CUEN] = -1.0  # struck: the cue has done its work for this shot
            elif ball_i[b, I_CUE] == 1 and ball_i[b, I_LOCKED] == 0 and \
                    math.hypot(ball_f[b, F_VX], ball_f[b, F_VY]) * gap > 0.5 * ball_f[b, F_R]:
                # off its lock and plainly moving (its strike began as a part-frame move): the cue's
                # direction, seen before the strike, says nothing of where it goes next
                ball_f[b, F_CUEN] = -1.0
            if recover and ball_f[b, F_FF0] >= BARE_TESTABLE and ball_i[b, I_INPOCKET] == 0 \
                    and site_zone(geo, ball_f[b, F_OX], ball_f[b, F_OY], 0.8 * ball_f[b, F_RMM]) == 0 \
                    and foreground_fraction(frame, memo, int(round(ball_f[b, F_OX])), int(round(ball_f[b, F_OY])),
                                            int(ball_i[b, I_HALF]), sv) < BARE_FF:
                # matched, but the image is the empty table where it is reported: not seen there
                uncertain = 1.0
        else:
            if touched[b]:
                ball_i[b, I_SEEN] = 0  # lost after a touch: it may be anywhere it could have been sent
            if recover and ball_f[b, F_FF0] >= BARE_TESTABLE and ball_i[b, I_INPOCKET] == 0 \
                    and site_zone(geo, ball_f[b, F_OX], ball_f[b, F_OY], 0.8 * ball_f[b, F_RMM]) == 0:
                # unseen on the open cloth (a pot is decided from the path, not here): does its
                # place look like the empty table (not an arm or the cue over it)?
                ff = foreground_fraction(frame, memo, int(round(ball_f[b, F_OX])), int(round(ball_f[b, F_OY])),
                                         int(ball_i[b, I_HALF]), sv)
                ball_i[b, I_BARE] = ball_i[b, I_BARE] + 1 if ff < BARE_FF else 0
                if ball_i[b, I_BARE] >= BARE_FRAMES and ball_i[b, I_LOCKED] == 1:
                    # not held there any longer: lost, and searched for as a lost ball is
                    ball_i[b, I_LOCKED] = 0
                    ball_i[b, I_SEEN] = 0
                    ball_f[b, F_VX] = 0.0
                    ball_f[b, F_VY] = 0.0
            update_lost(b, ball_f, ball_i, params, gap, flags, geo)
            uncertain = 0.0 if ball_i[b, I_STATE] != ON_TABLE else 1.0
        potted = 1.0 if ball_i[b, I_STATE] != ON_TABLE else 0.0
        write_out(out, b, ball_f[b, F_OX], ball_f[b, F_OY], ball_f[b, F_Z], potted, uncertain,
                   h1[b] if acc[b] else 0.0, float(ball_i[b, I_LOCKED]), 1.0 if acc[b] else 0.0)
        out[b, O_INPOCKET] = 1.0 if ball_i[b, I_INPOCKET] > 0 else 0.0
