"""Numba kernels of ball detection: fixed-radius gradient Hough voting, dominant-channel gradients.

Private to ``molt_core.detect``: the public wrapper checks shapes and dtypes and allocates the
output; the kernels see only contiguous arrays. ``tests/molt_core/detect/test_balls.py`` compares
them with the NumPy references below.
"""
import numpy as np
from numba import njit

__all__ = ["hough_votes", "hough_votes_reference", "dominant_gradient", "dominant_gradient_reference"]


@njit(cache=True, nogil=True)
def _vote_kernel(pts: np.ndarray, radii: np.ndarray, acc: np.ndarray) -> None:  # pragma: no cover - compiled
    """pts: (N, 5) float32 rows (x, y, ux, uy, weight); radii: (R,) float32; acc: (h, w) float32.

    Each edge point votes, for every radius and both polarities, at x +/- r * u with a
    bilinear splat so that the accumulator keeps sub-pixel information.
    """
    h, w = acc.shape
    for k in range(pts.shape[0]):
        x = pts[k, 0]
        y = pts[k, 1]
        ux = pts[k, 2]
        uy = pts[k, 3]
        wt = pts[k, 4]
        for j in range(radii.shape[0]):
            r = radii[j]
            for s in (-1.0, 1.0):
                cx = x + s * r * ux
                cy = y + s * r * uy
                if cx < 0.0 or cy < 0.0 or cx > w - 1.0 or cy > h - 1.0:
                    continue
                x0 = int(cx)
                y0 = int(cy)
                fx = cx - x0
                fy = cy - y0
                x1 = min(x0 + 1, w - 1)
                y1 = min(y0 + 1, h - 1)
                acc[y0, x0] += wt * (1.0 - fx) * (1.0 - fy)
                acc[y0, x1] += wt * fx * (1.0 - fy)
                acc[y1, x0] += wt * (1.0 - fx) * fy
                acc[y1, x1] += wt * fx * fy


def hough_votes(pts: np.ndarray, radii: np.ndarray, shape: tuple) -> np.ndarray:
    """Accumulator of circle-centre votes.

    pts: (N, 5) float rows (x_px, y_px, ux, uy, weight) of edge points with unit gradient
    direction (ux, uy); radii: (R,) float px; shape: (h, w). Returns (h, w) float32.
    """
    p = np.ascontiguousarray(np.asarray(pts, dtype=np.float32).reshape(-1, 5))
    r = np.ascontiguousarray(np.asarray(radii, dtype=np.float32).ravel())
    h, w = int(shape[0]), int(shape[1])
    if h < 2 or w < 2:
        raise ValueError(f"hough_votes: shape {shape} must be at least 2x2")
    if not np.all(np.isfinite(p)):
        raise ValueError("hough_votes: pts contain NaN or infinity")
    acc = np.zeros((h, w), np.float32)
    if len(p) and len(r):
        _vote_kernel(p, r, acc)
    return acc


def hough_votes_reference(pts: np.ndarray, radii: np.ndarray, shape: tuple) -> np.ndarray:
    """Slow, obvious NumPy version of ``hough_votes`` (for tests)."""
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 5)
    h, w = int(shape[0]), int(shape[1])
    acc = np.zeros((h, w), np.float64)
    for r in np.asarray(radii, dtype=np.float64).ravel():
        for s in (-1.0, 1.0):
            cx = p[:, 0] + s * r * p[:, 2]
            cy = p[:, 1] + s * r * p[:, 3]
            ok = (cx >= 0) & (cy >= 0) & (cx <= w - 1) & (cy <= h - 1)
            cx, cy, wt = cx[ok], cy[ok], p[ok, 4]
            x0 = np.floor(cx).astype(int)
            y0 = np.floor(cy).astype(int)
            fx, fy = cx - x0, cy - y0
            x1 = np.minimum(x0 + 1, w - 1)
            y1 = np.minimum(y0 + 1, h - 1)
            np.add.at(acc, (y0, x0), wt * (1 - fx) * (1 - fy))
            np.add.at(acc, (y0, x1), wt * fx * (1 - fy))
            np.add.at(acc, (y1, x0), wt * (1 - fx) * fy)
            np.add.at(acc, (y1, x1), wt * fx * fy)
    return acc.astype(np.float32)


@njit(cache=True, nogil=True)
def _dominant_kernel(gx3: np.ndarray, gy3: np.ndarray, gx: np.ndarray, gy: np.ndarray) -> None:  # pragma: no cover
    h, w, c = gx3.shape
    for y in range(h):
        for x in range(w):
            best = -1.0
            for k in range(c):
                m = gx3[y, x, k] * gx3[y, x, k] + gy3[y, x, k] * gy3[y, x, k]
                if m > best:
                    best = m
                    gx[y, x] = gx3[y, x, k]
                    gy[y, x] = gy3[y, x, k]


def dominant_gradient(gx3: np.ndarray, gy3: np.ndarray):
    """Per pixel, the gradient (gx, gy) of the channel where it is largest.

    gx3, gy3: (h, w, C) float32 per-channel gradients. Returns gx, gy: (h, w) float32.
    Ties go to the first channel.
    """
    a = np.ascontiguousarray(gx3, dtype=np.float32)
    b = np.ascontiguousarray(gy3, dtype=np.float32)
    if a.shape != b.shape or a.ndim != 3:
        raise ValueError(f"dominant_gradient: gx3 {a.shape} and gy3 {b.shape} must be the same (h, w, C)")
    gx = np.zeros(a.shape[:2], np.float32)
    gy = np.zeros(a.shape[:2], np.float32)
    if a.size:
        _dominant_kernel(a, b, gx, gy)
    return gx, gy


def dominant_gradient_reference(gx3: np.ndarray, gy3: np.ndarray):
    """NumPy version of ``dominant_gradient`` (for tests)."""
    k = np.argmax(gx3 * gx3 + gy3 * gy3, axis=2)[..., None]
    return np.take_along_axis(gx3, k, axis=2)[..., 0], np.take_along_axis(gy3, k, axis=2)[..., 0]
