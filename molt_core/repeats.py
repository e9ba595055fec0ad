"""Repeated frames: a source that shows the same picture twice.

Many recordings carry a camera's frames at a higher rate than it took them: a 15 fps camera in a
30 fps file shows every picture twice (three of the real overhead clips do: video_1 and both
video_12 cuts), and a phone's variable-rate video made constant repeats frames at random. A
repeated frame holds no new picture: tracking it as a new instant moves a rolling ball by a
frame's worth of its speed while the picture stays where it was (video_1's white, 13 px/picture,
was put 6 px ahead of the picture on the repeat and 6 px behind on the next picture).

A repeat is told by its difference from the frame before: a camera's noise never repeats, so
two distinct pictures of a still table differ by 0.2-1 grey levels on average even after
compression, while a decoded repeat differs by 0.01-0.03, and nowhere by more than a few grey
levels over an 8 x 8 block (a moving ball changes a block by 20 and more). On a noise-free source
(a clean render) two pictures of a still table are identical too, so there nothing is called a
repeat: the caller only asks once it knows the source is noisy.

The track of a repeated frame is then filled in between the pictures around it, at the frame's
own time: the position the ball had at that instant, as the shot's frame times say.
"""
from typing import Sequence, Tuple

import cv2
import numpy as np

REPEAT_MEAN_GREY = 0.1     # mean |difference| (grey levels, over the frame) below which a frame may be a repeat
REPEAT_BLOCK_GREY = 6.0    # and the largest 8 x 8 block's mean |difference| below which it is one
REPEAT_BLOCK_PX = 8
REPEAT_ROWS = 2            # the pipeline compares every 2nd row (half the work; a ball's edge crosses 4 and more)


def picture_sample(frame: np.ndarray) -> np.ndarray:
    """Every REPEAT_ROWS-th row of a (h, w, 3) frame, copied (what the next frame is compared with)."""
    return np.ascontiguousarray(np.asarray(frame)[::REPEAT_ROWS])


