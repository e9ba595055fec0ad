"""Numba kernels of the piecewise motion fits: one chain fit from per-piece sums, the boundary
time search that repeats it over a grid, and the two-sided boundary profile scan.

Private to ``molt_core.insights.smooth``: ``fit_piecewise`` and ``search_boundary_time`` validate, allocate
and call these; ``tests/molt_core/insights/test_smooth_kernels.py`` compares them with the NumPy references
(``molt_core.insights.smooth_reference``: the dense null-space least-squares solve, the batched scan).

The fit is the equality-constrained least squares of ``fit_piecewise``: every piece's normal
equations come from its weighted moments (O(samples)), still pieces and pieces of fewer than four
samples drop their fixed coefficients, and the continuity constraints join neighbours through
Lagrange multipliers. Unknowns are ordered piece by piece with each boundary's multipliers
between its two pieces, so the KKT matrix is banded (half-bandwidth at most 8): the banded LU
with partial pivoting costs O(pieces), not O(pieces^3) as the SVD of the dense form did. A
singular or non-finite system (pieces left without samples, dependent constraints) reports
failure and the caller falls back to the dense reference, which returns the minimum-norm answer.
"""
import numpy as np
from numba import njit

STILL = 0
FREE = 0
C1 = 2
BAND = 9          # > the widest reach of a nonzero from the diagonal (3 + 2 + 3 unknowns)
PIVOT_TOL = 1e-11


@njit(cache=True, nogil=True)
def _mids(t: np.ndarray, piece: np.ndarray, taus: np.ndarray, n_pieces: int) -> np.ndarray:  # pragma: no cover
    counts = np.zeros(n_pieces)
    sums = np.zeros(n_pieces)
    for i in range(t.shape[0]):
        counts[piece[i]] += 1.0
        sums[piece[i]] += t[i]
    mids = np.empty(n_pieces)
    for p in range(n_pieces):
        if counts[p] > 0:
            mids[p] = sums[p] / counts[p]
        else:
            lo = t[0] if p == 0 else taus[p - 1]
            hi = t[t.shape[0] - 1] if p == n_pieces - 1 else taus[p]
            mids[p] = 0.5 * (lo + hi)
    return mids


@njit(cache=True, nogil=True)
def _pieces(t: np.ndarray, taus: np.ndarray) -> np.ndarray:  # pragma: no cover
    """searchsorted(taus, t, side="right") for increasing t."""
    piece = np.empty(t.shape[0], np.int64)
    p = 0
    for i in range(t.shape[0]):
        while p < taus.shape[0] and taus[p] <= t[i]:
            p += 1
        piece[i] = p
    return piece


@njit(cache=True, nogil=True)
def _banded_solve(a: np.ndarray, rhs: np.ndarray) -> bool:  # pragma: no cover
    """Solve a x = rhs in place (rhs (N, d) becomes x) for a banded a (nonzeros within BAND of the
    diagonal) by LU with partial pivoting inside the band. False when a pivot is ~0."""
    n = a.shape[0]
    d = rhs.shape[1]
    scale = 0.0
    for i in range(n):
        for j in range(max(0, i - BAND), min(n, i + BAND + 1)):
            scale = max(scale, abs(a[i, j]))
    if scale == 0.0:
        return False
    for k in range(n):
        last = min(n, k + BAND + 1)
        piv = k
        best = abs(a[k, k])
        for i in range(k + 1, last):
            if abs(a[i, k]) > best:
                best = abs(a[i, k])
                piv = i
        if not best > PIVOT_TOL * scale:
            return False
        wide = min(n, k + 2 * BAND + 2)
        if piv != k:
            for j in range(k, wide):
                tmp = a[k, j]
                a[k, j] = a[piv, j]
                a[piv, j] = tmp
            for c in range(d):
                tmp = rhs[k, c]
                rhs[k, c] = rhs[piv, c]
                rhs[piv, c] = tmp
        inv = 1.0 / a[k, k]
        for i in range(k + 1, last):
            f = a[i, k] * inv
            if f == 0.0:
                continue
            a[i, k] = 0.0
            for j in range(k + 1, wide):
                a[i, j] -= f * a[k, j]
            for c in range(d):
                rhs[i, c] -= f * rhs[k, c]
    for k in range(n - 1, -1, -1):
        wide = min(n, k + 2 * BAND + 2)
        for c in range(d):
            s = rhs[k, c]
            for j in range(k + 1, wide):
                s -= a[k, j] * rhs[j, c]
            rhs[k, c] = s / a[k, k]
            if not np.isfinite(rhs[k, c]):
                return False
    return True


