"""Piecewise motion models of ball tracks: segmentation, event times and lag-free smoothing.

Between events a billiard ball moves with constant acceleration (a parabola while it slides, a
straight line with constant deceleration while it rolls), so a track is modelled as a chain of
*pieces*, each either STILL (a constant) or MOVING (a quadratic in time), joined at *boundaries*:

- ``C0``: position continuous, velocity free to jump (a strike, a collision, a cushion, a stop
  against another ball);
- ``C1``: position and velocity continuous (the slide-to-roll transition; a ball rolling to rest);
- ``FREE``: nothing shared (a tracker jump between two still positions).

Times are in frames (frame ``i`` is the exposure centred on ``i / fps``), positions in the units
given (table mm or source px), velocities per frame. The segmentation is an optimal partition
(dynamic programming) of the samples into quadratic segments under a per-segment penalty; the
boundaries are then placed in continuous time by a profile fit; the final fit is one
constrained, robustly weighted least-squares problem per ball, so a still piece is one number
(the sub-pixel rest position) and nothing is ever averaged across a collision or a cushion.
"""
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from molt_core.insights import partition_kernels as _partition_kernels
from molt_core.insights import smooth_kernels as _kernels

STILL = 0
MOVING = 1

FREE = 0
C0 = 1
C1 = 2



@dataclass(frozen=True)
class SmoothParams:
    """Thresholds of the motion analysis. Chi-square figures are in units of the noise variance.

    penalty: cost of one more segment in the optimal partition (sum of squared residuals / sigma^2).
    max_segment_samples: longest segment considered by the partition (longer runs are chained).
    still_chi2: a segment is STILL when a constant fits within this much of a quadratic (4 dof).
    jump_chi2: a velocity change (2 dof) is a JUMP above this and above ``jump_min_mm_s``;
        speedup_chi2 for a change that raises the speed (only a hit from behind does that).
    stop_c1_chi2: a stop is smooth (velocity reaches 0, C1) unless forcing it costs more than this.
    bounce_chi2, bounce_tol_mm: a weaker velocity change (above bounce_chi2) that reverses the
        motion within bounce_tol_mm of a cushion line is a jump too.
    max_pause_s: a still spell this short between two motions is no rest (nothing restarted it).
    still_radius_sigmas, still_radius_ball: a whole track within max(these x sigma, x radius)
        of its median (after a 5-sample median filter) is one still piece.
    min_move_sigmas, min_move_ball: a motion whose path never leaves its start by more than
        max(these) is taken for noise (no events on still balls).
    robust_c: Huber threshold in sigmas for outlier weights.
    local_samples: samples either side used to place a boundary in time.
    min_sigma_mm: noise floor (noise-free tracks would otherwise split at every rounding).
    max_accel_mm_s2: the acceleration cloth friction allows (about mu_slide * g); a soft prior
        on every piece's acceleration (a piece at this value pays one sigma^2).
    """

    penalty: float = 30.0
    max_segment_samples: int = 48
    still_chi2: float = 25.0
    jump_chi2: float = 9.0
    speedup_chi2: float = 25.0
    jump_min_mm_s: float = 40.0
    stop_c1_chi2: float = 16.0
    bounce_chi2: float = 6.0
    bounce_tol_mm: float = 15.0
    max_pause_s: float = 0.25
    still_radius_sigmas: float = 5.0
    still_radius_ball: float = 0.2
    min_move_sigmas: float = 6.0
    min_move_ball: float = 0.3
    robust_c: float = 2.5
    local_samples: int = 8
    min_sigma_mm: float = 0.15
    irls_iterations: int = 3
    max_accel_mm_s2: float = 2500.0

    def __post_init__(self) -> None:
        checks = (("penalty", 1.0, 1e4), ("still_chi2", 1.0, 1e4), ("jump_chi2", 1.0, 1e4), ("speedup_chi2", 1.0, 1e4),
                  ("jump_min_mm_s", 0.0, 5000.0), ("stop_c1_chi2", 0.0, 1e4),
                  ("still_radius_sigmas", 0.0, 100.0), ("still_radius_ball", 0.0, 5.0),
                  ("min_move_sigmas", 0.0, 100.0), ("min_move_ball", 0.0, 5.0),
                  ("robust_c", 1.0, 50.0), ("min_sigma_mm", 1e-4, 100.0), ("max_accel_mm_s2", 100.0, 1e5),
                  ("max_pause_s", 0.0, 5.0))
        for name, lo, hi in checks:
            value = getattr(self, name)
            if not (lo <= value <= hi):
                raise ValueError(f"SmoothParams.{name}={value} must be in [{lo}, {hi}]")
        for name, lo, hi in (("max_segment_samples", 4, 10000), ("local_samples", 3, 100), ("irls_iterations", 1, 20)):
            value = getattr(self, name)
            if not (isinstance(value, int) and lo <= value <= hi):
                raise ValueError(f"SmoothParams.{name}={value!r} must be an integer in [{lo}, {hi}]")


