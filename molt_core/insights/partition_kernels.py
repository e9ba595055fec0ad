"""Numba kernels of the segmentation: every segment's quadratic-fit cost by running sums, the
optimal partition's dynamic programme, and the still/moving test's quadratic gain per segment.

Private to ``molt_core.insights.smooth`` (``partition``) and ``molt_core.insights.ball_motion`` (the still/moving
test); ``tests/molt_core/insights/test_smooth_kernels.py`` compares them with their NumPy references
(``molt_core.insights.smooth.segment_costs``, ``molt_core.insights.segments.quad_chi``).
"""
import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _segment_costs(t: np.ndarray, y: np.ndarray, w: np.ndarray, max_len: int, ridge: float,
                   cost: np.ndarray) -> None:  # pragma: no cover
    """cost (n, L): ``molt_core.insights.smooth.segment_costs`` (its NumPy form is the reference), by
    running sums over each segment end: O(n L d)."""
    n = t.shape[0]
    L = cost.shape[1]
    d = y.shape[1]
    raw = np.empty(5)
    rawb = np.empty((3, d))
    for j in range(n):
        raw[:] = 0.0
        rawb[:, :] = 0.0
        yy2 = 0.0
        for l in range(L):
            k = j - l
            if k < 0:
                cost[j, l] = np.inf
                continue
            u = t[k] - t[j]
            wk = w[k]
            up = wk
            for p in range(5):
                raw[p] += up
                if p < 3:
                    for c in range(d):
                        rawb[p, c] += up * (y[k, c] - y[j, c])
                up *= u
            for c in range(d):
                e = y[k, c] - y[j, c]
                yy2 += wk * e * e
            if l < 2:
                cost[j, l] = 0.0
                continue
            s = max(t[j] - t[k], 1.0)
            if l == 2:
                su, suu = raw[1], raw[2]
                det = max(raw[0] * suu - su * su, 1e-12)
                acc = 0.0
                for c in range(d):
                    sy, suy = rawb[0, c], rawb[1, c]
                    k0 = (suu * sy - su * suy) / det
                    k1 = (raw[0] * suy - su * sy) / det
                    acc += k0 * sy + k1 * suy
                cost[j, l] = max(yy2 - acc, 0.0)
                continue
            inv = 1.0 / s
            i2 = inv * inv
            i3 = i2 * inv
            i4 = i2 * i2
            # the scaled normal equations (a symmetric positive 3 x 3, ridge on the quadratic),
            # solved by Cholesky; rss = yy2 - theta . rhs
            g00 = raw[0] * (1.0 + 1e-10) + 1e-12
            g10 = raw[1] * inv
            g20 = raw[2] * i2
            g11 = raw[2] * i2 * (1.0 + 1e-10) + 1e-12
            g21 = raw[3] * i3
            g22 = raw[4] * i4 * (1.0 + 1e-10) + 1e-12 + ridge * i4
            l00 = np.sqrt(g00)
            l10 = g10 / l00
            l20 = g20 / l00
            l11 = np.sqrt(max(g11 - l10 * l10, 1e-300))
            l21 = (g21 - l20 * l10) / l11
            l22 = np.sqrt(max(g22 - l20 * l20 - l21 * l21, 1e-300))
            acc = 0.0
            for c in range(d):
                # theta . rhs = |L^-1 rhs|^2
                z0 = rawb[0, c] / l00
                z1 = (rawb[1, c] * inv - l10 * z0) / l11
                z2 = (rawb[2, c] * i2 - l20 * z0 - l21 * z1) / l22
                acc += z0 * z0 + z1 * z1 + z2 * z2
            cost[j, l] = max(yy2 - acc, 0.0)


@njit(cache=True, nogil=True)
def _partition(cost: np.ndarray, scale: float, penalty: float, back: np.ndarray) -> None:  # pragma: no cover
    """The optimal partition's back pointers (n + 1,) from segment costs (n, L) times scale."""
    n, L = cost.shape
    best = np.full(n + 1, np.inf)
    best[0] = 0.0
    for e in range(n):
        top = min(L, e + 1)
        bk = np.inf
        arg = 0
        for l in range(top):
            c = best[e - l] + cost[e, l] * scale + penalty
            if c < bk:
                bk = c
                arg = l
        best[e + 1] = bk
        back[e + 1] = e - arg


@njit(cache=True, nogil=True)
def _quad_gains(t: np.ndarray, y: np.ndarray, w: np.ndarray, starts: np.ndarray, ends: np.ndarray,
                out: np.ndarray) -> None:  # pragma: no cover
    """out[s]: weighted RSS of a constant minus that of a quadratic over samples
    starts[s]..ends[s] - 1 (``molt_core.insights.segments.quad_chi`` times sigma^2, its reference);
    0 with fewer than three samples or three positive weights, NaN where the quadratic's normal
    equations are singular (the caller then takes the reference)."""
    d = y.shape[1]
    mean_y = np.empty(d)
    b = np.empty((3, d))
    for s in range(starts.shape[0]):
        i0, i1 = starts[s], ends[s]
        m = i1 - i0
        npos = 0
        sw = 0.0
        st = 0.0
        for i in range(i0, i1):
            st += t[i]
            if w[i] > 0:
                npos += 1
            sw += w[i]
        if m < 3 or npos < 3:
            out[s] = 0.0
            continue
        tm = st / m
        span = 1.0
        for i in range(i0, i1):
            span = max(span, abs(t[i] - tm))
        mean_y[:] = 0.0
        for i in range(i0, i1):
            for c in range(d):
                mean_y[c] += w[i] * y[i, c]
        for c in range(d):
            mean_y[c] /= max(sw, 1e-12)
        g = np.zeros(5)
        b[:, :] = 0.0
        for i in range(i0, i1):
            x = (t[i] - tm) / span
            xp = w[i]
            for k in range(5):
                g[k] += xp
                if k < 3:
                    for c in range(d):
                        b[k, c] += xp * (y[i, c] - mean_y[c])
                xp *= x
        l00 = np.sqrt(g[0])
        l10 = g[1] / l00
        l20 = g[2] / l00
        r11 = g[2] - l10 * l10
        if not r11 > 1e-12 * g[0]:
            out[s] = np.nan
            continue
        l11 = np.sqrt(r11)
        l21 = (g[3] - l20 * l10) / l11
        r22 = g[4] - l20 * l20 - l21 * l21
        if not r22 > 1e-12 * g[0]:
            out[s] = np.nan
            continue
        l22 = np.sqrt(r22)
        acc = 0.0
        for c in range(d):
            z0 = b[0, c] / l00
            z1 = (b[1, c] - l10 * z0) / l11
            z2 = (b[2, c] - l20 * z0 - l21 * z1) / l22
            acc += z0 * z0 + z1 * z1 + z2 * z2
        out[s] = acc
