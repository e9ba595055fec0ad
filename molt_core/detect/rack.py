"""Balls surrounded by balls of their own colour (the inside of a rack of reds).

A ball touched all round by others of its colour has no cloth around it: its silhouette is
only the thin dark seams to its neighbours, the gradient Hough peaks between balls rather than
on it, and the same-colour ring test (a ring of one colour is a pocket or a rail patch) would
reject it even where a circle is found. Such a ball sits where touching balls leave room for
it: at the third corner of an equilateral triangle on two touching detections of its colour.

``surrounded_balls`` tries those corners: the point must be free (no detection nearer than
``min_separation`` radii), its central disc in the pair's colour, its circle fitted to the
silhouette (sub-pixel, as every detection; refitted in a narrower window near one radius when
blur pulls the usual fit small) and still free, and, what makes it a surrounded ball and not a
pocket or a rail, balls of its colour all round it: the ring just outside its circle covered by
their discs, or (when their fits are a third of a radius off, as in a blurred, noisy pack) no
angle wider than ``MAX_GAP_DEG`` free of touching neighbours. New balls can open new corners: a
few rounds are run.
"""
from typing import Dict, List, Optional, Tuple

import numpy as np

from molt_core.detect.colour import vote_colours
from molt_core.detect.refine import refine_centres
from molt_core.table import HsvRange

__all__ = ["third_corners", "ring_covered", "widest_gap", "surrounded_balls"]

TOUCH = (1.8, 2.3)      # centre distance of touching balls, in radii (fit noise, slight gaps)
MIN_COVER = 0.85        # share of the ring (1.2-1.45 radii) under neighbouring discs
MIN_COLOUR = 0.8        # share of the central disc in the colour (a rack's inside is all ball)
MAX_GAP_DEG = 80.0      # or: no wider angle free of touching neighbours (all round, ``widest_gap``)
NEIGHBOUR = (1.6, 2.8)  # centre distance of a (nearly) touching neighbour for ``widest_gap``, radii
NARROW = 0.2            # silhouette window (radii either side of one radius) when the usual fit fails


