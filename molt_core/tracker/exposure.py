"""The camera's exposure, measured from the footage: the shutter's share of the frame interval.

A ball moving at v px a frame while the shutter is open for a share e of the interval is
imaged as its disc swept along a segment L = e v px long: the disc's image convolved with the
segment. Convolution adds variances, so the ball's colour, weighted by where it lies, spreads
along the motion by L^2 / 12 px^2 more than across it, whatever the disc's own shading, the
lens blur or the JPEG smoothing (those spread both ways alike):

    L^2 = 12 (var_along - var_across)

No threshold or edge is involved. The weight of a pixel is the ball's colour off the cloth's
shade there, as in ``streak.py``: the pixel's component orthogonal to the empty table's
colour at that pixel (so a shadow, the vignetting and the flicker, which only darken the cloth,
weigh nothing), projected on the ball's own direction of that component (so the sensor noise
weighs zero on average rather than its magnitude). The window is a disc about the reported
centre as large as a streak over the whole interval could be: a uniform residue over it would
spread both ways alike and drop out of the difference.

``measure_streaks`` gives each mover's L^2 this frame; ``ExposureEstimate`` pairs it with the
mover's speed over the frames either side (the reports' central difference) and keeps the
median of L / v over every sample so far, the caller's assumption until there are enough.

Private to the tracker: ``cores.ShippedCore`` feeds it after each frame's report and
hands the estimate to the blur model (the motion prior's streak tests, fit.py, streak.py).
"""
import math
from typing import List, Optional

import numpy as np
from numba import njit

from molt_core.tracker.layout import F_R, I_LOCKED, I_STATE, O_FOUND, O_X, O_Y, ON_TABLE
from molt_core.tracker.search import M_BG

EXPO_SPEED = 1.5        # radii a frame from which a mover's streak is measured: shorter streaks read long
                        # (the ball's own shading is not quite isotropic; docs/tuning.md)
EXPO_MARGIN = 3.0       # px of window beyond the longest streak (the whole interval) and the disc
EXPO_CORE = 0.5         # radii about the centre whose colour gives the ball's direction off the cloth
EXPO_CONTRAST = 30.0    # grey levels of colour off the cloth the ball's core must show (black, green on green: not)
EXPO_TURN = 0.15        # share of the speed the velocity may change by between the two frame pairs
EXPO_SAMPLES = 6        # samples before the measurement may replace the assumption
EXPO_AGREE = 0.1        # share of the assumption within which a measurement agrees with it and it stands:
                        # the blur tests are thresholds tuned at the assumption, and a measurement this
                        # close to it is noise (docs/tuning.md)
EXPO_RANGE = (0.02, 1.0)


@njit(cache=True, nogil=True)
def _perp(frame, memo, y, x, res):
    """res (3,) <- frame pixel (y, x)'s BGR component orthogonal to the empty table's colour there;
    False where the empty table is black."""
    b0 = memo[y, x, M_BG]
    b1 = memo[y, x, M_BG + 1]
    b2 = memo[y, x, M_BG + 2]
    n = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
    if n < 1.0:
        return False
    b0 /= n
    b1 /= n
    b2 /= n
    p0 = float(frame[y, x, 0])
    p1 = float(frame[y, x, 1])
    p2 = float(frame[y, x, 2])
    d = p0 * b0 + p1 * b1 + p2 * b2
    res[0] = p0 - d * b0
    res[1] = p1 - d * b1
    res[2] = p2 - d * b2
    return True


@njit(cache=True, nogil=True)
def streak_moments(frame, memo, cx, cy, radius, ux, uy, rho, res):
    """The spread of a ball's colour along unit direction (ux, uy) less that across it, px^2,
    over the disc of ``rho`` px about (cx, cy) (whole pixels). res (3,) <- var_along - var_across,
    the ball's contrast (grey levels off the cloth over its core, EXPO_CORE radii), the weight's
    sum in contrast-pixels (about the disc's area when the whole ball is in the window). Returns
    False when the window leaves the frame, the ball shows too little contrast or no weight."""
    h = frame.shape[0]
    w = frame.shape[1]
    x0 = int(math.floor(cx - rho))
    x1 = int(math.ceil(cx + rho))
    y0 = int(math.floor(cy - rho))
    y1 = int(math.ceil(cy + rho))
    if x0 < 0 or y0 < 0 or x1 >= w or y1 >= h:
        return False
    q = np.zeros(3)
    u = np.zeros(3)
    rc = EXPO_CORE * radius
    cnt = 0
    for y in range(int(math.floor(cy - rc)), int(math.ceil(cy + rc)) + 1):
        for x in range(int(math.floor(cx - rc)), int(math.ceil(cx + rc)) + 1):
            if (x - cx) ** 2 + (y - cy) ** 2 <= rc * rc and _perp(frame, memo, y, x, q):
                u[0] += q[0]
                u[1] += q[1]
                u[2] += q[2]
                cnt += 1
    if cnt == 0:
        return False
    un = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
    contrast = un / cnt
    res[1] = contrast
    if contrast < EXPO_CONTRAST:
        return False
    u /= un
    sw = 0.0
    sx = 0.0
    sy = 0.0
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for y in range(y0, y1 + 1):
        for x in range(x0, x1 + 1):
            dx = x - cx
            dy = y - cy
            if dx * dx + dy * dy > rho * rho or not _perp(frame, memo, y, x, q):
                continue
            wt = q[0] * u[0] + q[1] * u[1] + q[2] * u[2]
            sw += wt
            sx += wt * dx
            sy += wt * dy
            sxx += wt * dx * dx
            syy += wt * dy * dy
            sxy += wt * dx * dy
    if sw <= 0.0:
        return False
    mx = sx / sw
    my = sy / sw
    vxx = sxx / sw - mx * mx
    vyy = syy / sw - my * my
    vxy = sxy / sw - mx * my
    along = ux * ux * vxx + 2.0 * ux * uy * vxy + uy * uy * vyy
    across = uy * uy * vxx - 2.0 * ux * uy * vxy + ux * ux * vyy
    res[0] = along - across
    res[2] = sw / contrast
    return True