def noise_sigma(t: np.ndarray, y: np.ndarray) -> Tuple[float, int]:
    """Robust per-coordinate noise from third differences of consecutive samples.

    t: (n,) frame numbers; y: (n, d) positions. The differences are taken over runs of four
    samples at the track's usual (median) spacing, rounded to whole frames. A quadratic has zero third difference, so only
    noise (and the rare event) remains; the MAD ignores the events. Returns (sigma, count of
    differences used); sigma is 0.0 when fewer than 8 differences exist.
    """
    t = np.asarray(t, dtype=np.float64).ravel()
    if len(t) < 4:
        return 0.0, 0
    y = np.asarray(y, dtype=np.float64).reshape(len(t), -1)
    # runs of four equally spaced samples at the track's usual spacing: one frame, or two for a
    # camera at half the file's rate (its repeated frames are no samples)
    h = max(float(np.round(np.median(np.diff(t)))), 1.0)
    ok = np.ones(len(t) - 3, dtype=bool)
    for k in range(3):
        ok &= np.abs(t[k + 1:len(t) - 2 + k] - t[k:len(t) - 3 + k] - h) < 1e-9
    ok &= np.all(np.isfinite(y[3:]) & np.isfinite(y[:-3]), axis=1)
    ok &= np.all(np.isfinite(y[1:-2]) & np.isfinite(y[2:-1]), axis=1)
    d3 = (y[3:] - 3.0 * y[2:-1] + 3.0 * y[1:-2] - y[:-3])[ok].ravel()
    if len(d3) < 8:
        return 0.0, int(len(d3))
    return float(1.4826 * np.median(np.abs(d3)) / np.sqrt(20.0)), int(len(d3))


def local_sigma(t: np.ndarray, y: np.ndarray, half: int = 3) -> Tuple[float, int]:
    """Robust per-coordinate scatter about local quadratics (windows of 2 * half + 1 samples
    spanning at most twice as many frames), corrected for the fit's degrees of freedom. Unlike
    third differences this also sees errors a few frames long (a tracker holding a moving ball,
    then catching up). t: (n,) frames; y: (n, d). Returns (sigma, number of windows), (0.0, 0)
    with too few."""
    t = np.asarray(t, dtype=np.float64).ravel()
    k = 2 * half + 1
    if len(t) < k + 2:
        return 0.0, 0
    y = np.asarray(y, dtype=np.float64).reshape(len(t), -1)
    idx = np.arange(len(t) - k + 1)[:, None] + np.arange(k)[None, :]
    tw = t[idx]
    keep = tw[:, -1] - tw[:, 0] <= 2 * (k - 1)
    if np.sum(keep) < 4:
        return 0.0, 0
    tw, idx = tw[keep], idx[keep]
    u = tw - tw[:, half:half + 1]
    a = np.stack([np.ones_like(u), u, u * u], axis=2)            # (m, k, 3)
    hat = a @ np.linalg.pinv(a)                                   # (m, k, k)
    centre = np.eye(k)[half][None, :] - hat[:, half, :]           # residual weights of the middle
    res = np.einsum("mk,mkd->md", centre, y[idx]).ravel()
    scale = np.repeat(np.sqrt(np.sum(centre * centre, axis=1)), y.shape[1])
    return float(1.4826 * np.median(np.abs(res) / scale)), int(len(idx))