@njit(cache=True, nogil=True)
def _fit_chain(t: np.ndarray, y: np.ndarray, w: np.ndarray, kinds: np.ndarray, taus: np.ndarray,
               conts: np.ndarray, ridge: float, mids: np.ndarray, coef: np.ndarray) -> bool:  # pragma: no cover
    """Fill mids (P,) and coef (P, 3, d) with the constrained fit; False if the system is singular."""
    n_pieces = kinds.shape[0]
    d = y.shape[1]
    piece = _pieces(t, taus)
    mids[:] = _mids(t, piece, taus, n_pieces)
    # per-piece weighted moments about the piece's mid: sum w u^k (k < 5), sum w u^k y (k < 3)
    mom = np.zeros((n_pieces, 5))
    mty = np.zeros((n_pieces, 3, d))
    counts = np.zeros(n_pieces, np.int64)
    span = np.ones(n_pieces)
    for i in range(t.shape[0]):
        p = piece[i]
        u = t[i] - mids[p]
        counts[p] += 1
        span[p] = max(span[p], abs(u))
        wi = max(w[i], 0.0)
        uk = wi
        for k in range(5):
            mom[p, k] += uk
            if k < 3:
                for c in range(d):
                    mty[p, k, c] += uk * y[i, c]
            uk *= u
    # free coefficients per piece: still -> c; fewer than four samples -> c, v; else c, v, q
    nfree = np.empty(n_pieces, np.int64)
    for p in range(n_pieces):
        nfree[p] = 1 if kinds[p] == STILL else (2 if counts[p] < 4 else 3)
    ncons = np.zeros(n_pieces, np.int64)
    for b in range(n_pieces - 1):
        ncons[b] = 0 if conts[b] == FREE else (2 if conts[b] == C1 else 1)
    start = np.empty(n_pieces, np.int64)
    pos = 0
    for p in range(n_pieces):
        start[p] = pos
        pos += nfree[p] + ncons[p]
    size = pos
    a = np.zeros((size, size))
    rhs = np.zeros((size, d))
    for p in range(n_pieces):
        s0 = start[p]
        sc = span[p]
        for j in range(nfree[p]):
            for k in range(nfree[p]):
                a[s0 + j, s0 + k] = mom[p, j + k] / sc ** (j + k)
            for c in range(d):
                rhs[s0 + j, c] = mty[p, j, c] / sc ** j
        if nfree[p] == 3:
            a[s0 + 2, s0 + 2] += ridge / sc ** 4
    for b in range(n_pieces - 1):
        if ncons[b] == 0:
            continue
        tau = taus[b]
        la, lb = start[b], start[b + 1]
        row = start[b] + nfree[b]
        sa, sb = span[b], span[b + 1]
        ua, ub = (tau - mids[b]) / sa, (tau - mids[b + 1]) / sb
        for r in range(ncons[b]):
            i = row + r
            pa = 1.0
            for j in range(nfree[b]):
                # position row: (1, u, u^2); velocity row: (0, 1, 2u) / span, scaled back
                val = pa if r == 0 else (0.0 if j == 0 else (1.0 / sa if j == 1 else 2.0 * ua / sa))
                a[i, la + j] = val
                a[la + j, i] = val
                pa *= ua
            pb = 1.0
            for j in range(nfree[b + 1]):
                val = pb if r == 0 else (0.0 if j == 0 else (1.0 / sb if j == 1 else 2.0 * ub / sb))
                a[i, lb + j] = -val
                a[lb + j, i] = -val
                pb *= ub
    if not _banded_solve(a, rhs):
        return False
    for p in range(n_pieces):
        s0 = start[p]
        sc = 1.0
        for k in range(3):
            for c in range(d):
                coef[p, k, c] = rhs[s0 + k, c] / sc if k < nfree[p] else 0.0
            sc *= span[p]
    return True


@njit(cache=True, nogil=True)
def _rss2(t: np.ndarray, y: np.ndarray, w: np.ndarray, taus: np.ndarray, mids: np.ndarray,
          coef: np.ndarray) -> float:  # pragma: no cover
    """Weighted RSS of y's first two columns about the chain (pieces by side="right")."""
    piece = _pieces(t, taus)
    s = 0.0
    for i in range(t.shape[0]):
        p = piece[i]
        u = t[i] - mids[p]
        for c in range(2):
            r = y[i, c] - (coef[p, 0, c] + coef[p, 1, c] * u + coef[p, 2, c] * u * u)
            s += w[i] * r * r
    return s


@njit(cache=True, nogil=True)
def _search_rss(t: np.ndarray, y: np.ndarray, w: np.ndarray, kinds: np.ndarray, taus: np.ndarray,
                conts: np.ndarray, b: int, grid: np.ndarray, ridge: float, rss: np.ndarray) -> None:  # pragma: no cover
    """rss[g]: the weighted RSS of the chain fitted with boundary b at grid[g] (inf if singular)."""
    n_pieces = kinds.shape[0]
    mids = np.empty(n_pieces)
    coef = np.empty((n_pieces, 3, y.shape[1]))
    tt = taus.copy()
    for g in range(grid.shape[0]):
        tt[b] = grid[g]
        if _fit_chain(t, y, w, kinds, tt, conts, ridge, mids, coef):
            rss[g] = _rss2(t, y, w, tt, mids, coef)
        else:
            rss[g] = np.inf