def frame_repeats(frame: np.ndarray, previous: np.ndarray, row_step: int = 1) -> bool:
    """True when ``frame`` shows the same picture as ``previous`` (both (h, w, 3) uint8 of one
    size, whole frames or every ``row_step``-th row of them): the mean absolute difference under
    REPEAT_MEAN_GREY (over every 4th row, then over all) and no block of 8 x 8 frame pixels
    (8 columns by 8 / row_step rows) with a mean absolute difference of REPEAT_BLOCK_GREY or more."""
    a = np.asarray(frame)
    b = np.asarray(previous)
    if a.shape != b.shape or a.dtype != np.uint8 or b.dtype != np.uint8 or a.ndim != 3:
        raise ValueError(f"frames must be (h, w, 3) uint8 of one size, got {a.shape} {a.dtype} and {b.shape} {b.dtype}")
    if not (1 <= int(row_step) <= REPEAT_BLOCK_PX):
        raise ValueError(f"row_step={row_step} must be in [1, {REPEAT_BLOCK_PX}]")
    # every 4th row says whether the noise is new (a quarter of the work on every distinct
    # frame); only a candidate is compared whole
    if sum(cv2.mean(cv2.absdiff(a[::4], b[::4]))[:3]) / 3.0 >= REPEAT_MEAN_GREY:
        return False
    d = cv2.absdiff(a, b)
    if sum(cv2.mean(d)[:3]) / 3.0 >= REPEAT_MEAN_GREY:
        return False
    h, w = d.shape[:2]
    rows = max(REPEAT_BLOCK_PX // int(row_step), 1)
    bw, bh = max(w // REPEAT_BLOCK_PX, 1), max(h // rows, 1)
    grey = cv2.cvtColor(np.ascontiguousarray(d), cv2.COLOR_BGR2GRAY)
    blocks = cv2.resize(grey[:bh * rows, :bw * REPEAT_BLOCK_PX], (bw, bh), interpolation=cv2.INTER_AREA)
    return float(blocks.max()) < REPEAT_BLOCK_GREY


def _bridge(t: np.ndarray, a: int, b: int, pa: np.ndarray, pb: np.ndarray, va: np.ndarray, vb: np.ndarray) -> np.ndarray:
    """(len(t), k) values at times t in (a, b) of a path that leaves pa (at a) with velocity va
    and reaches pb (at b) with velocity vb, straight on either side of one change of velocity
    (a collision, a strike, a cushion) at the time that fits best; the two pieces' mismatch is
    shared out linearly so the path is continuous. Equal velocities give the straight line."""
    T = float(b - a)
    dv = va - vb
    n2 = float(dv @ dv)
    s = T / 2.0 if n2 < 1e-12 else float(np.clip(((pb - pa - vb * T) @ dv) / n2, 0.0, T))
    m = (pb - vb * (T - s)) - (pa + va * s)                     # piece B minus piece A at the change
    u = (t - a).astype(np.float64)[:, None]
    before = pa + va * u + (0.5 * m * (u / s) if s > 0 else 0.0)
    after = pb - vb * (T - u) - (0.5 * m * ((T - u) / (T - s)) if s < T else 0.0)
    return np.where(u <= s, before, after)


def fill_repeats(frames: np.ndarray, xy: np.ndarray, z: np.ndarray, potted: np.ndarray, uncertain: np.ndarray,
                 repeats: Sequence[int]) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One ball's track (frames (N,) increasing int64 of the tracked pictures, xy (N, 2), z (N,),
    potted (N,) bool, uncertain (N,) bool) with the repeated frames added in order.

    Between two tracked pictures a and b, a repeat's centre and height follow the ball's
    velocity into a (from the picture before it) and out of b (to the picture after it), with
    one change of velocity where it fits (``_bridge``): a ball at rest until a collision sets
    off at the moment its later speed says, not half-way; with no picture before a or after b
    the velocity is the straight line's. After the last tracked picture the position is held.
    Potted and uncertain flags are those of the tracked frame before. Repeats before the first
    tracked frame, or already tracked, are an error."""
    frames = np.asarray(frames, dtype=np.int64)
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    z = np.asarray(z, np.float64)
    potted = np.asarray(potted, bool)
    uncertain = np.asarray(uncertain, bool)
    rep = np.asarray(sorted(int(r) for r in repeats), dtype=np.int64)
    if len(rep) == 0:
        return frames, xy, z, potted, uncertain
    if len(frames) == 0 or rep[0] <= frames[0]:
        raise ValueError(f"repeated frame {int(rep[0])} is not after the first tracked frame")
    if np.isin(rep, frames).any() or len(np.unique(rep)) != len(rep):
        raise ValueError("repeated frames must be distinct and not tracked")
    prev = np.searchsorted(frames, rep) - 1          # the tracked picture before each repeat
    vals = np.column_stack([xy, z])                  # (N, 3): x, y, z
    filled = np.empty((len(rep), 3))
    for k in np.unique(prev):
        sel = prev == k
        t = rep[sel]
        if k + 1 >= len(frames):                     # after the last tracked picture: held
            filled[sel] = vals[k]
            continue
        a, b = int(frames[k]), int(frames[k + 1])
        line = (vals[k + 1] - vals[k]) / float(b - a)
        va = (vals[k] - vals[k - 1]) / float(a - frames[k - 1]) if k >= 1 else line
        vb = (vals[k + 2] - vals[k + 1]) / float(frames[k + 2] - b) if k + 2 < len(frames) else line
        filled[sel] = _bridge(t, a, b, vals[k], vals[k + 1], va, vb)
    all_f = np.concatenate([frames, rep])
    order = np.argsort(all_f, kind="stable")
    out = np.concatenate([vals, filled])[order]
    out_p = np.concatenate([potted, potted[prev]])[order]
    out_u = np.concatenate([uncertain, uncertain[prev]])[order]
    return all_f[order], np.ascontiguousarray(out[:, :2]), np.ascontiguousarray(out[:, 2]), out_p, out_u
