"""The silhouette kernels of shipped MOLT's circle fit (``fit.py``): along rays from a centre
the ball's edge is where the image changes fastest in any channel, and a circle fitted to those
edge points is the disc (the detector's sub-pixel centring, ``molt_core.detect.refine``, here
compiled, one ball at a time, other balls' discs kept out).

Private to the tracker; ``fit.py`` re-exports these names.
"""
import math

import numpy as np
from numba import njit

from molt_core.tracker.layout import BODY

SIL_STEP_PX = 0.25     # sampling step along a ray
SIL_SIGMA_PX = 0.8     # Gaussian smoothing along a ray before differentiating
EDGE_MIN = 3.0         # grey levels per px: a weaker change along a ray is no edge (a flat patch)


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
def median_of(vals, mask, tmp):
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
    med = median_of(res0, valid, tmp)
    for i in range(a_n):
        dev[i] = abs(res0[i] - med)
    lim0 = max(1.0, 3.0 * 1.4826 * median_of(dev, valid, tmp))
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
        lim = max(0.5, 2.5 * 1.4826 * median_of(absr, keep, tmp))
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
def ray_samples(frame, cx, cy, ex, ey, lo, step, ns, kh, samp):
    """samp (ns + 2 kh, 3) <- the frame's bilinear samples along the ray from (cx, cy) in
    direction (ex, ey), every ``step`` px from ``lo`` px (ns of them, at rows kh..kh + ns - 1),
    with kh reflected about each end (OpenCV's BORDER_REFLECT_101) for a smoothing kernel.
    Shared by ``edge_points`` and ``streak.py``."""
    for j in range(ns):
        s = lo + j * step
        _bilinear3(frame, cx + s * ex, cy + s * ey, samp, kh + j)
    for j in range(kh):
        q = _reflect101(j - kh, ns)
        q2 = _reflect101(ns + j, ns)
        for c in range(3):
            samp[j, c] = samp[kh + q, c]
            samp[kh + ns + j, c] = samp[kh + q2, c]


@njit(cache=True, nogil=True)
def keep_edges(strength, inner, pxs, pys, others, tmp, valid):
    """valid[a] <- the edge point (pxs[a], pys[a]) of ray a counts: not at its window's ends
    (``inner``), at least 0.3 of the median ``strength`` and EDGE_MIN, and not inside another
    ball (others (K, 3) x, y, radius px: a touching ball's far edge is not this ball's). tmp is
    a scratch array as long as strength. Shared by ``edge_points`` and ``streak.py``."""
    rays = strength.shape[0]
    smed = median_of(strength, np.ones(rays, np.bool_), tmp)
    for a in range(rays):
        ok = inner[a] and strength[a] >= max(0.3 * smed, EDGE_MIN)
        for o in range(others.shape[0]):
            if ok and (pxs[a] - others[o, 0]) ** 2 + (pys[a] - others[o, 1]) ** 2 < others[o, 2] ** 2:
                ok = False
        valid[a] = ok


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
    inner = np.empty(rays, np.bool_)
    for a in range(rays):
        ang = a * 2.0 * math.pi / rays
        ex = math.cos(ang)
        ey = math.sin(ang)
        ray_samples(frame, cx, cy, ex, ey, lo, step, ns, kh, samp)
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
        inner[a] = kb > 0 and kb < nd - 1
        pxs[a] = cx + dist * ex
        pys[a] = cy + dist * ey
    keep_edges(strength, inner, pxs, pys, others, tmp, valid)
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