def segment_costs(t: np.ndarray, y: np.ndarray, w: np.ndarray, max_len: int, accel_ridge: float = 0.0) -> np.ndarray:
    """Weighted residual sum of squares of a quadratic fit to every segment of up to max_len samples.

    t: (n,) float64, y: (n, d) float64, w: (n,) float64 weights >= 0. Returns (n, L) float64
    where [j, l] is the cost of samples j - l .. j (inf where that start is before 0).
    accel_ridge: penalty per (mm/frame^2)^2 of the quadratic coefficient (a physical prior:
    balls cannot accelerate faster than cloth friction allows).
    """
    n = len(t)
    L = int(min(max_len, n))
    j = np.arange(n)[:, None]
    k = j - np.arange(L)[None, :]
    valid = k >= 0
    kc = np.where(valid, k, 0)
    u = np.where(valid, t[kc] - t[j], 0.0)
    ww = np.where(valid, w[kc], 0.0)
    yy = np.where(valid[:, :, None], y[kc] - y[j], 0.0)
    # Scale time per segment for conditioning (the sums themselves are exact enough).
    span = np.maximum(np.abs(u), 1.0)
    s = np.maximum.accumulate(span, axis=1)
    m = [np.cumsum(ww * u ** p, axis=1) / s ** p for p in range(5)]
    b = [np.cumsum(ww[:, :, None] * (u ** p)[:, :, None] * yy, axis=1) / (s ** p)[:, :, None] for p in range(3)]
    yy2 = np.cumsum(ww * (yy ** 2).sum(axis=2), axis=1)
    g = np.empty((n, L, 3, 3))
    for p in range(3):
        for q in range(3):
            g[:, :, p, q] = m[p + q]
    g += np.eye(3) * (1e-10 * np.diagonal(g, axis1=2, axis2=3) + 1e-12)[:, :, :, None]
    g[:, :, 2, 2] += accel_ridge / s ** 4
    rhs = np.stack(b, axis=2)                      # (n, L, 3, d)
    theta = np.linalg.solve(g, rhs)
    rss = yy2 - (theta * rhs).sum(axis=(2, 3))
    rss = np.maximum(rss, 0.0)
    # Three samples are fitted by a line (a quadratic would pass through any three points and
    # hide an event between them); one or two samples exactly.
    if L >= 3:
        su, suu = m[1][:, 2] * s[:, 2], m[2][:, 2] * s[:, 2] ** 2
        sy, suy = b[0][:, 2], b[1][:, 2] * s[:, 2, None]
        det = np.maximum(m[0][:, 2] * suu - su * su, 1e-12)
        k0 = (suu[:, None] * sy - su[:, None] * suy) / det[:, None]
        k1 = (m[0][:, 2, None] * suy - su[:, None] * sy) / det[:, None]
        rss[:, 2] = np.maximum(yy2[:, 2] - np.sum(k0 * sy + k1 * suy, axis=1), 0.0)
    rss[:, :2] = 0.0
    return np.where(valid, rss, np.inf)


def partition(t: np.ndarray, y: np.ndarray, w: np.ndarray, sigma: float, penalty: float, max_len: int,
              accel_ridge: float = 0.0) -> np.ndarray:
    """Optimal partition of samples into quadratic segments (penalised least squares).

    Returns (S,) int64 start indices of the segments, the first one 0.
    """
    n = len(t)
    t = np.ascontiguousarray(t, dtype=np.float64)
    y = np.ascontiguousarray(np.asarray(y, dtype=np.float64).reshape(n, -1))
    cost = np.empty((n, int(min(max_len, n))))
    # running-sum costs (the NumPy ``segment_costs`` is their reference) and the dynamic programme
    _partition_kernels._segment_costs(t, y, np.ascontiguousarray(w, dtype=np.float64), int(max_len), float(accel_ridge), cost)
    back = np.zeros(n + 1, dtype=np.int64)
    _partition_kernels._partition(cost, 1.0 / (sigma * sigma), float(penalty), back)
    starts = []
    e = n
    while e > 0:
        e = int(back[e])
        starts.append(e)
    return np.asarray(starts[::-1], dtype=np.int64)