@njit(cache=True, nogil=True)
def measure_streaks(frame, memo, ball_f, ball_i, out, vel, l2):
    """Every mover seen this frame (on the table, found, not locked) whose velocity ``vel``
    (nb, 2) px a frame is at least EXPO_SPEED radii a frame, with no other ball on the table
    within reach of its window: l2[b] <- 12 (var_along - var_across) px^2 (``streak_moments``
    along ``vel``, over the disc a streak over the whole interval would fill plus EXPO_MARGIN
    px), NaN for the others. Returns how many were measured."""
    nb = ball_f.shape[0]
    res = np.zeros(3)
    done = 0
    for b in range(nb):
        l2[b] = np.nan
        if ball_i[b, I_STATE] != ON_TABLE or out[b, O_FOUND] < 0.5 or ball_i[b, I_LOCKED] == 1:
            continue
        r = ball_f[b, F_R]
        v = math.hypot(vel[b, 0], vel[b, 1])
        if not (v >= EXPO_SPEED * r):
            continue
        cx = out[b, O_X]
        cy = out[b, O_Y]
        rho = r + 0.5 * v + EXPO_MARGIN
        clear = True
        for o in range(nb):
            if o != b and ball_i[o, I_STATE] == ON_TABLE:
                reach = rho + ball_f[o, F_R] + 0.5 * v + EXPO_MARGIN
                if (out[o, O_X] - cx) ** 2 + (out[o, O_Y] - cy) ** 2 < reach * reach:
                    clear = False
        if not clear:
            continue
        if streak_moments(frame, memo, cx, cy, r, vel[b, 0] / v, vel[b, 1] / v, rho, res):
            l2[b] = 12.0 * res[0]
            done += 1
    return done


class ExposureEstimate:
    """The shutter's share of the frame interval, from the frames: the median over the movers'
    samples of L / v, L the streak this frame (``measure_streaks``), v the speed from the
    report before to the report after (px a frame), taken only when the velocity over the two
    frame pairs agrees within EXPO_TURN of the speed (no collision, cushion or strike between).
    ``measured`` is that median within EXPO_RANGE once EXPO_SAMPLES samples are in (None
    before); ``value`` is ``assumed`` unless the measurement is off it by over EXPO_AGREE of it,
    then the measurement."""

    def __init__(self, assumed: float, n_balls: int) -> None:
        self.assumed = float(assumed)
        self.value = float(assumed)
        self.measured: Optional[float] = None
        self.samples: List[float] = []
        self._pos = np.full((2, n_balls, 2), np.nan)   # the reports one and two frames back
        self._gap = 1.0                                  # frame intervals between those two
        self._l2 = np.full(n_balls, np.nan)             # last frame's streaks, awaiting this frame's report
        self.l2 = np.full(n_balls, np.nan)
        self._xy = np.full((n_balls, 2), np.nan)        # this frame's reports (velocity)

    def velocity(self, out: np.ndarray, gap: int) -> np.ndarray:
        """(nb, 2) px a frame from last frame's report to this one's (NaN where either is unknown)."""
        return (self._take(out) - self._pos[0]) / float(gap)

    def _take(self, out: np.ndarray) -> np.ndarray:
        xy = self._xy
        xy[:, 0] = out[:, O_X]
        xy[:, 1] = out[:, O_Y]
        xy[out[:, O_FOUND] < 0.5] = np.nan
        return xy

    def update(self, out: np.ndarray, gap: int) -> None:
        """After this frame's report (out) and ``measure_streaks`` into ``self.l2``: last frame's
        streaks paired with the speed across it, the estimate updated, the history moved on."""
        xy = self._take(out)
        pending = np.isfinite(self._l2)
        if pending.any():   # (most frames have no mover measured: the tracking core's time)
            g0 = self._gap
            back = (self._pos[0] - self._pos[1]) / g0
            fwd = (xy - self._pos[0]) / float(gap)
            mid = (xy - self._pos[1]) / (g0 + gap)
            speed = np.hypot(mid[:, 0], mid[:, 1])
            turn = np.hypot(fwd[:, 0] - back[:, 0], fwd[:, 1] - back[:, 1])
            ok = pending & np.isfinite(speed) & (speed > 0.0) & (turn <= EXPO_TURN * speed)
        else:
            ok = pending
        if ok.any():
            self.samples.extend((np.sqrt(np.maximum(self._l2[ok], 0.0)) / speed[ok]).tolist())
            if len(self.samples) >= EXPO_SAMPLES:
                m = float(np.clip(np.median(self.samples), EXPO_RANGE[0], EXPO_RANGE[1]))
                self.measured = m
                self.value = m if abs(m - self.assumed) > EXPO_AGREE * self.assumed else self.assumed
        self._pos[1] = self._pos[0]
        self._pos[0] = xy
        self._gap = float(gap)
        self._l2[:] = self.l2
