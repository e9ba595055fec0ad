"""Straight lines for baize segmentation: edges, Hough lines, refits and symmetric pairs.

Work-image pixels throughout; a line is a row (rho, theta, weight) with
x cos(theta) + y sin(theta) = rho (OpenCV's convention). Used by ``molt_core.baize``.
"""
from typing import List, Tuple

import cv2
import numpy as np

__all__ = ["edge_map", "side_support"]


def edge_map(frame_bgr: np.ndarray, low: float, high: float) -> Tuple[np.ndarray, np.ndarray]:
    """Edges of a BGR frame and their gradient directions.

    Returns (edges, angle): (h, w) uint8, 255 on edges (Canny on each blurred colour channel,
    OR-ed), and (h, w) float32 gradient direction in radians, taken from the channel with the
    strongest Sobel gradient at each pixel. Using every channel keeps the method independent
    of the baize colour: a red rail on a green cloth and a grey cushion on a blue cloth both
    give an edge in some channel.
    """
    blurred = cv2.GaussianBlur(frame_bgr, (5, 5), 0)
    edges = np.zeros(frame_bgr.shape[:2], np.uint8)
    best = np.full(frame_bgr.shape[:2], -1.0, np.float32)
    angle = np.zeros(frame_bgr.shape[:2], np.float32)
    for channel in cv2.split(blurred):
        edges |= cv2.Canny(channel, low, high, L2gradient=True)
        gx = cv2.Sobel(channel, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(channel, cv2.CV_32F, 0, 1, ksize=3)
        mag = gx * gx + gy * gy
        better = mag > best
        best = np.where(better, mag, best)
        angle = np.where(better, np.arctan2(gy, gx), angle)
    return edges, angle


def oriented(edges: np.ndarray, angle: np.ndarray, theta: float, tol_deg: float = 15.0,
              dilate: bool = True) -> np.ndarray:
    """(h, w) uint8 map (dilated 3x3 unless told not to) of the edges whose gradient lies
    within tol_deg of the normal direction theta (either sign)."""
    d = np.abs(np.mod(angle - theta + np.pi / 2.0, np.pi) - np.pi / 2.0)
    m = np.where((edges > 0) & (d <= np.deg2rad(tol_deg)), 255, 0).astype(np.uint8)
    return cv2.dilate(m, np.ones((3, 3), np.uint8)) if dilate else m


def refit_lines(lines: np.ndarray, edges_oriented: np.ndarray, band_px: float = 3.5) -> np.ndarray:
    """Least-squares refits of (rho, theta, support) lines on thin oriented edge pixels.

    A Hough peak on dilated edges may stand for two parallel edges a pixel or two apart (the
    two sides of a thin dark line along the noses): the edge pixels within ``band_px`` are
    histogrammed by distance from the line and every well-populated peak gets its own line,
    fitted to the pixels within 0.75 px of it. A fit that turns by more than half a degree
    (pixels of edges crossing this direction, not a line along it) is dropped, and so is a
    Hough line left with no fit (it cut across edges rather than ran along one). Returns
    (K, 3) lines.
    """
    ys, xs = np.nonzero(edges_oriented)
    pts = np.column_stack([xs, ys]).astype(np.float64)
    out: List[np.ndarray] = []
    bins = np.arange(-band_px, band_px + 0.25, 0.5)
    centres = (bins[:-1] + bins[1:]) / 2.0
    max_sin = np.sin(np.deg2rad(0.5))
    for rho, theta, votes in lines:
        n = np.array([np.cos(theta), np.sin(theta)])
        d = pts @ n - rho
        near = np.abs(d) <= band_px
        if np.count_nonzero(near) < 20:
            continue
        hist = np.convolve(np.histogram(d[near], bins=bins)[0], [1, 2, 1], mode="same")
        peaks = [k for k in range(len(hist)) if hist[k] > 0 and hist[k] >= hist[max(k - 1, 0)]
                 and hist[k] >= hist[min(k + 1, len(hist) - 1)]]
        top = max(hist[k] for k in peaks)
        for k in sorted(peaks, key=lambda k: -hist[k]):
            if hist[k] < max(40, 0.3 * top):
                break
            nk, rk = n.copy(), rho + centres[k]
            sel = np.abs(pts @ nk - rk) <= 0.75
            for _ in range(2):
                if np.count_nonzero(sel) < 20:
                    break
                q = pts[sel]
                c = q.mean(axis=0)
                _, _, vt = np.linalg.svd(q - c, full_matrices=False)
                n_new = np.array([-vt[0, 1], vt[0, 0]])
                nk = n_new if n_new @ n >= 0 else -n_new
                rk = float(c @ nk)
                sel = np.abs(pts @ nk - rk) <= 0.75
            if np.count_nonzero(sel) < 20 or abs(nk[0] * n[1] - nk[1] * n[0]) > max_sin:
                continue
            if not _runs_along(pts[sel], nk):
                continue
            out.append(np.array([rk, float(np.arctan2(nk[1], nk[0])), votes]))
    return np.array(out).reshape(-1, 3)


def _runs_along(q: np.ndarray, n: np.ndarray, chunk_px: float = 60.0, max_deg: float = 0.75) -> bool:
    """True when the pixels q (K, 2) near a line of normal n run along it: cut into chunks
    along the line, each chunk's own direction agrees with the line's. A line that cuts
    across a band of parallel edges at a slant collects short pieces of those edges, each
    running at the edges' angle, not the line's."""
    u = np.array([-n[1], n[0]])
    t = q @ u
    k = np.floor((t - t.min()) / chunk_px).astype(int)
    dev = []
    for c in np.unique(k):
        p = q[k == c]
        if len(p) < 15:
            continue
        p = p - p.mean(axis=0)
        _, _, vt = np.linalg.svd(p, full_matrices=False)
        dev.append(abs(vt[0, 0] * u[1] - vt[0, 1] * u[0]))
    return bool(dev) and float(np.median(dev)) <= np.sin(np.deg2rad(max_deg))


def line_support(oriented: np.ndarray, lines: np.ndarray) -> np.ndarray:
    """(N,) number of 1 px steps along each line, inside the image, that lie on an oriented edge."""
    h, w = oriented.shape
    out = np.zeros(len(lines))
    n_steps = int(np.hypot(w, h)) + 1
    t = np.arange(-n_steps / 2.0, n_steps / 2.0)
    for k, (rho, theta, _) in enumerate(lines):
        c, s_ = np.cos(theta), np.sin(theta)
        x = rho * c - t * s_
        y = rho * s_ + t * c
        ok = (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
        xi, yi = np.round(x[ok]).astype(int), np.round(y[ok]).astype(int)
        out[k] = float(np.count_nonzero(oriented[yi, xi]))
    return out


def strong_lines(edges_dilated: np.ndarray, max_lines: int) -> np.ndarray:
    """(N, 3) float64 rows (rho, theta, votes) of distinct straight lines, strongest first.

    Near-duplicates (the dilated edge of one border gives a bundle of Hough peaks) are
    suppressed by comparing direction and position at the image centre.
    """
    h, w = edges_dilated.shape
    threshold = max(20, int(0.2 * min(h, w)))
    lines = cv2.HoughLinesWithAccumulator(edges_dilated, 1, np.pi / 720.0, threshold)
    if lines is None or len(lines) == 0:
        return np.zeros((0, 3))
    lines = lines.reshape(-1, 3).astype(np.float64)
    lines = lines[np.argsort(-lines[:, 2], kind="stable")][:800]
    normals = np.column_stack([np.cos(lines[:, 1]), np.sin(lines[:, 1])])
    centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    dist = normals @ centre - lines[:, 0]  # signed distance of the centre from each line
    cos_tol = np.cos(np.deg2rad(2.0))
    alive = np.ones(len(lines), bool)
    kept: List[int] = []
    for k in range(len(lines)):
        if not alive[k]:
            continue
        kept.append(k)
        if len(kept) >= max_lines:
            break
        c = normals[k + 1:] @ normals[k]
        dup = (np.abs(c) >= cos_tol) & (np.abs(dist[k + 1:] - np.sign(c) * dist[k]) < 3.0)
        alive[k + 1:] &= ~dup
    return lines[kept]


def families(lines: np.ndarray, tol_deg: float) -> Tuple[np.ndarray, np.ndarray]:
    """Split lines into two roughly perpendicular families around the dominant direction."""
    ang = np.mod(lines[:, 1], np.pi / 2.0)
    bins = np.linspace(0.0, np.pi / 2.0, 91)
    hist, _ = np.histogram(ang, bins=bins, weights=lines[:, 2])
    hist = hist + np.roll(hist, 1) + np.roll(hist, -1)  # circular smoothing (period pi/2)
    theta0 = (bins[int(np.argmax(hist))] + bins[1] / 2.0)
    tol = np.deg2rad(tol_deg)

    def near(t: float) -> np.ndarray:
        d = np.abs(np.mod(lines[:, 1] - t + np.pi / 2.0, np.pi) - np.pi / 2.0)
        return np.nonzero(d <= tol)[0]

    return near(theta0), near(theta0 + np.pi / 2.0)


def intersections(la: np.ndarray, lb: np.ndarray) -> np.ndarray:
    """(len(la), len(lb), 2) intersection points of (rho, theta) lines; NaN where parallel."""
    ca, sa = np.cos(la[:, 1])[:, None], np.sin(la[:, 1])[:, None]
    cb, sb = np.cos(lb[:, 1])[None, :], np.sin(lb[:, 1])[None, :]
    det = ca * sb - sa * cb
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (la[:, 0][:, None] * sb - lb[:, 0][None, :] * sa) / det
        y = (ca * lb[:, 0][None, :] - cb * la[:, 0][:, None]) / det
    out = np.stack([x, y], axis=-1)
    out[np.abs(det) < 1e-6] = np.nan
    return out


def side_support(oriented: np.ndarray, p0: np.ndarray, p1: np.ndarray, step_px: float = 1.0) -> float:
    """Fraction in [0, 1] of points along the segment p0-p1 (pixels) that lie on an edge of ``oriented``."""
    h, w = oriented.shape
    n = max(2, int(np.hypot(*(p1 - p0)) / step_px))
    t = (np.arange(n) + 0.5) / n
    pts = p0[None, :] + t[:, None] * (p1 - p0)[None, :]
    xi = np.clip(np.round(pts[:, 0]).astype(int), 0, w - 1)
    yi = np.clip(np.round(pts[:, 1]).astype(int), 0, h - 1)
    return float(np.mean(oriented[yi, xi] > 0))


def offsets(lines: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Signed distance (px) from ``centre`` to each (rho, theta) line, along a common normal.

    Lines of one family have normals within a few degrees of each other; the sign is made
    consistent by flipping normals that point against the first one.
    """
    n = np.column_stack([np.cos(lines[:, 1]), np.sin(lines[:, 1])])
    rho = lines[:, 0].copy()
    flip = n @ n[0] < 0.0
    n[flip] *= -1.0
    rho[flip] *= -1.0
    return rho - n @ centre


def symmetric_pairs(lines: np.ndarray, centre: np.ndarray, min_gap_px: float,
                     tol_px: float) -> Tuple[np.ndarray, np.ndarray]:
    """Index pairs (K, 2) of lines placed symmetrically about a midline, and their deviation.

    A table is symmetric: its rail edges, cushion backs, cushion noses and shadow lines come
    in pairs about one midline, while a mix (one side's nose with the other side's shadow
    line) is off it by half the distance between the two. Midlines are the modes of the
    support-weighted density of pair midpoints: the strongest, and any other shared by at
    least two pairs (a painted line and the frame border make one; the quadrilateral tests
    reject it). Returns pairs within 2.5 tol_px of a midline and their deviation (K,) px.
    """
    empty = (np.zeros((0, 2), int), np.zeros(0))
    if len(lines) < 2:
        return empty
    off = offsets(lines, centre)
    i, j = np.triu_indices(len(lines), 1)
    keep = np.abs(off[i] - off[j]) >= min_gap_px
    i, j = i[keep], j[keep]
    if len(i) == 0:
        return empty
    mid = (off[i] + off[j]) / 2.0
    weight = np.minimum(lines[i, 2], lines[j, 2]) ** 2
    step = tol_px / 4.0
    grid = np.arange(mid.min() - 3 * tol_px, mid.max() + 3 * tol_px + step, step)
    density = (weight[None, :] * np.exp(-0.5 * ((grid[:, None] - mid[None, :]) / tol_px) ** 2)).sum(axis=1)
    dev = np.full(len(i), np.inf)
    top = float(density.max())
    for rank in range(6):
        k = int(np.argmax(density))
        if density[k] <= 0.25 * top:
            break
        d = np.abs(mid - grid[k])
        near = d <= tol_px
        # Nested pairs share no line; pairs of one line with two near-copies of another do.
        distinct = len(set(i[near].tolist()) | set(j[near].tolist())) >= 4
        if rank == 0 or distinct:
            dev = np.minimum(dev, d)
        density[np.abs(grid - grid[k]) < 4.0 * tol_px] = 0.0
    sel = dev <= 2.5 * tol_px
    return np.column_stack([i[sel], j[sel]]), dev[sel]