@dataclass
class PiecewiseMotion:
    """A fitted chain of pieces. P pieces, P - 1 boundaries, d coordinates.

    kinds: (P,) int STILL/MOVING. taus: (P - 1,) float64 boundary times (frames), increasing.
    conts: (P - 1,) int FREE/C0/C1. mids: (P,) float64 local time origins.
    coef: (P, 3, d) float64: position = c + v (t - mid) + q (t - mid)^2 per piece.
    """

    kinds: np.ndarray
    taus: np.ndarray
    conts: np.ndarray
    mids: np.ndarray
    coef: np.ndarray

    def piece_of(self, t: np.ndarray, side: str = "right") -> np.ndarray:
        """(m,) times -> (m,) piece index; at a boundary ``side`` picks the piece after or before it."""
        return np.searchsorted(self.taus, np.asarray(t, dtype=np.float64), side="right" if side == "right" else "left")

    def position(self, t: np.ndarray, side: str = "right") -> np.ndarray:
        """(m,) times (frames) -> (m, d) positions."""
        t = np.asarray(t, dtype=np.float64).ravel()
        p = self.piece_of(t, side)
        u = (t - self.mids[p])[:, None]
        c = self.coef[p]
        return c[:, 0] + c[:, 1] * u + c[:, 2] * u * u

    def velocity(self, t: np.ndarray, side: str = "right") -> np.ndarray:
        """(m,) times -> (m, d) velocities per frame."""
        t = np.asarray(t, dtype=np.float64).ravel()
        p = self.piece_of(t, side)
        u = (t - self.mids[p])[:, None]
        c = self.coef[p]
        return c[:, 1] + 2.0 * c[:, 2] * u


def _reference():
    """The NumPy references (imported late: they build on this module's types)."""
    from molt_core.insights import smooth_reference
    return smooth_reference


def _piece_spans(t: np.ndarray, taus: np.ndarray) -> np.ndarray:
    return np.searchsorted(taus, t, side="right")


def fit_piecewise(t: np.ndarray, y: np.ndarray, w: np.ndarray, kinds: np.ndarray, taus: np.ndarray,
                  conts: np.ndarray, accel_ridge: float = 0.0) -> PiecewiseMotion:
    """Constrained weighted least squares of a chain of pieces.

    t: (n,) frames, increasing, y: (n, d), w: (n,) weights >= 0; kinds (P,), taus (P - 1,),
    conts (P - 1,). Every piece has three parameters per coordinate; STILL pieces are
    constrained to v = q = 0, pieces of fewer than four samples to q = 0, and boundaries to
    C0 / C1 continuity. Solved from per-piece sums by a banded KKT system in O(n + P)
    (``molt_core.insights.smooth_kernels``); where that system is singular (a piece without samples left
    free by its constraints) by the dense reference, which takes the minimum-norm answer.
    """
    t = np.ascontiguousarray(t, dtype=np.float64).ravel()
    n = len(t)
    y = np.ascontiguousarray(np.asarray(y, dtype=np.float64).reshape(n, -1))
    P = len(kinds)
    if n == 0 or P == 0 or len(taus) != P - 1 or len(conts) != P - 1 or len(w) != n:
        return _reference().fit_piecewise_reference(t, y, w, kinds, taus, conts, accel_ridge)
    kinds_a = np.ascontiguousarray(kinds, dtype=np.int64)
    taus_a = np.ascontiguousarray(taus, dtype=np.float64)
    conts_a = np.ascontiguousarray(conts, dtype=np.int64)
    mids = np.empty(P)
    coef = np.empty((P, 3, y.shape[1]))
    if _kernels._fit_chain(t, y, np.ascontiguousarray(w, dtype=np.float64), kinds_a, taus_a, conts_a,
                           float(accel_ridge), mids, coef):
        return PiecewiseMotion(kinds_a.copy(), taus_a.copy(), conts_a.copy(), mids, coef)
    return _reference().fit_piecewise_reference(t, y, w, kinds, taus, conts, accel_ridge)


@dataclass
class BoundaryFit:
    """A boundary placed in time by the profile fit (positions and velocities in mm, mm/frame)."""

    tau: float
    v_left: np.ndarray
    v_right: np.ndarray
    chi2: float          # squared velocity jump over its variance (2 dof)
    stop_c1: bool        # a stop where forcing v = 0 at tau costs little
    position: Optional[np.ndarray] = None   # (d,) at tau


