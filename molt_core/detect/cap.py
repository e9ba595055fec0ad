"""Balls found by their shading, not their contrast with the cloth: the lit cap.

A ball the colour of the cloth (a green on a green baize) has almost no silhouette: its edge
differs from the cloth by a few grey levels, so neither the Canny edges of the circle search nor
the colour vote tell it from bare cloth. What it does have is the lit cap: the lamp's highlight,
a small bright spot far brighter than the cloth around it (on the independent renders' snooker
green 177 against 80-90 in L), which no cloth has, except where its lines cross or bend.

``cap_strength`` measures it: a difference of Gaussians of the lightness at CAP_SIGMA radii,
the cap's excess over the ball-sized surround, kept only where the spot is compact (brighter
than every one of eight points CAP_PROBE radii away by CAP_DROP of its excess: a cloth line,
bright along its length, fails). ``cap_candidates`` lists such caps on the playing area.
``detect_balls`` uses them: a detection of a colour most of the cloth matches without a cap
ranks below one with a cap, and when the game's set is short of balls of a colour (a green on
green, a brown on a darker cloth, a red inside a rack, whose edges the circle search misses),
caps voting that colour (the central disc's vote) away from every detection are added.
"""
from typing import Optional, Tuple

import cv2
import numpy as np

__all__ = ["lightness_dog", "cap_strength", "cap_candidates", "between_caps"]

CAP_SIGMA = (0.25, 0.9)   # radii: the cap's scale and the surround's
CAP_MIN = 12.0            # least excess (L units, 0-255) of a cap over its surround
CAP_PROBE = 0.45          # radii from the cap where its surround is probed (a thin bright ring of
                          # three radii, a projector's halo, bends off a probe 0.6 radii along it)
CAP_DROP = 0.5            # each probe at least this share of the excess darker than the cap
CAP_REACH = 0.5           # radii: a detection's cap lies within this of its centre
SEAM_REACH = 1.6          # radii: caps this near a capless detection make it a circle in the seam between them
CAP_APART = 1.5           # radii: least distance of two caps (two balls touching in a rack have their
                          # caps two radii apart, less a fit's noise; one ball's highlights of several
                          # lamps lie within a radius of each other)


def lightness_dog(bgr: np.ndarray, radius: float) -> Tuple[np.ndarray, np.ndarray]:
    """(L, dog): the (h, w) float32 lightness of a BGR image (OpenCV Lab L, 0-255) and its
    difference of Gaussians at CAP_SIGMA radii (positive on spots brighter than their surround)."""
    light = cv2.cvtColor(np.ascontiguousarray(bgr), cv2.COLOR_BGR2Lab)[:, :, 0].astype(np.float32)
    s1, s2 = (max(0.5, f * float(radius)) for f in CAP_SIGMA)
    return light, cv2.GaussianBlur(light, (0, 0), s1) - cv2.GaussianBlur(light, (0, 0), s2)


def _compact(light: np.ndarray, dog: np.ndarray, xs: np.ndarray, ys: np.ndarray, radius: float) -> np.ndarray:
    """(K,) bool: each integer point's spot is darker all round CAP_PROBE radii away."""
    h, w = light.shape
    ang = np.arange(8) * np.pi / 4.0
    px = np.clip(np.round(xs[:, None] + CAP_PROBE * radius * np.cos(ang)[None, :]).astype(int), 0, w - 1)
    py = np.clip(np.round(ys[:, None] + CAP_PROBE * radius * np.sin(ang)[None, :]).astype(int), 0, h - 1)
    peak = light[ys, xs]
    excess = dog[ys, xs]
    return np.all(light[py, px] <= (peak - CAP_DROP * excess)[:, None], axis=1)


def cap_strength(bgr: np.ndarray, cx: np.ndarray, cy: np.ndarray, radius: float,
                 light_dog: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> np.ndarray:
    """(M,) the strongest compact cap (DoG excess, L units) within CAP_REACH radii of each
    centre (0 where there is none). bgr: (h, w, 3) uint8; cx, cy: (M,) px; radius: ball px."""
    light, dog = light_dog if light_dog is not None else lightness_dog(bgr, radius)
    h, w = light.shape
    n = int(np.ceil(CAP_REACH * radius))
    dy, dx = np.mgrid[-n:n + 1, -n:n + 1]
    sel = dx * dx + dy * dy <= (CAP_REACH * radius) ** 2
    dx, dy = dx[sel], dy[sel]
    out = np.zeros(len(cx))
    for i, (x, y) in enumerate(zip(np.asarray(cx, float), np.asarray(cy, float))):
        xs = np.clip(int(round(x)) + dx, 0, w - 1)
        ys = np.clip(int(round(y)) + dy, 0, h - 1)
        k = int(np.argmax(dog[ys, xs]))
        if dog[ys[k], xs[k]] >= CAP_MIN and _compact(light, dog, xs[k:k + 1], ys[k:k + 1], radius)[0]:
            out[i] = float(dog[ys[k], xs[k]])
    return out


def cap_candidates(bgr: np.ndarray, radius: float, allowed: np.ndarray,
                   light_dog: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compact caps of ball size on the image: x, y (K,) float64 px and strength (K,), strongest
    first, none within CAP_APART radii of a stronger one. allowed: (h, w) bool, where to look."""
    light, dog = light_dog if light_dog is not None else lightness_dog(bgr, radius)
    k = max(3, int(2 * round(0.5 * radius) + 1))
    peaks = (dog >= cv2.dilate(dog, np.ones((k, k), np.uint8))) & (dog >= CAP_MIN) & allowed
    ys, xs = np.nonzero(peaks)
    if len(xs) == 0:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    ok = _compact(light, dog, xs, ys, radius)
    xs, ys = xs[ok], ys[ok]
    s = dog[ys, xs].astype(np.float64)
    order = np.argsort(-s, kind="stable")
    kx: list = []
    ky: list = []
    ks: list = []
    for j in order:
        if all((xs[j] - a) ** 2 + (ys[j] - b) ** 2 >= (CAP_APART * radius) ** 2 for a, b in zip(kx, ky)):
            kx.append(float(xs[j]))
            ky.append(float(ys[j]))
            ks.append(float(s[j]))
    return np.array(kx), np.array(ky), np.array(ks)


def between_caps(det_xy: np.ndarray, det_capped: np.ndarray, cap_xy: np.ndarray, radius: float) -> np.ndarray:
    """(N,) bool: detections that are circles found in the seam between two balls, not a ball. In
    a rack the gradient circle search also peaks where three touching balls meet (snooker
    realistic shot00 of the independent renders: a red found between two reds, 5 and 10 px from
    their centres, kept their caps out and both were never detected). Such a detection has no cap
    of its own (det_capped (N,) false) and two or more caps within SEAM_REACH radii that no
    detection owns (none within CAP_REACH radii of a detection's centre). det_xy (N, 2) and
    cap_xy (K, 2) px: the caps of the detection's colour."""
    det_xy = np.asarray(det_xy, np.float64).reshape(-1, 2)
    cap_xy = np.asarray(cap_xy, np.float64).reshape(-1, 2)
    out = np.zeros(len(det_xy), bool)
    if len(det_xy) == 0 or len(cap_xy) < 2:
        return out
    d = np.hypot(det_xy[:, None, 0] - cap_xy[None, :, 0], det_xy[:, None, 1] - cap_xy[None, :, 1])  # (N, K)
    free = ~np.any(d <= CAP_REACH * radius, axis=0)
    near = (d <= SEAM_REACH * radius) & free[None, :]
    return ~np.asarray(det_capped, bool) & (near.sum(axis=1) >= 2)
