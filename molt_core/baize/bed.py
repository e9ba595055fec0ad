"""From the seen cushion noses to the baize plane: the perspective of a raised edge.

The playing area's edge is the cushion nose, ``cushion_height_mm`` above the bed. Seen by a
camera ``camera_height_mm`` above the bed, a point at that height lies further from the nadir
(taken at the image centre: an overhead camera, tilted by a degree or two at most) than its
foot on the bed, by the factor H / (H - h). Between the foot and the nose's image the camera
sees the bed under the nose's overhang and the undercut cushion face: a dark band, as wide as
the side's distance from the nadir times h / (H - h) (5 px on the short sides of a 640 px frame
of a 1.85 m camera, 2-3 px on the long sides). The geometry maps the bed plane (the pipeline
removes the ball's own height from that plane), so its corners are the band's inner edge, the
nose's foot; the nose is the edge most often found (lit cushion against the band), its foot
lies a known distance inside it.

Pixel coordinates follow ``molt_core.geometry``.
"""
from typing import Tuple

import cv2
import numpy as np

from molt_core.baize.refine import colour_gradients, fit_line

__all__ = ["band_side", "snap_to_falling_edges", "to_bed_plane"]

# The band must be darker than the cloth and the cushion top beside it by this fraction of
# their brightness for a side to be told nose from foot (JPEG noise and the cloth's texture
# stay under 2 % in a 64-sample median).
MIN_BAND_DEPTH = 0.04