def _profile_scan(t, y, w, taus, left_moving, right_moving, ridge, zero_left_v):
    """Two-sided fits for each tau of a grid: (theta (G, 5, d), rss (G,), gram (G, 5, 5)), by the
    kernel ``molt_core.insights.smooth_kernels._profile_scan`` (reference: ``molt_core.insights.smooth_reference.profile_scan_reference``)."""
    t = np.ascontiguousarray(t, dtype=np.float64)
    y = np.ascontiguousarray(np.asarray(y, dtype=np.float64).reshape(len(t), -1))
    taus = np.ascontiguousarray(taus, dtype=np.float64)
    G, d = len(taus), y.shape[1]
    th, rss, g = np.zeros((G, 5, d)), np.empty(G), np.empty((G, 5, 5))
    flags = np.array([bool(left_moving), bool(right_moving), bool(zero_left_v)], dtype=np.int64)
    _kernels._profile_scan(t, y, np.ascontiguousarray(w, dtype=np.float64), taus, flags, float(ridge), th, rss, g)
    return th, rss, g


def profile_time(t, y, w, lo, hi, step, left_moving, right_moving, ridge, zero_left_v=False):
    """The least-squares boundary time of a two-sided fit (see profile_boundary): a coarse grid
    (0.1 frame) over [lo, hi], then ``step`` round the best. zero_left_v forces the left
    velocity to 0 at tau (a ball rolling to rest). Returns (tau, theta (5, d), rss, gram (5, 5)):
    theta rows are position at tau, left velocity, left quadratic, right velocity, right
    quadratic coefficient."""
    if hi <= lo:
        grid = np.array([0.5 * (lo + hi)])
    else:
        grid = np.arange(lo, hi + 0.5 * step, max(step, 0.1))
    th, rss, g = _profile_scan(t, y, w, grid, left_moving, right_moving, ridge, zero_left_v)
    k = int(np.argmin(rss))
    if len(grid) > 1 and step < 0.1:
        fine = np.arange(max(lo, grid[k] - 0.1), min(hi, grid[k] + 0.1) + 0.5 * step, step)
        th2, rss2, g2 = _profile_scan(t, y, w, fine, left_moving, right_moving, ridge, zero_left_v)
        k2 = int(np.argmin(rss2))
        if rss2[k2] <= rss[k]:
            return float(fine[k2]), th2[k2], float(rss2[k2]), g2[k2]
    return float(grid[k]), th[k], float(rss[k]), g[k]


def profile_boundary(t: np.ndarray, y: np.ndarray, w: np.ndarray, left_moving: bool, right_moving: bool,
                     lo: float, hi: float, sigma: float, stop_c1_chi2: float = 16.0,
                     step: float = 0.025, accel_ridge: float = 0.0) -> BoundaryFit:
    """Place one boundary in time: scan tau over [lo, hi] and keep the least-squares best.

    t: (m,) frames of the samples of the two adjacent pieces, y: (m, d), w: (m,). The model is
    position continuous at tau, each side constant (still) or quadratic (moving, linear with fewer
    than four samples on that side). A moving -> still boundary is also fitted with the velocity
    forced to zero at tau (a ball rolling to rest); that fit is kept when it costs less than
    ``stop_c1_chi2`` (in sigma^2) more. The scan is coarse (0.1 frame) then ``step`` fine.
    """
    d = y.shape[1]
    tau, th, rss, g = profile_time(t, y, w, lo, hi, step, left_moving, right_moving, accel_ridge)
    cov = np.linalg.inv(g) * sigma * sigma
    vl = th[1] if left_moving else np.zeros(d)
    vr = th[3] if right_moving else np.zeros(d)
    var = cov[1, 1] * left_moving + cov[3, 3] * right_moving - 2.0 * cov[1, 3] * (left_moving and right_moving)
    chi2 = float(np.sum((vr - vl) ** 2) / max(var, 1e-12))
    if left_moving and not right_moving:
        tau2, _, rss2, _ = profile_time(t, y, w, lo, hi, step, True, False, accel_ridge, zero_left_v=True)
        if (rss2 - rss) / (sigma * sigma) < stop_c1_chi2:
            return BoundaryFit(tau2, np.zeros(d), vr, chi2, True, th[0].copy())
    return BoundaryFit(tau, vl, vr, chi2, False, th[0].copy())


