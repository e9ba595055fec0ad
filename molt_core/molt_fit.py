"""Shipped MOLT's reported centres from the ball's silhouette (the ``circle_fit`` improvement).

The tracker's centres come from colour: the best window, then a centroid of the ball's colour
likelihood (``molt_refine.refine_centre``). A colour centroid is biased wherever the ball's
colours are not spread evenly over its disc: towards a dark ball's shadow, away from its
highlight, towards the baize-coloured part of a green ball. The silhouette is not: along rays
from the centre, the ball's edge is where the image changes fastest in any channel, and a
circle fitted to those edge points is the disc (the detector's sub-pixel centring,
``molt_core.detect_refine.refine_centres``, here as one compiled pass per ball).

Per frame (``report_fits``), every ball seen this frame is fitted, starting from the tracker's
centre (two passes of narrowing windows) or, when it was fitted last frame, from that fit moved
as the tracker's centre moved (one narrow pass), every other ball's disc kept out of it (hard
bodies). A moving ball reports its fit, unless it is blurred into a streak (whose outline is no
circle): when the motion says it should be but the frames are noise-free (``sharp_rms`` > 0, the
caller's measure) and its silhouette is a sharp circle all round (``edge_rms`` within
``sharp_rms`` radii: a short exposure froze it), the fit stands there too. A fit moved from last
frame's covers a narrow window only (a fit's result leans to its start); on noise-free frames,
when that start is over ``CHAIN_GAP`` radii from the tracker's centre, the wide pass first. A still (locked) ball reports the mean of its fits since the lock formed, over its
first ``lock_frames`` fits, then that mean stays put (no jitter); a fit far from the mean starts
it again (the ball was still creeping). On noise-free frames (``sharp_rms`` > 0) a fit is exact,
so the first ``LOCK_SKIP`` fits of a lock are reported but left out of its mean: the lock forms
while the ball creeps its last tenths of a pixel. A lock made at the reset keeps the caller's centre (the
detector's fit on a median of still frames, better than one frame's fit where balls touch).
Where a fit fails the tracker's own centre stands. Only the reports change: the searches keep
the tracker's centres.

Private to the tracker (``molt_cores.ShippedCore`` calls ``report_fits``).
"""
import math

import numpy as np
from numba import njit

from molt_core.molt_layout import (BODY, F_DX, F_DY, F_LN, F_LX, F_LY, F_MX, F_MY, F_OX, F_OY, F_VX, F_VY, I_LOCKED,
                                   I_STATE, ON_TABLE, O_FOUND, O_X, O_Y)

SIL_STEP_PX = 0.25     # sampling step along a ray
SIL_SIGMA_PX = 0.8     # Gaussian smoothing along a ray before differentiating
EDGE_MIN = 3.0         # grey levels per px: a weaker change along a ray is no edge (a flat patch)
STREAK_MAX = 1.0       # radii of streak over the exposure beyond which a moving ball is not fitted

# the per-ball state ``report_fits`` keeps between frames: (n_balls, NS) float64
S_OK, S_X, S_Y, S_KX, S_KY, S_SX, S_SY, S_N, S_LN, S_R, S_SK = range(11)
NS = 11
CHAIN_GAP = 0.15  # radii: on noise-free frames, a fit started this far from the tracker's centre takes the wide pass
LOCK_SKIP = 1   # on noise-free frames, fits a new lock leaves out of its mean (the ball still creeping in)


def silhouette_taps(step_px: float = SIL_STEP_PX) -> np.ndarray:
    """(T,) float64 Gaussian taps along a ray sampled every ``step_px``, as OpenCV's
    GaussianBlur builds them for float32 images at sigma = SIL_SIGMA_PX / step_px samples
    (27 taps at the default 0.25 px step, sum 1)."""
    if not (0.01 <= step_px <= 2.0):
        raise ValueError(f"silhouette_taps: step_px={step_px!r} must be in [0.01, 2] px")
    sigma = SIL_SIGMA_PX / step_px
    n = int(round(sigma * 8.0 + 1.0)) | 1
    t = np.arange(n) - (n - 1) / 2.0
    g = np.exp(-t * t / (2.0 * sigma * sigma))
    return g / g.sum()