def _profile(blurred: np.ndarray, p0: np.ndarray, p1: np.ndarray, n: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """(S,) median grey (sum of channels) across the side p0-p1 at ``offsets`` along ``n``,
    over the middle 70 % of the side (pockets and jaws sit at its ends)."""
    t = np.linspace(0.15, 0.85, 64)
    pts = p0[None, :] + t[:, None] * (p1 - p0)[None, :]
    xs = (pts[:, 0][:, None] + offsets[None, :] * n[0]).astype(np.float32)
    ys = (pts[:, 1][:, None] + offsets[None, :] * n[1]).astype(np.float32)
    v = cv2.remap(blurred, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.median(v.sum(axis=2), axis=0)


def band_side(blurred: np.ndarray, p0: np.ndarray, p1: np.ndarray, n_out: np.ndarray, band_px: float) -> int:
    """Which side of the edge p0-p1 the nose's dark band lies on: -1 inside (the edge is the
    nose: its foot is ``band_px`` further in), +1 outside (the edge is the foot), 0 when no
    band is seen (too narrow, or no darker strip within reach).

    blurred: (h, w, 3) float32 frame. n_out: unit normal pointing away from the baize.
    The darkest point of the profile within band_px + 1.5 px of the edge is the band's middle;
    it counts only when darker, by ``MIN_BAND_DEPTH``, than the cloth inside and the cushion
    top outside (each taken beyond the band's reach on its side)."""
    reach = band_px + 1.5
    step = 0.25
    offsets = np.arange(-reach - 3.0, reach + 3.0 + step / 2, step)
    prof = _profile(blurred, p0, p1, n_out, offsets)
    near = np.abs(offsets) <= reach
    k = int(np.argmin(np.where(near, prof, np.inf)))
    lo = float(np.median(prof[offsets <= -reach]))
    hi = float(np.median(prof[offsets >= reach]))
    depth = min(lo, hi) - float(prof[k])
    if depth < MIN_BAND_DEPTH * max(lo, hi, 1.0):
        return 0
    if abs(offsets[k]) < 0.25:
        return 0  # the dip sits on the edge itself: a thin line, not a band on one side
    return -1 if offsets[k] < 0.0 else 1


def _shift(corners: np.ndarray, i: int, by: np.ndarray) -> np.ndarray:
    """Move side i (corners i, i+1) by ``by`` and re-intersect it with its neighbours."""
    c = corners.copy()
    j = (i + 1) % 4
    p, u = c[i] + by, c[j] - c[i]
    for k, (a, b) in ((i, ((i - 1) % 4, i)), (j, (j, (j + 1) % 4))):
        q, v = c[a], c[b] - c[a]
        m = np.column_stack([u, -v])
        if abs(np.linalg.det(m)) < 1e-9:
            continue
        t = np.linalg.solve(m, q - p)
        c[k] = p + t[0] * u
    return c


def to_bed_plane(frame_bgr: np.ndarray, corners_px: np.ndarray, rise: float) -> Tuple[np.ndarray, int]:
    """Move every side that is a seen cushion nose onto its foot on the bed.

    frame_bgr: (h, w, 3) uint8. corners_px: (4, 2) float, around the quadrilateral, on
    edges (refined). rise: cushion_height_mm / camera_height_mm, in [0, 0.5). A side whose
    dark band lies inside it is the nose, and is moved inwards by its distance from the image
    centre times rise (the homothety about the nadir that takes the nose's image to its foot's);
    a side with the band outside is already the foot; a side with no band seen is left.
    Returns ((4, 2) float64 corners, the number of sides moved).
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2).copy()
    if not (0.0 <= rise < 0.5):
        raise ValueError(f"rise={rise} (cushion height / camera height) must be in [0, 0.5)")
    if rise == 0.0:
        return c, 0
    h, w = frame_bgr.shape[:2]
    nadir = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    centre = c.mean(axis=0)
    blurred = cv2.GaussianBlur(frame_bgr.astype(np.float32), (0, 0), 0.7)
    out = c.copy()
    moved = 0
    for i in range(4):
        p0, p1 = c[i], c[(i + 1) % 4]
        u = (p1 - p0) / max(float(np.linalg.norm(p1 - p0)), 1e-9)
        n = np.array([-u[1], u[0]])
        if n @ (p0 - centre) < 0:
            n = -n
        dist = float((p0 - nadir) @ n)  # the side's distance from the nadir, outwards
        band = max(dist, 0.0) * rise / (1.0 - rise)
        if band < 0.5:
            continue
        if band_side(blurred, p0, p1, n, band) < 0:
            out = _shift(out, i, -dist * rise * n)
            moved += 1
    return out, moved


def _falling_points(gx: np.ndarray, gy: np.ndarray, p0: np.ndarray, p1: np.ndarray, n_out: np.ndarray,
                    window_px: float, step_px: float = 2.0, end_margin: float = 0.07) -> np.ndarray:
    """Sub-pixel points (K, 2) where the frame darkens most steeply going outwards, within
    +-window_px of the segment p0-p1: per sample, the largest fall over the colour channels
    (rises score nothing), its peak refined with a parabola; weak peaks (under 35 % of the upper
    quartile) and peaks at the window's ends are dropped."""
    d = p1 - p0
    length = float(np.hypot(*d))
    if length < 8.0:
        return np.zeros((0, 2))
    k = max(8, int(length * (1.0 - 2.0 * end_margin) / step_px))
    t = np.linspace(end_margin, 1.0 - end_margin, k)
    pts = p0[None, :] + t[:, None] * d[None, :]
    step = 0.25
    offsets = np.arange(-window_px, window_px + step / 2, step)
    xs = (pts[:, 0][:, None] + offsets[None, :] * n_out[0]).astype(np.float32)
    ys = (pts[:, 1][:, None] + offsets[None, :] * n_out[1]).astype(np.float32)
    sx = cv2.remap(gx, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    sy = cv2.remap(gy, xs, ys, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    prof = np.maximum(-(sx * n_out[0] + sy * n_out[1]), 0.0).max(axis=2)  # (K, S)
    peak = np.argmax(prof, axis=1)
    strength = prof[np.arange(k), peak]
    ok = (peak > 0) & (peak < len(offsets) - 1) & (strength > 0.0)
    if not np.any(ok):
        return np.zeros((0, 2))
    ok &= strength >= 0.35 * np.percentile(strength[ok], 75)
    idx = np.nonzero(ok)[0]
    pk = peak[idx]
    ym, y0, yp = prof[idx, pk - 1], prof[idx, pk], prof[idx, pk + 1]
    denom = ym - 2.0 * y0 + yp
    safe = np.where(np.abs(denom) > 1e-9, denom, 1.0)
    frac = np.where(np.abs(denom) > 1e-9, 0.5 * (ym - yp) / safe, 0.0)
    off = offsets[pk] + np.clip(frac, -0.5, 0.5) * step
    return pts[idx] + off[:, None] * n_out[None, :]


def snap_to_falling_edges(frame_bgr: np.ndarray, corners_px: np.ndarray, window_px: float = 2.0) -> np.ndarray:
    """Fit every side of a quadrilateral to the edge where the cloth darkens going outwards.

    The foot of a cushion nose is a fall (lit cloth into the band); the nose a few pixels out is
    a rise (band onto the lit cushion top). A fit that takes the strongest edge of either sign
    mixes the two where the lamps favour one along part of a side and the other elsewhere, and
    tilts the side (up to 5 px at a corner on the independent renders). Each side is refitted
    to the falls only, within +-window_px; a side with too few falls, or whose fit moves a corner
    by more than twice the window, keeps its line. corners_px: (4, 2) around the quadrilateral.
    Returns (4, 2) float64 corners.
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    gx, gy = colour_gradients(frame_bgr)
    centre = c.mean(axis=0)
    lines = []
    for i in range(4):
        p0, p1 = c[i], c[(i + 1) % 4]
        u = (p1 - p0) / max(float(np.linalg.norm(p1 - p0)), 1e-9)
        n = np.array([-u[1], u[0]])
        if n @ (p0 - centre) < 0:
            n = -n
        fit = fit_line(_falling_points(gx, gy, p0, p1, n, window_px))
        lines.append((p0, u) if fit is None else (fit[0], fit[1]))
    out = c.copy()
    for i in range(4):
        (p, u), (q, v) = lines[(i - 1) % 4], lines[i]
        m = np.column_stack([u, -v])
        if abs(np.linalg.det(m)) < 1e-9:
            continue
        x = p + np.linalg.solve(m, q - p)[0] * u
        if np.linalg.norm(x - c[i]) <= 2.0 * window_px:
            out[i] = x
    return out
