"""Shipped MOLT's centre of a blurred (streaked) moving ball: the mid-point of its exposure.

Over the exposure a moving ball sweeps its disc along a segment; the image is the disc swept
along it, and the segment's middle is where the ball was at mid-exposure. Across the motion
the swept disc's edge is sharp, but at its two ends it is a ramp as long as the streak: there
the edge of a circle fit (the largest change along a ray, ``silhouette.py``) is wherever the
noise puts its peak within the ramp, and a fit started off the middle stays off it (it leans to
its start). The swept disc is point-symmetric about the segment's middle, though, and so is any
level of its coverage: along every ray this measures the edge as the middle of the ramp (the
centroid of the outward fall of the profile where it is at least ``STREAK_THR`` of its
steepest), and a circle fitted to those points is centred on the middle whatever the ramp's
length, from any start within reach (it is re-centred ``STREAK_ITERS`` times).

The profile is not the image's channels but the ball's colour off the cloth's: the component of
each sample orthogonal to the empty table's colour there (``cloth``, a unit BGR vector). A
ball's shadow, the vignetting and the lamp flicker only darken the cloth, which leaves that
component at zero, so the shadow that trails or leads a streak (part of its ramp in every
channel) does not pull its ends (realistic carom renders: the red's streak ends 0.4 px off).
A ball whose colour is close to the cloth's shade (a black, or a green on a green baize) shows
too little of it (``STREAK_CONTRAST``) and is left to the other measures.

Private to the tracker: ``cores.ShippedCore`` calls ``report_streaks`` after the circle
fits (``fit.report_fits``) on noisy frames; only the reported centres change.
"""
import math

import numpy as np
from numba import njit

from molt_core.tracker.layout import F_OX, F_OY, F_R, F_VX, F_VY, I_LOCKED, I_STATE, O_FOUND, O_X, O_Y, ON_TABLE
from molt_core.tracker.search import M_BG
from molt_core.tracker.silhouette import fit_circle, keep_edges, median_of, ray_samples

STREAK_MIN = 0.5       # radii of streak over the exposure from which a moving ball reports the streak fit
STREAK_LO = 0.5        # rays sampled from this many radii out ...
STREAK_HI = 1.6        # ... to this many plus half the streak
STREAK_THR = 0.3       # share of a ray's steepest fall that counts as its edge's ramp
STREAK_ITERS = 3       # fits, each from the last one's centre
STREAK_CONTRAST = 40.0  # grey levels of colour off the cloth's shade the ball must show (median over rays)
STREAK_MOVE = 0.3      # radii: a fit further than this from the report it started at is refused (a ball
                       # at 3 radii a frame on realistic snooker was pulled 2 px further off at 0.5)


@njit(cache=True, nogil=True)
def chroma_edges(frame, cx, cy, radius, length, rays, step, taps, cloth, others, pxs, pys, valid):
    """The edge of a swept disc along ``rays`` rays from (cx, cy), every ``step`` px from
    STREAK_LO radii to STREAK_HI radii plus half of ``length`` px (bilinear samples; the
    component orthogonal to the unit BGR vector ``cloth``, its norm smoothed along the ray
    with ``taps``, ends reflected). The edge is the centroid of the outward fall where it is
    at least STREAK_THR of its largest (the fall less that share as weights). Writes pxs, pys
    (rays,) and valid (rays,): not at the window's ends, at least 0.3 of the median and
    EDGE_MIN steep, not inside another ball (others (K, 3) x, y, radius px). Returns the
    median over the rays of the profile's range (grey levels), -1 when the window holds too
    few samples."""
    lo = STREAK_LO * radius
    hi = STREAK_HI * radius + 0.5 * length
    ns = int(math.ceil((hi + 0.5 * step - lo) / step))
    nt = taps.shape[0]
    kh = nt // 2
    nd = ns - 1
    if nd < 3:
        return -1.0
    samp = np.empty((ns + 2 * kh, 3))
    prof = np.empty(ns + 2 * kh)
    der = np.empty(nd)
    strength = np.empty(rays)
    span = np.empty(rays)
    tmp = np.empty(rays)
    edge = np.empty(rays, np.bool_)
    for a in range(rays):
        ang = a * 2.0 * math.pi / rays
        ex = math.cos(ang)
        ey = math.sin(ang)
        ray_samples(frame, cx, cy, ex, ey, lo, step, ns, kh, samp)
        for j in range(ns + 2 * kh):
            dot = samp[j, 0] * cloth[0] + samp[j, 1] * cloth[1] + samp[j, 2] * cloth[2]
            q0 = samp[j, 0] - dot * cloth[0]
            q1 = samp[j, 1] - dot * cloth[1]
            q2 = samp[j, 2] - dot * cloth[2]
            prof[j] = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        prev = 0.0
        pmin = 1e300
        pmax = -1e300
        best = -1.0
        kb = 0
        for j in range(ns):
            s = 0.0
            for t in range(nt):
                s += taps[t] * prof[j + t]
            pmin = min(pmin, s)
            pmax = max(pmax, s)
            if j > 0:
                d = max(prev - s, 0.0) / step
                der[j - 1] = d
                if d > best:
                    best = d
                    kb = j - 1
            prev = s
        i0 = kb
        while i0 > 0 and der[i0 - 1] >= STREAK_THR * best:
            i0 -= 1
        i1 = kb
        while i1 < nd - 1 and der[i1 + 1] >= STREAK_THR * best:
            i1 += 1
        sw = 0.0
        sx = 0.0
        for j in range(i0, i1 + 1):
            w = der[j] - STREAK_THR * best
            sw += w
            sx += w * (j + 0.5)
        dist = lo + (sx / sw if sw > 0.0 else kb + 0.5) * step
        strength[a] = best
        span[a] = pmax - pmin
        edge[a] = i0 > 0 and i1 < nd - 1
        pxs[a] = cx + dist * ex
        pys[a] = cy + dist * ey
    keep_edges(strength, edge, pxs, pys, others, tmp, valid)
    return median_of(span, np.ones(rays, np.bool_), tmp)


