"""The table state carried from one shot to the next, checked against a fresh detection.

When every ball has stopped, the tracker knows where each ball is and which it is; the next shot
starts from there. A detection on a frame of the still table (often with the player already over
it) checks that state: a carried ball with a detection of its colour near it takes the detected
centre; one with none (hidden under an arm, or a colour the detector cannot tell from the cloth)
stays where the tracker left it; a ball moved by hand (ball in hand, a re-spotted colour) is a
detection of its colour far from every carried ball of that colour, and takes over the carried
ball of that colour nobody claimed, or a free id of the set (a potted colour back on its spot).

Pure: tuples in, tuples out.
"""
from typing import List, Optional, Sequence, Tuple

import numpy as np

from molt_core.table import Modality

Ball = Tuple[str, str, float, float, float]  # (id, colour, x_px, y_px, radius_px)

NEAR_RADII = 2.0  # a detection this close (ball radii) to a carried ball of its colour is that ball


def carry_over(carried: Sequence[Ball], detected: Sequence[Ball], modality: Modality,
               near_radii: float = NEAR_RADII, moves: bool = True) -> Tuple[Ball, ...]:
    """The carried balls, checked against the detected ones (both (id, colour, x_px, y_px,
    radius_px), the same pixel frame); returns the merged state in the modality's ball order.

    1. Nearest pairs of one colour within ``near_radii`` radii: the carried id, the detected
       centre and radius.
    2. Carried balls left over keep their place, unless their colour is one ball of the set
       and a detection of it is left over too: the ball was moved by hand (the cue ball in
       hand, a colour re-spotted), and that detection is its new place. (Of a colour with
       several balls, a left-over detection is more likely a ball the carried state lacked
       than a hidden one moved: it takes a free id, step 3.) ``moves=False`` skips this step:
       for a detection with a player over the table (a hand or a cue ferrule can look like the
       cue ball), where a hand move would have been seen as one.
    3. Detections still left over take a free id of their colour from the modality's set
       (a ball put back on the table); beyond the set's count of that colour they are dropped.
    """
    if near_radii <= 0:
        raise ValueError(f"near_radii={near_radii} must be > 0")
    carried = [tuple(b) for b in carried]
    detected = [tuple(b) for b in detected]
    ids = [b[0] for b in carried]
    if len(set(ids)) != len(ids):
        raise ValueError(f"carried ball ids must be unique, got {ids}")
    out: List[Optional[Ball]] = list(carried)  # type: ignore[arg-type]
    free_det = set(range(len(detected)))
    free_car = set(range(len(carried)))
    pairs = []
    for i, c in enumerate(carried):
        for j, d in enumerate(detected):
            if c[1] != d[1]:
                continue
            dist = float(np.hypot(c[2] - d[2], c[3] - d[3]))
            if dist <= near_radii * max(float(c[4]), 0.5):
                pairs.append((dist, i, j))
    for _, i, j in sorted(pairs):
        if i in free_car and j in free_det:
            d = detected[j]
            out[i] = (carried[i][0], carried[i][1], float(d[2]), float(d[3]), float(d[4]))
            free_car.discard(i)
            free_det.discard(j)
    single = {c for c, n in modality.count_by_colour().items() if n == 1}
    far = sorted(((float(np.hypot(carried[i][2] - detected[j][2], carried[i][3] - detected[j][3])), i, j)
                  for i in free_car for j in free_det if carried[i][1] == detected[j][1] and carried[i][1] in single)
                 if moves else ())
    for _, i, j in far:
        if i in free_car and j in free_det:
            d = detected[j]
            out[i] = (carried[i][0], carried[i][1], float(d[2]), float(d[3]), float(d[4]))
            free_car.discard(i)
            free_det.discard(j)
    used = set(ids)
    merged = [b for b in out if b is not None]
    for j in sorted(free_det, key=lambda j: (detected[j][3], detected[j][2])):
        d = detected[j]
        spare = next((b.id for b in modality.balls if b.colour == d[1] and b.id not in used), None)
        if spare is None:
            continue
        used.add(spare)
        merged.append((spare, d[1], float(d[2]), float(d[3]), float(d[4])))
    order = {b.id: k for k, b in enumerate(modality.balls)}
    merged.sort(key=lambda b: order.get(b[0], len(order)))
    return tuple(merged)  # type: ignore[return-value]


def bare_cloth_share(image: np.ndarray, x_px: float, y_px: float, radius_px: float, tolerance: float = 30.0,
                     disc: float = 0.7, ring: Tuple[float, float] = (1.6, 2.4),
                     cloth: Optional[Sequence[float]] = None) -> float:
    """The share of a ball's disc (``disc`` radii) that looks like the cloth around it: within
    ``tolerance`` levels, every channel, of the median of the ring ``ring`` radii out. image:
    (h, w, 3) uint8; cloth: the table's cloth colour (B, G, R), when known: a ring whose median
    is not within ``tolerance`` of it is not cloth (an arm over the place), and the answer is
    NaN, as when the disc or the ring falls outside the image. A ball there shows next to
    nothing of the cloth; a place a ball has left shows nearly all of it."""
    img = np.asarray(image)
    if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be (h, w, 3) uint8, got {img.shape} {img.dtype}")
    r = float(radius_px)
    if not (r > 0.5):
        raise ValueError(f"radius_px={radius_px} must be > 0.5")
    h, w = img.shape[:2]
    reach = ring[1] * r
    x0, x1 = int(np.floor(x_px - reach)), int(np.ceil(x_px + reach)) + 1
    y0, y1 = int(np.floor(y_px - reach)), int(np.ceil(y_px + reach)) + 1
    if x0 < 0 or y0 < 0 or x1 > w or y1 > h:
        return float("nan")
    yy, xx = np.mgrid[y0:y1, x0:x1]
    d2 = (xx - x_px) ** 2 + (yy - y_px) ** 2
    win = img[y0:y1, x0:x1].astype(np.float32)
    inner = d2 <= (disc * r) ** 2
    outer = (d2 >= (ring[0] * r) ** 2) & (d2 <= (ring[1] * r) ** 2)
    if inner.sum() < 3 or outer.sum() < 8:
        return float("nan")
    around = np.median(win[outer], axis=0)
    if cloth is not None and float(np.abs(around - np.asarray(cloth, np.float32)).max()) > tolerance:
        return float("nan")
    return float((np.abs(win[inner] - around).max(axis=1) <= tolerance).mean())


def drop_vanished(balls: Sequence[Ball], image: np.ndarray, cloth: Sequence[float],
                  share: float = 0.6) -> Tuple[Ball, ...]:
    """The balls whose place in ``image`` does not look like bare cloth of colour ``cloth``
    (``bare_cloth_share`` below ``share``, or unknown: under an arm, at the frame's edge): a
    carried ball the tracker lost, or potted unseen, is not left on the table to start a
    phantom shot."""
    out = []
    for b in balls:
        s = bare_cloth_share(image, b[2], b[3], b[4], cloth=cloth)
        if not (s >= share):
            out.append(tuple(b))
    return tuple(out)  # type: ignore[return-value]