@njit(cache=True, nogil=True)
def _solve5(g: np.ndarray, b: np.ndarray, x: np.ndarray) -> bool:  # pragma: no cover
    """x = g^-1 b for a symmetric positive (5, 5) g (Cholesky; g and b are left untouched)."""
    L = np.zeros((5, 5))
    for i in range(5):
        for j in range(i + 1):
            s = g[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    d = b.shape[1]
    for c in range(d):
        z = np.empty(5)
        for i in range(5):
            s = b[i, c]
            for k in range(i):
                s -= L[i, k] * z[k]
            z[i] = s / L[i, i]
        for i in range(4, -1, -1):
            s = z[i]
            for k in range(i + 1, 5):
                s -= L[k, i] * x[k, c]
            x[i, c] = s / L[i, i]
    return True


@njit(cache=True, nogil=True)
def _profile_scan(t: np.ndarray, y: np.ndarray, w: np.ndarray, taus: np.ndarray, flags: np.ndarray, ridge: float,
                  th: np.ndarray, rss: np.ndarray, gram: np.ndarray) -> None:  # pragma: no cover
    """The two-sided boundary fits of ``molt_core.insights.smooth_reference.profile_scan_reference`` for every tau
    of a grid. flags: (3,) int64 left_moving, right_moving, zero_left_v. Fills th (G, 5, d),
    rss (G,) (inf where not a candidate) and gram (G, 5, 5)."""
    left_moving = flags[0] != 0
    right_moving = flags[1] != 0
    zero_left_v = flags[2] != 0
    n_grid = taus.shape[0]
    m = t.shape[0]
    d = y.shape[1]
    cols = np.zeros(5)
    rhs = np.zeros((5, d))
    ok = np.zeros(n_grid, np.bool_)
    rising = np.zeros(n_grid, np.bool_)
    du_max = t[m - 1] - taus if m else taus * 0.0
    for g in range(n_grid):
        tau = taus[g]
        n_left = 0
        n_right = 0
        for i in range(m):
            if w[i] > 0:
                if t[i] - tau < 0.0:
                    n_left += 1
                else:
                    n_right += 1
        gm = gram[g]
        gm[:, :] = 0.0
        rhs[:, :] = 0.0
        for i in range(m):
            du = t[i] - tau
            left = du < 0.0
            cols[:] = 0.0
            cols[0] = 1.0
            if left_moving and left:
                if not zero_left_v:
                    cols[1] = du
                if n_left >= 4:
                    cols[2] = du * du
            if right_moving and not left:
                cols[3] = du
                if n_right >= 4:
                    cols[4] = du * du
            wi = w[i]
            for j in range(5):
                cj = cols[j] * wi
                if cj == 0.0:
                    continue
                for k in range(5):
                    gm[j, k] += cj * cols[k]
                for c in range(d):
                    rhs[j, c] += cj * y[i, c]
        for j in range(5):
            gm[j, j] += 1e-8
        gm[2, 2] += ridge
        gm[4, 4] += ridge
        x = th[g]
        if not _solve5(gm, rhs, x):
            rss[g] = np.inf
            continue
        s = 0.0
        for i in range(m):
            du = t[i] - tau
            left = du < 0.0
            for c in range(d):
                f = x[0, c]
                if left_moving and left:
                    if not zero_left_v:
                        f += x[1, c] * du
                    if n_left >= 4:
                        f += x[2, c] * du * du
                if right_moving and not left:
                    f += x[3, c] * du
                    if n_right >= 4:
                        f += x[4, c] * du * du
                r = y[i, c] - f
                s += w[i] * r * r
        for c in range(d):
            s += ridge * (x[2, c] * x[2, c] + x[4, c] * x[4, c])
        rss[g] = s
        ok[g] = n_left >= 1 and n_right >= 1
        if right_moving and not left_moving:
            vq = 0.0
            v0 = 0.0
            ve = 0.0
            for c in range(d):
                vq += x[3, c] * x[4, c]
                v0 += x[3, c] * x[3, c]
                e = x[3, c] + 2.0 * x[4, c] * du_max[g]
                ve += e * e
            rising[g] = vq > 0.0 or ve > v0
    if right_moving and not left_moving:
        any_flat = False
        for g in range(n_grid):
            if ok[g] and not rising[g]:
                any_flat = True
        if any_flat:
            for g in range(n_grid):
                if rising[g]:
                    ok[g] = False
    for g in range(n_grid):
        if not ok[g]:
            rss[g] = np.inf
