"""HSV colour voting for ball candidates (paper Procedure 2, steps 3 and 4).

A candidate's vote for a colour is the share of the pixels of a central disc that fall in
any of that colour's HSV ranges. The same test on a thin ring just outside the circle tells
a ball (cloth or other balls around it) from the inside of a pocket or a shadow (the same
colour all round). Only the pixels around candidates are converted and tested.
"""
from typing import Dict, Optional, Tuple

import cv2
import numpy as np

from molt_core.table import HsvRange

__all__ = ["in_ranges", "disc_offsets", "vote_colours"]


def in_ranges(hsv: np.ndarray, ranges: Tuple[HsvRange, ...]) -> np.ndarray:
    """(M, P) bool: HSV pixels (M, P, 3) uint8 (OpenCV scale) inside any of the ranges."""
    out = np.zeros(hsv.shape[:2], np.uint8)
    for r in ranges:
        out |= cv2.inRange(hsv, (r.h[0], r.s[0], r.v[0]), (r.h[1], r.s[1], r.v[1]))
    return out > 0


def disc_offsets(radius: float, inner: float = 0.0) -> Tuple[np.ndarray, np.ndarray]:
    """Integer (dy, dx) offsets with inner <= distance <= radius (px)."""
    n = int(np.ceil(radius)) + 1
    dy, dx = np.mgrid[-n:n + 1, -n:n + 1]
    d2 = dx * dx + dy * dy
    sel = (d2 <= radius * radius) & (d2 >= inner * inner)
    return dy[sel], dx[sel]


def _gather(hsv: np.ndarray, cx: np.ndarray, cy: np.ndarray, offsets: Tuple[np.ndarray, np.ndarray]):
    h, w = hsv.shape[:2]
    ys = np.round(cy).astype(int)[:, None] + offsets[0][None, :]
    xs = np.round(cx).astype(int)[:, None] + offsets[1][None, :]
    inside = (xs >= 0) & (xs < w) & (ys >= 0) & (ys < h)
    return hsv[np.clip(ys, 0, h - 1), np.clip(xs, 0, w - 1)], inside


def vote_colours(bgr: np.ndarray, ranges: Dict[str, Tuple[HsvRange, ...]], cx: np.ndarray, cy: np.ndarray,
                 radius: float, disc_frac: float, ring: Tuple[float, float],
                 ring_mask: Optional[np.ndarray] = None) -> Tuple[Tuple[str, ...], np.ndarray, np.ndarray]:
    """Colour votes of candidates centred at (cx, cy) px, expected ball ``radius`` px.

    bgr: (h, w, 3) uint8 BGR image (only the pixels around candidates are converted to
    HSV). Returns (names, fractions (M, C): share of the disc of
    radius disc_frac * radius in each colour, ring_same (M,): share of the ring from
    ring[0] to ring[1] radii in the candidate's winning colour, counting only ring pixels
    where ``ring_mask`` (h, w) is True, e.g. the playing area, so that the rail beyond a
    pocket does not dilute it). Pixels outside the image count as no colour.
    """
    names = tuple(ranges)
    m = len(cx)
    fr = np.zeros((m, len(names)))
    ring_same = np.zeros(m)
    if m == 0 or not names:
        return names, fr, ring_same
    disc_px, disc_in = _gather(bgr, cx, cy, disc_offsets(disc_frac * radius))
    ring_px, ring_in = _gather(bgr, cx, cy, disc_offsets(ring[1] * radius, ring[0] * radius))
    disc_px = cv2.cvtColor(np.ascontiguousarray(disc_px), cv2.COLOR_BGR2HSV)
    ring_px = cv2.cvtColor(np.ascontiguousarray(ring_px), cv2.COLOR_BGR2HSV)
    if ring_mask is not None:
        offs = disc_offsets(ring[1] * radius, ring[0] * radius)
        hh, ww = ring_mask.shape
        ys = np.clip(np.round(cy).astype(int)[:, None] + offs[0][None, :], 0, hh - 1)
        xs = np.clip(np.round(cx).astype(int)[:, None] + offs[1][None, :], 0, ww - 1)
        ring_in = ring_in & ring_mask[ys, xs]
    ring_n = np.maximum(ring_in.sum(axis=1), 1)
    ring_fr = np.zeros((m, len(names)))
    for j, name in enumerate(names):
        fr[:, j] = (in_ranges(disc_px, ranges[name]) & disc_in).mean(axis=1)
        ring_fr[:, j] = (in_ranges(ring_px, ranges[name]) & ring_in).sum(axis=1) / ring_n
    best = np.argmax(fr, axis=1)
    ring_same = ring_fr[np.arange(m), best]
    return names, fr, ring_same
