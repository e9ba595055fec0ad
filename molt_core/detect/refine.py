"""Sub-pixel ball centres: the silhouette along rays, and a robust circle fit to it.

From each approximate centre, rays are cast every 360/rays degrees. Along a ray the
silhouette is where the image changes fastest in any colour channel between 0.5 and 1.5
expected radii (located to a fraction of a pixel with a parabola through the three samples
around the peak). A circle is fitted to those points by algebraic least squares
(Kasa), refitted without the points more than 2.5 robust deviations off it (a shadow's edge,
a touching ball, a highlight). All candidates are fitted at once.
"""
from typing import Optional, Tuple

import cv2
import numpy as np

__all__ = ["refine_centres", "fit_circles"]


def _masked_median(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(M,) median of each row's values where mask is True (0 for an empty row)."""
    v = np.where(mask, values, np.inf)
    v.sort(axis=1)
    n = mask.sum(axis=1)
    lo = np.clip((n - 1) // 2, 0, v.shape[1] - 1)
    hi = np.clip(n // 2, 0, v.shape[1] - 1)
    med = 0.5 * (np.take_along_axis(v, lo[:, None], 1)[:, 0] + np.take_along_axis(v, hi[:, None], 1)[:, 0])
    return np.where(n > 0, med, 0.0)


def fit_circles(px: np.ndarray, py: np.ndarray, valid: np.ndarray, init: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None,
                iterations: int = 4, min_points: int = 10) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Robust algebraic circle fits, one per row.

    px, py: (M, A) float point coordinates (px); valid: (M, A) bool, the points to use.
    init: optional (cx, cy, r) (M,) approximate circles; points far off them are left out of
    the first fit (an unweighted first fit would be pulled by a shadow's edge). Returns cx,
    cy, r (M,) float64 and ok (M,) bool (False: fewer than ``min_points`` points survived,
    or a degenerate fit).
    """
    x = np.asarray(px, dtype=np.float64)
    y = np.asarray(py, dtype=np.float64)
    keep = np.asarray(valid, dtype=bool).copy()
    if init is not None:
        cx0, cy0, r0 = (np.asarray(v, np.float64).reshape(-1, 1) for v in init)
        res0 = np.hypot(x - cx0, y - cy0) - r0
        med = _masked_median(res0, keep)[:, None]
        mad = 1.4826 * _masked_median(np.abs(res0 - med), keep)[:, None]
        mad0 = mad
        keep &= np.abs(res0 - med) <= np.maximum(1.0, 3.0 * mad0)
    m = x.shape[0]
    cx, cy, r = np.zeros(m), np.zeros(m), np.zeros(m)
    ok = np.zeros(m, bool)
    for _ in range(iterations):
        n = keep.sum(axis=1)
        ok = n >= min_points
        w = keep.astype(np.float64)
        nn = np.maximum(n, 1)
        xm = (w * x).sum(axis=1) / nn
        ym = (w * y).sum(axis=1) / nn
        u = (x - xm[:, None]) * w
        v = (y - ym[:, None]) * w
        b = u * u + v * v
        # Normal equations of [u v 1] @ [D E F] = u^2 + v^2, per row.
        a = np.empty((m, 3, 3))
        a[:, 0, 0] = (u * u).sum(1)
        a[:, 0, 1] = a[:, 1, 0] = (u * v).sum(1)
        a[:, 0, 2] = a[:, 2, 0] = u.sum(1)
        a[:, 1, 1] = (v * v).sum(1)
        a[:, 1, 2] = a[:, 2, 1] = v.sum(1)
        a[:, 2, 2] = n
        rhs = np.stack([(u * b).sum(1), (v * b).sum(1), b.sum(1)], axis=1)
        det = np.linalg.det(a)
        ok &= np.abs(det) > 1e-9
        a[~ok] = np.eye(3)
        sol = np.linalg.solve(a, rhs[..., None])[..., 0]
        cx = xm + sol[:, 0] / 2.0
        cy = ym + sol[:, 1] / 2.0
        r2 = sol[:, 2] + (sol[:, 0] ** 2 + sol[:, 1] ** 2) / 4.0
        ok &= r2 > 0
        r = np.sqrt(np.maximum(r2, 0.0))
        res = np.hypot(x - cx[:, None], y - cy[:, None]) - r[:, None]
        mad = 1.4826 * _masked_median(np.abs(res), keep)
        keep = np.asarray(valid, dtype=bool) & (np.abs(res) <= np.maximum(0.5, 2.5 * mad)[:, None])
        if init is not None:
            keep &= np.abs(res0 - med) <= np.maximum(1.0, 3.0 * mad0)
    return cx, cy, r, ok & (keep.sum(axis=1) >= min_points)


def refine_centres(bgr: np.ndarray, cx: np.ndarray, cy: np.ndarray, radius: float,
                   rays: int = 32, passes: Tuple[float, ...] = (0.3,)) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel circle fit around each approximate centre, in passes of narrowing windows.

    bgr: (h, w, 3) uint8 image. cx, cy: (M,) px. radius: expected px. passes: half-widths
    of the search window around the expected radius, as fractions of it, one per pass (each
    pass starts from the previous pass's centres). Returns x, y, r (M,) float64 and ok (M,)
    bool (False where the first pass failed; x, y, r then echo the input and ``radius``).
    """
    x = np.asarray(cx, np.float64).copy()
    y = np.asarray(cy, np.float64).copy()
    r = np.full(len(x), float(radius))
    ok_all = np.zeros(len(x), bool)
    for k, half in enumerate(passes):
        nx, ny, nr, ok = _refine_pass(bgr, x, y, radius, rays, half)
        x[ok], y[ok], r[ok] = nx[ok], ny[ok], nr[ok]
        ok_all = ok if k == 0 else ok_all
    return x, y, r, ok_all


def _refine_pass(bgr: np.ndarray, cx: np.ndarray, cy: np.ndarray, radius: float,
                 rays: int, half: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One pass: along each ray the image is sampled every 0.25 px (bilinear) between
    (1 - half) and (1 + half) radii, smoothed along the ray (Gaussian, 0.8 px) and
    differentiated; the silhouette is the largest absolute derivative of any channel. The
    fit fails (ok False) with too few consistent edge points, a radius more than 12 % off,
    or a centre more than half a radius away.
    """
    out_x = np.asarray(cx, np.float64).copy()
    out_y = np.asarray(cy, np.float64).copy()
    m = len(out_x)
    out_r = np.full(m, float(radius))
    if m == 0:
        return out_x, out_y, out_r, np.zeros(0, bool)
    step = 0.25
    s = np.arange((1.0 - half) * radius, (1.0 + half) * radius + step / 2, step)
    ang = np.arange(rays) * 2.0 * np.pi / rays
    ex, ey = np.cos(ang), np.sin(ang)
    xs = (out_x[:, None, None] + s[None, None, :] * ex[None, :, None]).astype(np.float32)
    ys = (out_y[:, None, None] + s[None, None, :] * ey[None, :, None]).astype(np.float32)
    shp = xs.shape
    samples = cv2.remap(bgr, xs.reshape(-1, shp[2]), ys.reshape(-1, shp[2]), cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REPLICATE).astype(np.float32)  # (M*A, S, 3)
    smooth = cv2.GaussianBlur(samples, (0, 0), sigmaX=0.8 / step, sigmaY=1e-3)  # along the ray only
    deriv = np.abs(np.diff(smooth, axis=1)).max(axis=2).reshape(shp[0], shp[1], shp[2] - 1) / step
    mid = (s[:-1] + s[1:]) / 2.0  # derivative sample positions
    k = np.argmax(deriv, axis=2)
    kk = np.clip(k, 1, len(mid) - 2)
    y0 = np.take_along_axis(deriv, kk[..., None], axis=2)[..., 0]
    ym = np.take_along_axis(deriv, (kk - 1)[..., None], axis=2)[..., 0]
    yp = np.take_along_axis(deriv, (kk + 1)[..., None], axis=2)[..., 0]
    strength = np.take_along_axis(deriv, k[..., None], axis=2)[..., 0]
    valid = (k > 0) & (k < len(mid) - 1) & (strength >= 0.3 * np.median(strength, axis=1, keepdims=True))
    den = ym - 2.0 * y0 + yp
    safe = np.where(np.abs(den) > 1e-9, den, 1.0)
    frac = np.where(np.abs(den) > 1e-9, 0.5 * (ym - yp) / safe, 0.0)
    dist = mid[kk] + np.clip(frac, -0.5, 0.5) * step
    px = out_x[:, None] + dist * ex[None, :]
    py = out_y[:, None] + dist * ey[None, :]
    fx, fy, fr, ok = fit_circles(px, py, valid, init=(out_x, out_y, out_r), min_points=max(10, rays // 4))
    ok &= (np.abs(fr - radius) <= 0.12 * radius) & (np.hypot(fx - out_x, fy - out_y) <= 0.5 * radius)
    out_x[ok], out_y[ok], out_r[ok] = fx[ok], fy[ok], fr[ok]
    return out_x, out_y, out_r, ok