@njit(cache=True, nogil=True)
def streak_centre(frame, cx, cy, radius, length, rays, step, taps, cloth, others, res):
    """The middle of a ball swept ``length`` px over the exposure, from a start (cx, cy) px:
    ``chroma_edges`` and a robust circle fit (``fit_circle``), STREAK_ITERS times, each from
    the last centre. res (4,) <- x, y, contrast (the last ``chroma_edges`` value), ok (1.0 or
    0.0: every fit succeeded, the contrast is at least STREAK_CONTRAST and the centre is
    within STREAK_MOVE radii of the start); x, y are the start when not ok."""
    pxs = np.empty(rays)
    pys = np.empty(rays)
    valid = np.zeros(rays, np.bool_)
    fit = np.zeros(4)
    x = cx
    y = cy
    ok = True
    contrast = -1.0
    for _ in range(STREAK_ITERS):
        contrast = chroma_edges(frame, x, y, radius, length, rays, step, taps, cloth, others, pxs, pys, valid)
        if contrast < STREAK_CONTRAST:
            ok = False
            break
        fit_circle(pxs, pys, valid, x, y, radius + 0.25 * length, max(10, rays // 4), fit)
        if fit[3] < 0.5:
            ok = False
            break
        x = fit[0]
        y = fit[1]
    if ok and math.hypot(x - cx, y - cy) > STREAK_MOVE * radius:
        ok = False
    res[0] = x if ok else cx
    res[1] = y if ok else cy
    res[2] = contrast
    res[3] = 1.0 if ok else 0.0


@njit(cache=True, nogil=True)
def report_streaks(frame, ball_f, ball_i, out, memo, exposure, rays, step, taps):
    """Every moving (unlocked) ball seen this frame whose streak over the exposure (its speed
    times ``exposure``, the shutter's share of the frame interval) is at least STREAK_MIN
    radii reports ``streak_centre`` started at its report (out O_X/O_Y and ball_f F_OX/F_OY
    rewritten), the cloth's colour taken from the empty table (memo M_BG) there, the other
    balls on the table kept out. Returns the number of balls so reported."""
    nb = ball_f.shape[0]
    h = memo.shape[0]
    w = memo.shape[1]
    others = np.zeros((nb, 3))
    cloth = np.zeros(3)
    res = np.zeros(4)
    done = 0
    for b in range(nb):
        if ball_i[b, I_STATE] != ON_TABLE or out[b, O_FOUND] < 0.5 or ball_i[b, I_LOCKED] == 1:
            continue
        r = ball_f[b, F_R]
        length = math.hypot(ball_f[b, F_VX], ball_f[b, F_VY]) * exposure
        if not (length >= STREAK_MIN * r):
            continue
        cx = out[b, O_X]
        cy = out[b, O_Y]
        xi = min(max(int(round(cx)), 0), w - 1)
        yi = min(max(int(round(cy)), 0), h - 1)
        nrm = 0.0
        for c in range(3):
            cloth[c] = memo[yi, xi, M_BG + c]
            nrm += cloth[c] * cloth[c]
        nrm = math.sqrt(nrm)
        if nrm < 1.0:
            continue
        for c in range(3):
            cloth[c] /= nrm
        reach = (STREAK_HI + 1.0) * r + length + 2.0
        k = 0
        for o in range(nb):
            if o != b and ball_i[o, I_STATE] == ON_TABLE and (out[o, O_X] - cx) ** 2 + (out[o, O_Y] - cy) ** 2 < reach * reach:
                others[k, 0] = out[o, O_X]
                others[k, 1] = out[o, O_Y]
                others[k, 2] = ball_f[o, F_R]
                k += 1
        streak_centre(frame, cx, cy, r, length, rays, step, taps, cloth, others[:k], res)
        if res[3] < 0.5:
            continue
        out[b, O_X] = res[0]
        out[b, O_Y] = res[1]
        ball_f[b, F_OX] = res[0]
        ball_f[b, F_OY] = res[1]
        done += 1
    return done
