"""Sub-pixel refinement of a baize quadrilateral: fit each side to its edge at full resolution.

Each side is sampled at regular steps away from the corners (where pockets cut the
cushions); at every sample the gradient across the side is profiled over a short window,
its peak located to a fraction of a pixel, and a straight line fitted to the peaks with
outliers (balls against the cushion, pocket jaws) rejected. Corners are the intersections
of adjacent fitted sides.
"""
from typing import Optional, Tuple

import cv2
import numpy as np

__all__ = ["refine_corners", "fit_side", "fit_line", "side_edge_points", "colour_gradients", "expand_over_shadow"]


def colour_gradients(frame_bgr: np.ndarray, sigma_px: float = 1.0) -> Tuple[np.ndarray, np.ndarray]:
    """Per-channel Sobel gradients of a lightly blurred BGR frame.

    Returns gx, gy: (h, w, 3) float32, intensity units per pixel.
    """
    blurred = cv2.GaussianBlur(frame_bgr.astype(np.float32), (0, 0), sigma_px)
    gx = cv2.Sobel(blurred, cv2.CV_32F, 1, 0, ksize=3) / 8.0
    gy = cv2.Sobel(blurred, cv2.CV_32F, 0, 1, ksize=3) / 8.0
    return gx, gy


def _profiles(gx: np.ndarray, gy: np.ndarray, pts: np.ndarray, normal: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(K, S) strength of the gradient across the side: max over channels of |g . n|."""
    xs = (pts[:, 0][:, None] + offsets[None, :] * normal[0]).astype(np.float32)
    ys = (pts[:, 1][:, None] + offsets[None, :] * normal[1]).astype(np.float32)
    sx = cv2.remap(gx, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    sy = cv2.remap(gy, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    along = np.abs(sx * normal[0] + sy * normal[1])  # (K, S, 3)
    return along.max(axis=2)


def side_edge_points(gx: np.ndarray, gy: np.ndarray, p0: np.ndarray, p1: np.ndarray, window_px: float,
                     end_margin: float = 0.07, step_px: float = 2.0) -> np.ndarray:
    """Sub-pixel points (K, 2) of the edge running near the segment p0-p1 (pixels).

    Every ``step_px`` along the segment (away from its ends) the gradient across it is
    profiled over +-window_px; its peak, refined with a parabola, is an edge point. Weak
    peaks (below 35 % of the upper quartile) and peaks at the window's ends are dropped.
    """
    d = p1 - p0
    length = float(np.hypot(*d))
    if length < 8.0:
        return np.zeros((0, 2))
    u = d / length
    n = np.array([-u[1], u[0]])
    k = max(8, int(length * (1.0 - 2.0 * end_margin) / step_px))
    t = np.linspace(end_margin, 1.0 - end_margin, k)
    pts = p0[None, :] + t[:, None] * d[None, :]
    step = 0.25
    offsets = np.arange(-window_px, window_px + step / 2, step)
    prof = _profiles(gx, gy, pts, n, offsets)
    peak = np.argmax(prof, axis=1)
    interior = (peak > 0) & (peak < len(offsets) - 1)
    strength = prof[np.arange(k), peak]
    ok = interior & (strength >= 0.35 * np.percentile(strength, 75))
    idx = np.nonzero(ok)[0]
    pk = peak[idx]
    ym, y0, yp = prof[idx, pk - 1], prof[idx, pk], prof[idx, pk + 1]
    denom = ym - 2.0 * y0 + yp
    frac = np.where(np.abs(denom) > 1e-9, 0.5 * (ym - yp) / np.where(np.abs(denom) > 1e-9, denom, 1.0), 0.0)
    s = offsets[pk] + np.clip(frac, -0.5, 0.5) * step
    return pts[idx] + s[:, None] * n[None, :]


def fit_line(points: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray, float, np.ndarray]]:
    """Robust total-least-squares line through (K, 2) points: (point, unit direction,
    rms_px of the inliers, inlier mask); None with fewer than 6 points left."""
    keep = np.ones(len(points), bool)
    if len(points) < 6:
        return None
    centre, direction = points.mean(axis=0), np.array([1.0, 0.0])
    for _ in range(4):
        if np.count_nonzero(keep) < 6:
            return None
        q = points[keep]
        centre = q.mean(axis=0)
        _, _, vt = np.linalg.svd(q - centre, full_matrices=False)
        direction = vt[0]
        normal = np.array([-direction[1], direction[0]])
        res = (points - centre) @ normal
        mad = 1.4826 * np.median(np.abs(res[keep]))
        keep = np.abs(res) <= max(0.5, 3.0 * mad)
    normal = np.array([-direction[1], direction[0]])
    res = (points[keep] - centre) @ normal
    return centre, direction, float(np.sqrt(np.mean(res ** 2))) if len(res) else 0.0, keep


def fit_side(gx: np.ndarray, gy: np.ndarray, p0: np.ndarray, p1: np.ndarray, window_px: float,
             end_margin: float = 0.07, step_px: float = 2.0) -> Optional[Tuple[np.ndarray, np.ndarray, float, int]]:
    """Best straight line through the edge near the segment p0-p1 (pixels).

    Returns (point, direction, rms_px, n_inliers) with ``point`` on the line and a unit
    ``direction`` pointing from p0 towards p1, or None when too few edge samples were found.
    """
    fit = fit_line(side_edge_points(gx, gy, p0, p1, window_px, end_margin, step_px))
    if fit is None:
        return None
    centre, direction, rms, keep = fit
    if direction @ (p1 - p0) < 0:
        direction = -direction
    return centre, direction, rms, int(np.count_nonzero(keep))


def _intersect(p: np.ndarray, u: np.ndarray, q: np.ndarray, v: np.ndarray) -> Optional[np.ndarray]:
    a = np.column_stack([u, -v])
    if abs(np.linalg.det(a)) < 1e-9:
        return None
    t = np.linalg.solve(a, q - p)
    return p + t[0] * u


def refine_corners(frame_bgr: np.ndarray, corners_px: np.ndarray, window_px: float = 4.0,
                   gradients: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> Tuple[np.ndarray, float]:
    """Refine four corners (pixels, in order around the quadrilateral) to sub-pixel accuracy.

    frame_bgr: (h, w, 3) uint8. corners_px: (4, 2) float. window_px: how far (px) across
    each side the edge is searched. Returns (corners (4, 2) float64, rms residual px of the
    side fits). A side whose edge cannot be fitted, or a refined corner that moved more
    than twice the window, keeps the unrefined geometry (and counts as a 2 px residual).
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    gx, gy = gradients if gradients is not None else colour_gradients(frame_bgr)
    sides = []
    residuals = []
    for i in range(4):
        fit = fit_side(gx, gy, c[i], c[(i + 1) % 4], window_px)
        if fit is None:
            u = c[(i + 1) % 4] - c[i]
            sides.append((c[i], u / np.linalg.norm(u)))
            residuals.append(2.0)
        else:
            sides.append((fit[0], fit[1]))
            residuals.append(fit[2])
    out = c.copy()
    for i in range(4):
        prev_p, prev_u = sides[(i - 1) % 4]
        p, u = sides[i]
        x = _intersect(prev_p, prev_u, p, u)
        if x is not None and np.linalg.norm(x - c[i]) <= 2.0 * window_px:
            out[i] = x
    return out, float(np.sqrt(np.mean(np.square(residuals))))


def _shift_side(corners: np.ndarray, i: int, by: np.ndarray) -> np.ndarray:
    """Move side i (corners i, i+1) by the vector ``by`` and re-intersect it with its neighbours."""
    c = corners.copy()
    j = (i + 1) % 4
    p, u = c[i] + by, c[j] - c[i]
    for k, (a, b) in ((i, ((i - 1) % 4, i)), (j, (j, (j + 1) % 4))):
        q, v = c[a], c[b] - c[a]
        x = _intersect(p, u, q, v)
        if x is not None:
            c[k] = x
    return c


MAX_CLOTH_CHROMA_L1 = 0.15  # cloth and the cloth-covered cushion, in and out of shadow: <= 0.10 on the real rig


def expand_over_shadow(frame_bgr: np.ndarray, corners_px: np.ndarray, max_band_frac: float,
                       size_mm: Optional[Tuple[float, float]] = None,
                       expected_px_per_mm: Optional[float] = None) -> np.ndarray:
    """Move each side outwards across a shadow band onto the cushion nose.

    Under ceiling lights the cushion's overhang throws a narrow dark band onto the baize just
    inside the nose; its inner edge is a straight line parallel to the nose, a line that fits
    the baize's shape almost as well as the nose does. The band is cloth, so the playing area
    goes on to its outer edge, where the lit cushion begins. A side is moved out to the next
    edge when that edge lies within ``max_band_frac`` of the short side, the band between is
    clearly darker (by 12 %) than the baize inside, and beyond the edge lies a cushion: either
    the edge climbs out of the band (the lit cushion is brighter than the band in the colour
    channel that makes the edge: in shadow a blue-green cloth loses most of its red), or it
    falls into a darker cushion covered in the same cloth (chromaticity within
    ``MAX_CLOTH_CHROMA_L1`` of the cloth inside), not into a rail's wood. A side already on the
    nose is not moved: beyond it lies the cushion, then the rail edge, past the reach on a real
    table. corners_px: (4, 2) around the quad, ideally already
    refined onto their edges, ordered as ``order_corners`` does (sides 0 and 2 the long ones).

    The same picture (cloth, a dark strip, a lit cushion top) is also what a cushion's shadowed
    face looks like between the cloth and the cushion top when the camera sees it (the
    simulator draws it so). When ``expected_px_per_mm`` (and ``size_mm``, length >= width) is
    given, the scale decides, as it does between twin rectangles in ``find_baize``: a side is
    moved only when that brings its axis' px/mm closer to the expected one. Returns (4, 2)
    float64 corners.
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2).copy()
    if max_band_frac <= 0.0:
        return c
    sides = np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)
    reach = max_band_frac * min(sides[0] + sides[2], sides[1] + sides[3]) / 2.0
    if reach < 3.0:
        return c
    centre = c.mean(axis=0)
    step = 0.5
    offsets = np.arange(-3.0 * reach, reach + 3.0 + step / 2, step)
    t = np.linspace(0.15, 0.85, 64)
    # One remap per side over a blurred float copy of only the pixels the profiles touch.
    x0 = int(max(0, np.floor(c[:, 0].min() - reach - 8)))
    y0 = int(max(0, np.floor(c[:, 1].min() - reach - 8)))
    x1 = int(min(frame_bgr.shape[1], np.ceil(c[:, 0].max() + reach + 8) + 1))
    y1 = int(min(frame_bgr.shape[0], np.ceil(c[:, 1].max() + reach + 8) + 1))
    out = c.copy()
    inner = offsets <= -3.0
    beyond = (offsets >= 3.0) & (offsets <= reach)
    near = np.abs(offsets) <= 2.0
    for i in range(4):
        p0, p1 = c[i], c[(i + 1) % 4]
        u = (p1 - p0) / np.linalg.norm(p1 - p0)
        n = np.array([-u[1], u[0]])
        if n @ (p0 - centre) < 0:
            n = -n  # outwards
        pts = p0[None, :] + t[:, None] * (p1 - p0)[None, :]
        # Sample only the middle of the side (pockets and jaws sit at its ends).
        xs = (pts[:, 0][:, None] + offsets[None, :] * n[0] - x0).astype(np.float32)
        ys = (pts[:, 1][:, None] + offsets[None, :] * n[1] - y0).astype(np.float32)
        if i == 0:
            blurred = cv2.GaussianBlur(frame_bgr[y0:y1, x0:x1].astype(np.float32), (0, 0), 1.0)
        # (S, 3) median colour profile across the side
        prof = np.median(cv2.remap(blurred, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE), axis=0)
        grey = prof.mean(axis=1)
        grad_c = np.gradient(prof, step, axis=0)  # (S, 3) signed, outwards
        grad = np.abs(grad_c).max(axis=1)
        at_side = grad[near].max()
        k = int(np.argmax(np.where(beyond, grad, -1.0)))
        # A real edge: a local maximum inside the reach, not the slope towards one beyond it.
        # The nose is rounded: its edge is a soft ramp, weaker per pixel than the band's sharp inner edge.
        if grad[k] < 0.25 * at_side or not (beyond[k - 1] and beyond[k + 1]) or grad[k] < max(grad[k - 1], grad[k + 1]):
            continue
        ch = int(np.argmax(np.abs(grad_c[k])))
        lo, hi = max(0, k - 6), min(len(prof) - 1, k + 6)  # +-3 px
        j0, j1 = int(np.argmin(np.abs(offsets + 2.0))), int(np.argmin(np.abs(offsets - 2.0)))
        step_ch = prof[hi, ch] - prof[lo, ch]
        if abs(step_ch) < max(8.0, 0.4 * float(np.abs(prof[j1] - prof[j0]).max())):
            continue  # too weak to be the nose
        if step_ch < 0.0:
            # Falling into something darker: the nose only if the cushion beyond is covered in
            # the same cloth (the same chromaticity as inside), not a rail's wood or a pocket.
            beyond_sel = (offsets >= offsets[k] + 2.0) & (offsets <= offsets[k] + 6.0)
            if not np.any(beyond_sel):
                continue
            chroma_in = prof[inner].mean(axis=0) / max(float(prof[inner].mean(axis=0).sum()), 1e-6)
            chroma_out = prof[beyond_sel].mean(axis=0) / max(float(prof[beyond_sel].mean(axis=0).sum()), 1e-6)
            if float(np.abs(chroma_in - chroma_out).sum()) > MAX_CLOTH_CHROMA_L1:
                continue
        band_sel = (offsets >= 1.0) & (offsets <= offsets[k] - 1.0)
        if not np.any(band_sel):
            continue
        if float(np.mean(grey[band_sel])) > 0.88 * float(np.mean(grey[inner])):
            continue
        moved = _shift_side(out, i, offsets[k] * n)
        if expected_px_per_mm is None or size_mm is None:
            out = moved
        elif _axis_scale_error(moved, i, size_mm, expected_px_per_mm) < _axis_scale_error(out, i, size_mm,
                                                                                          expected_px_per_mm):
            out = moved
    return out


def _axis_scale_error(corners: np.ndarray, side: int, size_mm: Tuple[float, float], expected_px_per_mm: float) -> float:
    """|log(px/mm / expected)| across the axis that moving ``side`` changes: the distance between
    the long sides 0 and 2 (the width) or between the short sides 1 and 3 (the length)."""
    lengths = np.linalg.norm(corners - np.roll(corners, -1, axis=0), axis=1)
    if side in (0, 2):
        ppm = (lengths[1] + lengths[3]) / 2.0 / float(size_mm[1])
    else:
        ppm = (lengths[0] + lengths[2]) / 2.0 / float(size_mm[0])
    return abs(float(np.log(ppm / expected_px_per_mm)))