def robust_weights(residual: np.ndarray, sigma: float, c: float, t: Optional[np.ndarray] = None,
                   taus: Optional[np.ndarray] = None) -> np.ndarray:
    """Huber weights of (n, d) residuals: 1 up to c * sigma of the residual norm, c * sigma / r
    beyond. Samples next to a boundary (the last before and the first after each of ``taus``)
    keep weight 1: a misfit there is the model's (an event being placed), not an outlier's."""
    r = np.sqrt(np.sum(np.asarray(residual) ** 2, axis=1)) / (c * sigma)
    w = np.where(r > 1.0, 1.0 / np.maximum(r, 1e-12), 1.0)
    if t is not None and taus is not None and len(taus):
        k = np.searchsorted(t, taus)
        for j in (k - 1, k):
            w[j[(j >= 0) & (j < len(t))]] = 1.0
    return w


def accel_ridge(sigma: float, fps: float, params: SmoothParams) -> float:
    """The acceleration prior's weight (per (mm/frame^2)^2): a piece accelerating at
    params.max_accel_mm_s2 pays one sigma^2."""
    q = 0.5 * params.max_accel_mm_s2 / (fps * fps)
    return sigma * sigma / (q * q)


def weighted_rss(t, y, w, m: PiecewiseMotion) -> float:
    """Weighted residual sum of squares of the first two columns of y about the chain."""
    return float(np.sum(w[:, None] * (y[:, :2] - m.position(t)[:, :2]) ** 2))


def search_boundary_time(t, y, w, m: PiecewiseMotion, b: int, lo: float, hi: float, coarse: float,
                ridge: float, reach: int = 1) -> PiecewiseMotion:
    """Move boundary b over [lo, hi] (coarse grid, then 0.05 frame) to the least squares of the
    pieces within ``reach`` of it (the rest of the chain barely depends on it); refit the chain."""
    taus = m.taus.copy()
    taus[b] = search_boundary_tau(t, y, w, m.kinds, m.taus, m.conts, b, lo, hi, coarse, ridge, reach)
    return fit_piecewise(t, y, w, m.kinds, taus, m.conts, ridge)


def search_boundary_tau(t, y, w, kinds: np.ndarray, taus: np.ndarray, conts: np.ndarray, b: int, lo: float,
                        hi: float, coarse: float, ridge: float, reach: int = 1) -> float:
    """``search_boundary_time``'s boundary time alone (no refit): t (n,) increasing frames, y (n, d),
    w (n,); the chain given by kinds (P,), taus (P - 1,), conts (P - 1,). Returns tau (frames);
    taus[b] when no candidate fits."""
    p0, p1 = max(0, b - reach + 1), min(len(kinds) - 1, b + reach)
    i0, i1 = _local_range(t, taus, p0, p1)
    ts = np.ascontiguousarray(t[i0:i1], dtype=np.float64)
    ys = np.ascontiguousarray(np.asarray(y, dtype=np.float64)[i0:i1].reshape(len(ts), -1))
    ws = np.ascontiguousarray(w[i0:i1], dtype=np.float64)
    kinds_l = np.ascontiguousarray(kinds[p0:p1 + 1], dtype=np.int64)
    conts_l = np.ascontiguousarray(conts[p0:p1], dtype=np.int64)
    local = np.ascontiguousarray(taus[p0:p1], dtype=np.float64)
    best = (np.inf, float(taus[b]))
    grid = np.arange(lo, hi + 1e-9, coarse)
    for fine in (False, True):
        if fine:
            grid = np.arange(max(lo, best[1] - 0.5 * coarse), min(hi, best[1] + 0.5 * coarse) + 1e-9, 0.05)
        if not len(grid) or not len(ts):
            continue
        rss = np.empty(len(grid))
        _kernels._search_rss(ts, ys, ws, kinds_l, local, conts_l, b - p0, np.ascontiguousarray(grid, dtype=np.float64),
                             float(ridge), rss)
        k = int(np.argmin(rss))
        if rss[k] < best[0]:
            best = (float(rss[k]), float(grid[k]))
    return best[1]


def _local_range(t: np.ndarray, taus: np.ndarray, p0: int, p1: int) -> Tuple[int, int]:
    """Sample index range [i0, i1) of pieces p0..p1 (t increasing; pieces by side="right")."""
    i0 = 0 if p0 == 0 else int(np.searchsorted(t, taus[p0 - 1], side="left"))
    i1 = len(t) if p1 >= len(taus) else int(np.searchsorted(t, taus[p1], side="left"))
    return i0, i1
