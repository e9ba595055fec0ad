"""The NumPy references of the motion fits' kernels (``molt_core.insights.smooth_kernels``): the chain
fit as a dense least-squares problem on the constraints' null space (also the fallback where the
banded system is singular) and the batched two-sided boundary profile scan."""
import numpy as np

from molt_core.insights.smooth import C1, FREE, STILL, PiecewiseMotion, _piece_spans


def fit_piecewise_reference(t: np.ndarray, y: np.ndarray, w: np.ndarray, kinds: np.ndarray, taus: np.ndarray,
                            conts: np.ndarray, accel_ridge: float = 0.0) -> PiecewiseMotion:
    """``fit_piecewise`` as a dense least-squares problem: the constraints' null space (SVD) is
    solved in the least squares sense (minimum norm where a piece has too few samples). The
    reference of the kernel, and its fallback on singular systems."""
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64).reshape(len(t), -1)
    P = len(kinds)
    piece = _piece_spans(t, taus)
    edges = np.concatenate([[t[0] if len(t) else 0.0], taus, [t[-1] if len(t) else 0.0]])
    counts = np.bincount(piece, minlength=P)
    sums = np.bincount(piece, weights=t, minlength=P)
    mids = np.where(counts > 0, sums / np.maximum(counts, 1), 0.5 * (edges[:-1] + edges[1:]))
    rows = []
    for p in range(P):
        if kinds[p] == STILL or counts[p] < 4:
            # Still: no velocity, no acceleration; fewer than four samples: no acceleration.
            for k in ((1, 2) if kinds[p] == STILL else (2,)):
                r = np.zeros(3 * P)
                r[3 * p + k] = 1.0
                rows.append(r)
    for b in range(P - 1):
        if conts[b] == FREE:
            continue
        tau = taus[b]
        ua, ub = tau - mids[b], tau - mids[b + 1]
        r = np.zeros(3 * P)
        r[3 * b: 3 * b + 3] = (1.0, ua, ua * ua)
        r[3 * b + 3: 3 * b + 6] = (-1.0, -ub, -ub * ub)
        rows.append(r)
        if conts[b] == C1:
            r = np.zeros(3 * P)
            r[3 * b: 3 * b + 3] = (0.0, 1.0, 2.0 * ua)
            r[3 * b + 3: 3 * b + 6] = (0.0, -1.0, -2.0 * ub)
            rows.append(r)
    a = np.zeros((len(t), 3 * P))
    u = t - mids[piece]
    idx = np.arange(len(t))
    a[idx, 3 * piece] = 1.0
    a[idx, 3 * piece + 1] = u
    a[idx, 3 * piece + 2] = u * u
    if rows:
        c = np.asarray(rows)
        _, sv, vt = np.linalg.svd(c)
        rank = int(np.sum(sv > 1e-10 * max(sv[0], 1.0)))
        null = vt[rank:].T
    else:
        null = np.eye(3 * P)
    sw = np.sqrt(np.maximum(w, 0.0))[:, None]
    design, rhs = sw * (a @ null), sw * y
    if accel_ridge > 0.0:
        prior = np.zeros((P, 3 * P))
        prior[np.arange(P), 3 * np.arange(P) + 2] = np.sqrt(accel_ridge)
        design = np.vstack([design, prior @ null])
        rhs = np.vstack([rhs, np.zeros((P, y.shape[1]))])
    phi, *_ = np.linalg.lstsq(design, rhs, rcond=None)
    theta = null @ phi
    coef = theta.reshape(P, 3, y.shape[1])
    return PiecewiseMotion(np.asarray(kinds, dtype=np.int64).copy(), np.asarray(taus, dtype=np.float64).copy(),
                           np.asarray(conts, dtype=np.int64).copy(), mids, coef)


def profile_scan_reference(t, y, w, taus, left_moving, right_moving, ridge, zero_left_v):
    """Batched two-sided fits for each tau of a grid: (theta (G, 5, d), rss (G,), gram (G, 5, 5))."""
    G, m = len(taus), len(t)
    du = t[None, :] - taus[:, None]
    left = du < 0.0
    cols = np.zeros((G, m, 5))
    cols[:, :, 0] = 1.0
    wpos = (w > 0)[None, :]
    n_left = np.sum(left & wpos, axis=1)
    n_right = np.sum(~left & wpos, axis=1)
    if left_moving:
        if not zero_left_v:
            cols[:, :, 1] = np.where(left, du, 0.0)
        cols[:, :, 2] = np.where(left & (n_left >= 4)[:, None], du * du, 0.0)
    if right_moving:
        cols[:, :, 3] = np.where(~left, du, 0.0)
        cols[:, :, 4] = np.where(~left & (n_right >= 4)[:, None], du * du, 0.0)
    aw = cols * w[None, :, None]
    awt = np.swapaxes(aw, 1, 2)
    g = awt @ cols + np.diag([1e-8, 1e-8, ridge + 1e-8, 1e-8, ridge + 1e-8])
    th = np.linalg.solve(g, awt @ y)
    res = y[None] - cols @ th
    rss = np.sum(w[None, :, None] * res * res, axis=(1, 2)) + ridge * np.sum(th[:, 2] ** 2 + th[:, 4] ** 2, axis=1)
    ok = (n_left >= 1) & (n_right >= 1)
    if right_moving and not left_moving:
        # A ball set going only slows down: a right piece whose speed grows from tau is a start
        # placed too early (a flat-then-rising quadratic), so it is not a candidate.
        # (the speed at the end of the window above the one at tau: flat-then-rising)
        v0, q = th[:, 3], th[:, 4]
        v_end = v0 + 2.0 * q * np.max(du, axis=1)[:, None]
        rising = (np.sum(v0 * q, axis=1) > 0.0) | (np.sum(v_end ** 2, axis=1) > np.sum(v0 ** 2, axis=1))
        if np.any(ok & ~rising):
            ok &= ~rising
    return th, np.where(ok, rss, np.inf), g