def third_corners(xy: np.ndarray, radius: float) -> np.ndarray:
    """(K, 2) third corners of the equilateral triangles on every pair of points (N, 2) whose
    distance is that of touching balls (``TOUCH`` radii), both sides of each pair."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    if len(xy) < 2:
        return np.zeros((0, 2))
    i, j = np.triu_indices(len(xy), 1)
    d = xy[j] - xy[i]
    dist = np.hypot(d[:, 0], d[:, 1])
    sel = (dist >= TOUCH[0] * radius) & (dist <= TOUCH[1] * radius)
    i, j, d, dist = i[sel], j[sel], d[sel], dist[sel]
    mid = (xy[i] + xy[j]) / 2.0
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.maximum(dist, 1e-9)[:, None]
    h = (np.sqrt(3.0) / 2.0 * dist)[:, None]
    return np.vstack([mid + h * normal, mid - h * normal])


def ring_covered(cx: np.ndarray, cy: np.ndarray, others: np.ndarray, radius: float,
                 ring: Tuple[float, float] = (1.2, 1.45)) -> np.ndarray:
    """(M,) share of each candidate's ring (``ring`` radii, 48 angles x 3 radii) lying inside
    the disc (1.05 radii) of one of the ``others`` (N, 2) ball centres."""
    cx, cy = np.asarray(cx, np.float64), np.asarray(cy, np.float64)
    if len(cx) == 0 or len(others) == 0:
        return np.zeros(len(cx))
    ang = (np.arange(48) + 0.5) * 2.0 * np.pi / 48
    rs = np.linspace(ring[0], ring[1], 3) * radius
    px = cx[:, None, None] + rs[None, None, :] * np.cos(ang)[None, :, None]  # (M, 48, 3)
    py = cy[:, None, None] + rs[None, None, :] * np.sin(ang)[None, :, None]
    o = np.asarray(others, np.float64).reshape(-1, 2)
    d2 = (px[..., None] - o[:, 0]) ** 2 + (py[..., None] - o[:, 1]) ** 2  # (M, 48, 3, N)
    return (d2.min(axis=-1) <= (1.05 * radius) ** 2).mean(axis=(1, 2))


def widest_gap(x: float, y: float, others: np.ndarray, radius: float) -> float:
    """The widest angle (degrees) around (x, y) free of touching neighbours: of the ``others``
    (N, 2) centres between ``NEIGHBOUR`` radii away, the largest difference of successive
    directions (360 with fewer than two such neighbours). A ball inside a hexagonal pack has
    six neighbours 60 degrees apart; errors of a third of a radius in their centres move a
    direction by about 10 degrees, where the ring test (``ring_covered``) already fails."""
    o = np.asarray(others, np.float64).reshape(-1, 2)
    d = o - np.array([x, y], np.float64)
    dist = np.hypot(d[:, 0], d[:, 1])
    sel = (dist >= NEIGHBOUR[0] * radius) & (dist <= NEIGHBOUR[1] * radius)
    if np.count_nonzero(sel) < 2:
        return 360.0
    ang = np.sort(np.degrees(np.arctan2(d[sel, 1], d[sel, 0])))
    return float(np.max(np.diff(np.concatenate([ang, ang[:1] + 360.0]))))


def _on(mask: Optional[np.ndarray], x: float, y: float) -> bool:
    if mask is None:
        return True
    h, w = mask.shape
    xi, yi = int(round(x)), int(round(y))
    return 0 <= xi < w and 0 <= yi < h and bool(mask[yi, xi])


def surrounded_balls(bgr: np.ndarray, ranges: Dict[str, Tuple[HsvRange, ...]], found: List[Tuple[float, float, str]],
                     radius: float, min_separation: float, disc_frac: float, playing: Optional[np.ndarray] = None,
                     rounds: int = 3) -> List[Tuple[float, float, float, str, float]]:
    """New balls (x, y, r, colour, colour share) inside clusters of same-coloured balls.

    bgr: the (h, w, 3) uint8 image the centres refer to. found: (x, y, colour) of the balls
    already detected. radius: expected ball radius px. min_separation: least centre distance
    of two balls, radii. playing: (h, w) bool, the playing area (None: everywhere). Returns
    only the new balls, each free of every other ball.
    """
    balls = [(float(x), float(y), str(c)) for x, y, c in found]
    new: List[Tuple[float, float, float, str, float]] = []
    names = tuple(ranges)
    sep2 = (min_separation * radius) ** 2
    for _ in range(rounds):
        added = 0
        for colour in sorted({c for _, _, c in balls}):
            same = np.array([(x, y) for x, y, c in balls if c == colour])
            cand = third_corners(same, radius)
            if not len(cand):
                continue
            allxy = np.array([(x, y) for x, y, _ in balls])
            free = ((cand[:, None, :] - allxy[None, :, :]) ** 2).sum(axis=2).min(axis=1) >= sep2
            cand = cand[free]
            if len(cand) > 1:  # two pairs often give the same corner
                keep = []
                for p in cand:
                    if all((p - q) @ (p - q) > (0.5 * radius) ** 2 for q in keep):
                        keep.append(p)
                cand = np.array(keep)
            if not len(cand):
                continue
            _, fr, _ = vote_colours(bgr, ranges, cand[:, 0], cand[:, 1], radius, disc_frac, (1.2, 1.45))
            k = names.index(colour)
            cand = cand[fr[:, k] >= MIN_COLOUR]
            if not len(cand):
                continue
            x, y, r, ok = refine_centres(bgr, cand[:, 0], cand[:, 1], radius)
            if not ok.all():
                # Blur spreads the dark seams to the neighbours inwards: the widest gradient
                # then lies inside the ball and the fit comes out too small. The seams are
                # at one radius (the neighbours touch), so look only near it.
                bad = np.flatnonzero(~ok)
                x2, y2, r2, ok2 = refine_centres(bgr, cand[bad, 0], cand[bad, 1], radius, passes=(NARROW,))
                x[bad], y[bad], r[bad], ok[bad] = x2, y2, r2, ok2
            x, y, r = x[ok], y[ok], r[ok]
            if not len(x):
                continue
            _, fr, _ = vote_colours(bgr, ranges, x, y, radius, disc_frac, (1.2, 1.45))
            # Fitted, still free, in the colour, on the playing area; two fits that ended on
            # one ball keep the better-coloured.
            pick: List[int] = []
            for q in np.argsort(-fr[:, k], kind="stable"):
                xi, yi = x[q], y[q]
                if fr[q, k] < MIN_COLOUR or not _on(playing, xi, yi):
                    continue
                if any((xi - bx) ** 2 + (yi - by) ** 2 < sep2 for bx, by, _ in balls):
                    continue
                if any((xi - x[p]) ** 2 + (yi - y[p]) ** 2 < sep2 for p in pick):
                    continue
                pick.append(int(q))
            if not pick:
                continue
            # The balls inside a rack touch each other too (the three inside a triangle of
            # fifteen): a candidate's ring may be covered by the other candidates' discs.
            px, py = x[pick], y[pick]
            cover = np.array([ring_covered(px[a:a + 1], py[a:a + 1],
                                           np.vstack([same, np.column_stack([np.delete(px, a), np.delete(py, a)])]),
                                           radius)[0] for a in range(len(pick))])
            gap = np.array([widest_gap(px[a], py[a], np.vstack([same, np.column_stack([np.delete(px, a), np.delete(py, a)])]),
                                       radius) for a in range(len(pick))])
            for a, q in enumerate(pick):
                if cover[a] < MIN_COVER and gap[a] > MAX_GAP_DEG:
                    continue
                balls.append((float(x[q]), float(y[q]), colour))
                new.append((float(x[q]), float(y[q]), float(r[q]), colour, float(fr[q, k])))
                added += 1
        if not added:
            break
    return new