def new_state(xy: np.ndarray, radius_px: np.ndarray, diameter_mm: np.ndarray, lock_ln: np.ndarray,
              reset_weight: float, lock_frames: int) -> np.ndarray:
    """The fit state at the reset of balls locked at the caller's centres xy (n, 2) px, with
    the caller's radii (n,) px, diameters (n,) mm and lock counts lock_ln (n,). Each ball's
    silhouette is looked for at the median of the caller's radii per mm times its diameter
    (one ball's radius may be off where its neighbours hid its edge). Each lock's report
    starts as the caller's centre counted as ``reset_weight`` fits (a negative weight: the
    caller's centre stands, never refitted)."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    radius_px = np.asarray(radius_px, np.float64)
    diameter_mm = np.asarray(diameter_mm, np.float64)
    st = np.zeros((len(xy), NS))
    st[:, S_R] = np.median(radius_px / diameter_mm) * diameter_mm if len(xy) else 0.0
    st[:, S_LN] = lock_ln
    if reset_weight < 0.0:
        st[:, S_N] = float(lock_frames)
    else:
        st[:, S_N] = reset_weight
        st[:, S_SX] = reset_weight * xy[:, 0]
        st[:, S_SY] = reset_weight * xy[:, 1]
    return st


@njit(cache=True, nogil=True)
def _reflect101(i, n):
    if n == 1:
        return 0
    while i < 0 or i >= n:
        if i < 0:
            i = -i
        if i >= n:
            i = 2 * n - 2 - i
    return i


@njit(cache=True, nogil=True)
def _bilinear3(frame, x, y, dst, j):
    """dst[j, 0:3] <- frame[y, x, :] interpolated bilinearly, coordinates clamped to the frame
    (as OpenCV's remap with BORDER_REPLICATE)."""
    h = frame.shape[0]
    w = frame.shape[1]
    x = min(max(x, 0.0), w - 1.0)
    y = min(max(y, 0.0), h - 1.0)
    x0 = int(math.floor(x))
    y0 = int(math.floor(y))
    x1 = min(x0 + 1, w - 1)
    y1 = min(y0 + 1, h - 1)
    fx = x - x0
    fy = y - y0
    w00 = (1.0 - fx) * (1.0 - fy)
    w01 = fx * (1.0 - fy)
    w10 = (1.0 - fx) * fy
    w11 = fx * fy
    for c in range(3):
        dst[j, c] = (frame[y0, x0, c] * w00 + frame[y0, x1, c] * w01) + (frame[y1, x0, c] * w10 + frame[y1, x1, c] * w11)


@njit(cache=True, nogil=True)
def _median_of(vals, mask, tmp):
    """Median of vals[mask] (0 when none), tmp a scratch array as long as vals."""
    n = 0
    for i in range(vals.shape[0]):
        if mask[i]:
            tmp[n] = vals[i]
            n += 1
    if n == 0:
        return 0.0
    t = tmp[:n]
    t.sort()
    return 0.5 * (t[(n - 1) // 2] + t[n // 2])


@njit(cache=True, nogil=True)
def fit_circle(px, py, valid, cx0, cy0, r0, min_points, res):
    """Robust algebraic (Kasa) circle fit of one ball's edge points, as
    ``detect_refine.fit_circles`` with ``init=(cx0, cy0, r0)`` and 4 iterations.

    px, py (A,) float64; valid (A,) bool. res (4,) <- cx, cy, r, ok (1.0 or 0.0)."""
    a_n = px.shape[0]
    res0 = np.empty(a_n)
    dev = np.empty(a_n)
    absr = np.empty(a_n)
    tmp = np.empty(a_n)
    keep = np.empty(a_n, np.bool_)
    for i in range(a_n):
        res0[i] = math.hypot(px[i] - cx0, py[i] - cy0) - r0
    med = _median_of(res0, valid, tmp)
    for i in range(a_n):
        dev[i] = abs(res0[i] - med)
    lim0 = max(1.0, 3.0 * 1.4826 * _median_of(dev, valid, tmp))
    for i in range(a_n):
        keep[i] = valid[i] and dev[i] <= lim0
    cx = 0.0
    cy = 0.0
    r = 0.0
    ok = False
    for _ in range(4):
        n = 0
        xm = 0.0
        ym = 0.0
        for i in range(a_n):
            if keep[i]:
                n += 1
                xm += px[i]
                ym += py[i]
        ok = n >= min_points
        nn = max(n, 1)
        xm /= nn
        ym /= nn
        suu = suv = su = svv = sv = sub = svb = sb = 0.0
        for i in range(a_n):
            if keep[i]:
                u = px[i] - xm
                v = py[i] - ym
                b = u * u + v * v
                suu += u * u
                suv += u * v
                su += u
                svv += v * v
                sv += v
                sub += u * b
                svb += v * b
                sb += b
        # [suu suv su; suv svv sv; su sv n] [D E F]' = [sub svb sb]' by Cramer's rule
        fn = float(n)
        det = suu * (svv * fn - sv * sv) - suv * (suv * fn - sv * su) + su * (suv * sv - svv * su)
        if abs(det) > 1e-9:
            d_ = (sub * (svv * fn - sv * sv) - suv * (svb * fn - sv * sb) + su * (svb * sv - svv * sb)) / det
            e_ = (suu * (svb * fn - sb * sv) - sub * (suv * fn - sv * su) + su * (suv * sb - svb * su)) / det
            f_ = (suu * (svv * sb - sv * svb) - suv * (suv * sb - svb * su) + sub * (suv * sv - svv * su)) / det
        else:
            ok = False
            d_ = 0.0
            e_ = 0.0
            f_ = 0.0
        cx = xm + d_ / 2.0
        cy = ym + e_ / 2.0
        r2 = f_ + (d_ * d_ + e_ * e_) / 4.0
        if not (r2 > 0.0):
            ok = False
        r = math.sqrt(max(r2, 0.0))
        for i in range(a_n):
            absr[i] = abs(math.hypot(px[i] - cx, py[i] - cy) - r)
        lim = max(0.5, 2.5 * 1.4826 * _median_of(absr, keep, tmp))
        for i in range(a_n):
            keep[i] = valid[i] and absr[i] <= lim and dev[i] <= lim0
    n = 0
    for i in range(a_n):
        if keep[i]:
            n += 1
    res[0] = cx
    res[1] = cy
    res[2] = r
    res[3] = 1.0 if (ok and n >= min_points) else 0.0


@njit(cache=True, nogil=True)
def edge_points(frame, cx, cy, radius, half, rays, step, taps, others, pxs, pys, valid):
    """The silhouette along ``rays`` rays from (cx, cy), as ``detect_refine._refine_pass``:
    each ray sampled every ``step`` px (bilinear) from (1 - half) to (1 + half) * radius,
    smoothed along the ray with ``taps`` (ends reflected), differentiated; the edge is the
    largest change of any channel, placed to a fraction of a step by a parabola. Writes pxs,
    pys (rays,) the edge points and valid (rays,) those not at a window end, at least 0.3 of
    the median strength and EDGE_MIN, and not inside another ball: others (K, 3) x, y, radius px of the
    balls around (a touching ball's far edge is not this ball's). Returns False when the
    window holds too few samples."""
    lo = (1.0 - half) * radius
    hi = (1.0 + half) * radius
    ns = int(math.ceil((hi + 0.5 * step - lo) / step))
    nt = taps.shape[0]
    kh = nt // 2
    nd = ns - 1
    if nd < 3:
        return False
    samp = np.empty((ns + 2 * kh, 3))
    der = np.empty(nd)
    strength = np.empty(rays)
    tmp = np.empty(rays)
    kidx = np.empty(rays, np.int64)
    for a in range(rays):
        ang = a * 2.0 * math.pi / rays
        ex = math.cos(ang)
        ey = math.sin(ang)
        for j in range(ns):
            s = lo + j * step
            _bilinear3(frame, cx + s * ex, cy + s * ey, samp, kh + j)
        for j in range(kh):   # reflected about the ends (OpenCV's BORDER_REFLECT_101)
            q = _reflect101(j - kh, ns)
            q2 = _reflect101(ns + j, ns)
            for c in range(3):
                samp[j, c] = samp[kh + q, c]
                samp[kh + ns + j, c] = samp[kh + q2, c]
        prev0 = prev1 = prev2 = 0.0
        best = -1.0
        kb = 0
        for j in range(ns):
            s0 = s1 = s2 = 0.0
            for t in range(nt):
                g = taps[t]
                s0 += g * samp[j + t, 0]
                s1 += g * samp[j + t, 1]
                s2 += g * samp[j + t, 2]
            if j > 0:
                d = max(abs(s0 - prev0), max(abs(s1 - prev1), abs(s2 - prev2))) / step
                der[j - 1] = d
                if d > best:
                    best = d
                    kb = j - 1
            prev0 = s0
            prev1 = s1
            prev2 = s2
        kk = min(max(kb, 1), nd - 2)
        y0 = der[kk]
        ym = der[kk - 1]
        yp = der[kk + 1]
        den = ym - 2.0 * y0 + yp
        frac = 0.5 * (ym - yp) / den if abs(den) > 1e-9 else 0.0
        frac = min(max(frac, -0.5), 0.5)
        dist = lo + (kk + 0.5) * step + frac * step
        strength[a] = best
        kidx[a] = kb
        pxs[a] = cx + dist * ex
        pys[a] = cy + dist * ey
    allv = np.ones(rays, np.bool_)
    smed = _median_of(strength, allv, tmp)
    for a in range(rays):
        ok = kidx[a] > 0 and kidx[a] < nd - 1 and strength[a] >= max(0.3 * smed, EDGE_MIN)
        for o in range(others.shape[0]):
            if ok and (pxs[a] - others[o, 0]) ** 2 + (pys[a] - others[o, 1]) ** 2 < others[o, 2] ** 2:
                ok = False
        valid[a] = ok
    return True


@njit(cache=True, nogil=True)
def edge_rms(frame, cx, cy, radius, half, rays, step, taps, others):
    """Root mean square distance from the circle (cx, cy, radius) px of the valid
    ``edge_points`` about it (window ``half``, others (K, 3) kept out): a sharp ball on a
    noise-free frame about 0.01 radii, a streak (its ends are ramps) several hundredths; -1
    when under half the rays give an edge."""
    pxs = np.empty(rays)
    pys = np.empty(rays)
    valid = np.zeros(rays, np.bool_)
    if not edge_points(frame, cx, cy, radius, half, rays, step, taps, others, pxs, pys, valid):
        return -1.0
    n = 0
    s2 = 0.0
    for a in range(rays):
        if valid[a]:
            d = math.hypot(pxs[a] - cx, pys[a] - cy) - radius
            s2 += d * d
            n += 1
    if 2 * n < rays:
        return -1.0
    return math.sqrt(s2 / n)


@njit(cache=True, nogil=True)
def silhouette_pass(frame, cx, cy, radius, half, rays, step, taps, others, res):
    """One pass of ``detect_refine._refine_pass`` for one ball: res (4,) <- x, y, r, ok. The
    fit fails with too few consistent edge points, a radius more than 12 % off, a centre more
    than half a radius away or inside BODY (r + r_o) of another ball (others (K, 3) x, y,
    r_o); x, y, r are then cx, cy, radius."""
    pxs = np.empty(rays)
    pys = np.empty(rays)
    valid = np.zeros(rays, np.bool_)
    res[3] = 0.0
    if edge_points(frame, cx, cy, radius, half, rays, step, taps, others, pxs, pys, valid):
        fit_circle(pxs, pys, valid, cx, cy, radius, max(10, rays // 4), res)
        if res[3] > 0.5 and (abs(res[2] - radius) > 0.12 * radius or math.hypot(res[0] - cx, res[1] - cy) > 0.5 * radius):
            res[3] = 0.0
        for o in range(others.shape[0]):
            if res[3] > 0.5 and math.hypot(res[0] - others[o, 0], res[1] - others[o, 1]) < BODY * (radius + others[o, 2]):
                res[3] = 0.0
    if res[3] < 0.5:
        res[0] = cx
        res[1] = cy
        res[2] = radius


@njit(cache=True, nogil=True)
def fit_silhouettes(frame, xy, radii, halves, first, rays, step, taps, others, out):
    """Sub-pixel centres of balls from their silhouettes (``detect_refine.refine_centres``).

    frame (H, W, 3) uint8; xy (M, 2) float64 approximate centres (px); radii (M,) expected px;
    halves (P,) float64 window half-widths (fractions of the radius), one per pass; first (M,)
    int64 the pass each ball starts at (each pass starts from the last one's centre); rays:
    rays per ball; step: px between samples along a ray; taps: ``silhouette_taps(step)``;
    others (K, 3) x, y, radius px of balls to keep clear of (see ``silhouette_pass``).
    out (M, 4) <- x, y, r, ok (1.0 when the first pass run fitted; x, y, r are the last
    successful pass's, else the input centre and radius).
    """
    res = np.zeros(4)
    for m in range(xy.shape[0]):
        x = xy[m, 0]
        y = xy[m, 1]
        r = radii[m]
        ok0 = 0.0
        k0 = max(first[m], 0)
        for k in range(k0, halves.shape[0]):
            silhouette_pass(frame, x, y, radii[m], halves[k], rays, step, taps, others, res)
            if res[3] > 0.5:
                x = res[0]
                y = res[1]
                r = res[2]
            if k == k0:
                ok0 = res[3]
        out[m, 0] = x
        out[m, 1] = y
        out[m, 2] = r
        out[m, 3] = ok0


@njit(cache=True, nogil=True)
def report_fits(frame, ball_f, ball_i, out, st, halves, rays, step, taps, lock_frames, lock_tol, exposure, locks,
                sharp_rms):
    """One frame's reports from the silhouettes (see the module doc), after the frame kernel.

    ball_f, ball_i, out: the shipped kernel's arrays (molt_layout); the reported centre
    (out O_X/O_Y, ball_f F_OX/F_OY) and a lock's reported centre (F_LX/F_LY, F_DX/F_DY) are
    rewritten. st (n_balls, NS) the fit state (``new_state``); halves, rays, step, taps as
    ``fit_silhouettes``; lock_frames: fits a lock's report averages before it stays put;
    lock_tol: px, a fit further than this from the lock's mean starts the mean again (the ball
    is still creeping, though the lock's colour measure has settled). Returns the number of
    balls fitted. exposure: the share of the frame interval the shutter is open; a ball whose
    streak over it (its speed times ``exposure``) exceeds STREAK_MAX radii is not fitted (a
    streak's outline is no circle: the tracker's streak centre stands), unless sharp_rms > 0
    (the frames are free of noise) and its fit's ``edge_rms`` is within sharp_rms of its radius
    (the shutter froze it: the fit stands); sharp_rms > 0 also leaves the first LOCK_SKIP fits of
    a lock out of its mean. locks: whether still balls are locked
    (``still_lock``); without, every ball reports its fit.
    """
    nb = ball_f.shape[0]
    one = np.zeros((1, 2))
    r1 = np.zeros(1)
    f1 = np.zeros(1, np.int64)
    res = np.zeros((1, 4))
    last = halves.shape[0] - 1
    fitted = 0
    others = np.zeros((nb, 3))
    for b in range(nb):
        had = st[b, S_OK] > 0.5
        st[b, S_OK] = 0.0
        if ball_i[b, I_STATE] != ON_TABLE or out[b, O_FOUND] < 0.5:
            continue
        locked = locks and ball_i[b, I_LOCKED] == 1
        streaked = not locked and math.hypot(ball_f[b, F_VX], ball_f[b, F_VY]) * exposure > STREAK_MAX * st[b, S_R]
        if streaked and not (sharp_rms > 0.0):
            continue
        ln = ball_f[b, F_LN]
        if locked:
            if ln < st[b, S_LN]:
                # a new lock (its count started again): its report averages afresh
                st[b, S_N] = 0.0
                st[b, S_SX] = 0.0
                st[b, S_SY] = 0.0
                st[b, S_SK] = 0.0
            st[b, S_LN] = ln
            if st[b, S_N] >= lock_frames:
                continue
            kx = ball_f[b, F_MX]   # a lock reports another centre than it measured
            ky = ball_f[b, F_MY]
        else:
            if not streaked:   # a streaked ball's state changes only if its fit stands
                st[b, S_N] = 0.0
                st[b, S_SX] = 0.0
                st[b, S_SY] = 0.0
                st[b, S_LN] = 0.0
                st[b, S_SK] = 0.0
            kx = out[b, O_X]
            ky = out[b, O_Y]
        if had and not streaked:
            one[0, 0] = st[b, S_X] + kx - st[b, S_KX]
            one[0, 1] = st[b, S_Y] + ky - st[b, S_KY]
            f1[0] = last
            if sharp_rms > 0.0 and math.hypot(one[0, 0] - kx, one[0, 1] - ky) > CHAIN_GAP * st[b, S_R]:
                f1[0] = 0   # noise-free, and last frame's correction of the tracker too big to carry
        else:
            # from the tracker's centre a wider pass first (a colour centroid can sit half a
            # radius off a dark ball, too far for the narrow window)
            one[0, 0] = kx
            one[0, 1] = ky
            f1[0] = 0
        r1[0] = st[b, S_R]
        # the other balls within reach of this one's windows
        reach = (2.0 + halves[0]) * st[b, S_R] + 2.0
        k = 0
        for o in range(nb):
            if o != b and ball_i[o, I_STATE] == ON_TABLE and \
                    (out[o, O_X] - one[0, 0]) ** 2 + (out[o, O_Y] - one[0, 1]) ** 2 < reach * reach:
                others[k, 0] = out[o, O_X]
                others[k, 1] = out[o, O_Y]
                others[k, 2] = st[o, S_R]
                k += 1
        fit_silhouettes(frame, one, r1, halves, f1, rays, step, taps, others[:k], res)
        if res[0, 3] < 0.5:
            continue
        if streaked:
            rms = edge_rms(frame, res[0, 0], res[0, 1], res[0, 2], halves[last], rays, step, taps, others[:k])
            if rms < 0.0 or rms > sharp_rms * st[b, S_R]:
                continue
            st[b, S_N] = 0.0
            st[b, S_SX] = 0.0
            st[b, S_SY] = 0.0
            st[b, S_LN] = 0.0
        fitted += 1
        st[b, S_OK] = 1.0
        st[b, S_X] = res[0, 0]
        st[b, S_Y] = res[0, 1]
        st[b, S_KX] = kx
        st[b, S_KY] = ky
        rx = res[0, 0]
        ry = res[0, 1]
        if locked:
            if st[b, S_N] > 0.0 and math.hypot(rx - st[b, S_SX] / st[b, S_N], ry - st[b, S_SY] / st[b, S_N]) > lock_tol:
                st[b, S_N] = 0.0
                st[b, S_SX] = 0.0
                st[b, S_SY] = 0.0
                st[b, S_SK] = 0.0
            if sharp_rms > 0.0 and st[b, S_SK] < LOCK_SKIP:
                # noise-free: an exact fit of a ball still creeping in, reported but not averaged
                st[b, S_SK] += 1.0
            else:
                st[b, S_SX] += rx
                st[b, S_SY] += ry
                st[b, S_N] += 1.0
                rx = st[b, S_SX] / st[b, S_N]
                ry = st[b, S_SY] / st[b, S_N]
            ball_f[b, F_DX] = rx - ball_f[b, F_MX]
            ball_f[b, F_DY] = ry - ball_f[b, F_MY]
            ball_f[b, F_LX] = rx
            ball_f[b, F_LY] = ry
        ball_f[b, F_OX] = rx
        ball_f[b, F_OY] = ry
        out[b, O_X] = rx
        out[b, O_Y] = ry
    return fitted
