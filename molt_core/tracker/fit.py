"""Shipped MOLT's reported centres from the ball's silhouette (the ``circle_fit`` improvement).

The tracker's centres come from colour: the best window, then a centroid of the ball's colour
likelihood (``refine.refine_centre``). A colour centroid is biased wherever the ball's
colours are not spread evenly over its disc: towards a dark ball's shadow, away from its
highlight, towards the baize-coloured part of a green ball. The silhouette is not: along rays
from the centre, the ball's edge is where the image changes fastest in any channel, and a
circle fitted to those edge points is the disc (the detector's sub-pixel centring,
``molt_core.detect.refine.refine_centres``, here as one compiled pass per ball).

Per frame (``report_fits``), every ball seen this frame is fitted, starting from the tracker's
centre (two passes of narrowing windows) or, when it was fitted last frame, from that fit moved
as the tracker's centre moved (one narrow pass), every other ball's disc kept out of it (hard
bodies). A moving ball reports its fit, unless it is blurred into a streak (whose outline is no
circle): when the motion says it should be but the frames are noise-free (``sharp_rms`` > 0, the
caller's measure) and its silhouette is a sharp circle all round (``edge_rms`` within
``sharp_rms`` radii: a short exposure froze it), the fit stands there too. A fit moved from last
frame's covers a narrow window only (a fit's result leans to its start); on noise-free frames,
when that start is over ``CHAIN_GAP`` radii from the tracker's centre, the wide pass first; and
a fit that moved from its start (by over ``REFIT_STILL`` radii) is run again from where it ended,
up to ``REFIT_MAX`` times, so that it ends at the silhouette's own centre rather than between it
and a lagging tracker's. Also
on noise-free frames, a settled lock is fitted again while a moving ball is within reach of it:
a fit over ``lock_tol`` from its report starts its mean again (a nudge under the tracker's
lock tolerance, which the settled report would never see). A still (locked) ball reports the mean of its fits since the lock formed, over its
first ``lock_frames`` fits, then that mean stays put (no jitter); a fit far from the mean starts
it again (the ball was still creeping). On noise-free frames (``sharp_rms`` > 0) a fit has no
noise to average away, so a lock reports its latest fit over those ``lock_frames`` fits, then
stays put: the lock forms while the ball creeps its last tenths of a pixel, which a mean lags.
A lock made at the reset keeps the caller's centre (the detector's fit on a median of still
frames, better than one frame's fit where balls touch).
Where a fit fails the tracker's own centre stands. Only the reports change: the searches keep
the tracker's centres. On noisy frames a mover streaked over half a radius is then measured
again, as the middle of its streak (``streak.report_streaks``, after these fits); its
chained fit here (the start of next frame's) is left as it was.

Private to the tracker (``cores.ShippedCore`` calls ``report_fits``); the silhouette kernels
live in ``silhouette.py`` (re-exported here).
"""
import math

import numpy as np
from numba import njit

from molt_core.tracker.layout import (
    F_DX,
    F_DY,
    F_LN,
    F_LX,
    F_LY,
    F_MX,
    F_MY,
    F_OX,
    F_OY,
    F_VX,
    F_VY,
    I_LOCKED,
    I_STATE,
    O_FOUND,
    O_X,
    O_Y,
    ON_TABLE,
)
from molt_core.tracker.silhouette import (  # noqa: F401
    EDGE_MIN,
    SIL_SIGMA_PX,
    SIL_STEP_PX,
    edge_points,
    edge_rms,
    fit_circle,
    fit_silhouettes,
    silhouette_pass,
    silhouette_taps,
)

STREAK_MAX = 1.0       # radii of streak over the exposure beyond which a moving ball is not fitted

# the per-ball state ``report_fits`` keeps between frames: (n_balls, NS) float64
S_OK, S_X, S_Y, S_KX, S_KY, S_SX, S_SY, S_N, S_LN, S_R = range(10)
NS = 10
CHAIN_GAP = 0.15  # radii: on noise-free frames, a fit started this far from the tracker's centre takes the wide pass
RECHECK_MARGIN = 0.5  # radii of slack in "a moving ball could touch it" (noise-free lock re-checks)
REFIT_MAX = 3   # on noise-free frames, times a fit that moved from its start is run again from its end
REFIT_STILL = 0.02  # radii: a fit that moved less than this from its start has converged


def new_state(xy: np.ndarray, radius_px: np.ndarray, diameter_mm: np.ndarray, lock_ln: np.ndarray,
              reset_weight: float, lock_frames: int) -> np.ndarray:
    """The fit state at the reset of balls locked at the caller's centres xy (n, 2) px, with
    the caller's radii (n,) px, diameters (n,) mm and lock counts lock_ln (n,). Each ball's
    silhouette is looked for at the median of the caller's radii per mm times its diameter
    (one ball's radius may be off where its neighbours hid its edge). Each lock's report
    starts as the caller's centre counted as ``reset_weight`` fits (a negative weight: the
    caller's centre stands, never refitted)."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    radius_px = np.asarray(radius_px, np.float64)
    diameter_mm = np.asarray(diameter_mm, np.float64)
    st = np.zeros((len(xy), NS))
    st[:, S_R] = np.median(radius_px / diameter_mm) * diameter_mm if len(xy) else 0.0
    st[:, S_LN] = lock_ln
    if reset_weight < 0.0:
        st[:, S_N] = float(lock_frames)
    else:
        st[:, S_N] = reset_weight
        st[:, S_SX] = reset_weight * xy[:, 0]
        st[:, S_SY] = reset_weight * xy[:, 1]
    return st


@njit(cache=True, nogil=True)
def _near_mover(b, ball_f, ball_i, out, st):
    """Whether a moving (unlocked) ball's reported centre is within touching reach of still
    ball b's lock: the two radii, its last step and RECHECK_MARGIN of b's radius."""
    for o in range(ball_f.shape[0]):
        if o == b or ball_i[o, I_STATE] != ON_TABLE or ball_i[o, I_LOCKED] == 1 or out[o, O_FOUND] < 0.5:
            continue
        reach = st[b, S_R] * (1.0 + RECHECK_MARGIN) + st[o, S_R] + math.hypot(ball_f[o, F_VX], ball_f[o, F_VY])
        if (out[o, O_X] - ball_f[b, F_LX]) ** 2 + (out[o, O_Y] - ball_f[b, F_LY]) ** 2 < reach * reach:
            return True
    return False


@njit(cache=True, nogil=True)
def report_fits(frame, ball_f, ball_i, out, st, halves, rays, step, taps, lock_frames, lock_tol, exposure, locks,
                sharp_rms):
    """One frame's reports from the silhouettes (see the module doc), after the frame kernel.

    ball_f, ball_i, out: the shipped kernel's arrays (layout.py); the reported centre
    (out O_X/O_Y, ball_f F_OX/F_OY) and a lock's reported centre (F_LX/F_LY, F_DX/F_DY) are
    rewritten. st (n_balls, NS) the fit state (``new_state``); halves, rays, step, taps as
    ``fit_silhouettes``; lock_frames: fits a lock's report averages before it stays put;
    lock_tol: px, a fit further than this from the lock's mean starts the mean again (the ball
    is still creeping, though the lock's colour measure has settled). Returns the number of
    balls fitted. exposure: the share of the frame interval the shutter is open; a ball whose
    streak over it (its speed times ``exposure``) exceeds STREAK_MAX radii is not fitted (a
    streak's outline is no circle: the tracker's streak centre stands), unless sharp_rms > 0
    (the frames are free of noise) and its fit's ``edge_rms`` is within sharp_rms of its radius
    (the shutter froze it: the fit stands); sharp_rms > 0 also has a lock report its latest fit
    rather than the mean of its fits. locks: whether still balls are locked
    (``still_lock``); without, every ball reports its fit.
    """
    nb = ball_f.shape[0]
    one = np.zeros((1, 2))
    r1 = np.zeros(1)
    f1 = np.zeros(1, np.int64)
    res = np.zeros((1, 4))
    res2 = np.zeros((1, 4))
    last = halves.shape[0] - 1
    fitted = 0
    others = np.zeros((nb, 3))
    for b in range(nb):
        had = st[b, S_OK] > 0.5
        st[b, S_OK] = 0.0
        if ball_i[b, I_STATE] != ON_TABLE or out[b, O_FOUND] < 0.5:
            continue
        locked = locks and ball_i[b, I_LOCKED] == 1
        streaked = not locked and math.hypot(ball_f[b, F_VX], ball_f[b, F_VY]) * exposure > STREAK_MAX * st[b, S_R]
        if streaked and not (sharp_rms > 0.0):
            continue
        ln = ball_f[b, F_LN]
        recheck = False
        if locked:
            if ln < st[b, S_LN]:
                # a new lock (its count started again): its report averages afresh
                st[b, S_N] = 0.0
                st[b, S_SX] = 0.0
                st[b, S_SY] = 0.0
            st[b, S_LN] = ln
            if st[b, S_N] >= lock_frames:
                if not (sharp_rms > 0.0) or not _near_mover(b, ball_f, ball_i, out, st):
                    continue
                recheck = True
            kx = ball_f[b, F_MX]   # a lock reports another centre than it measured
            ky = ball_f[b, F_MY]
        else:
            if not streaked:   # a streaked ball's state changes only if its fit stands
                st[b, S_N] = 0.0
                st[b, S_SX] = 0.0
                st[b, S_SY] = 0.0
                st[b, S_LN] = 0.0
            kx = out[b, O_X]
            ky = out[b, O_Y]
        if recheck:
            one[0, 0] = ball_f[b, F_LX]
            one[0, 1] = ball_f[b, F_LY]
            f1[0] = 0
        elif had and not streaked:
            one[0, 0] = st[b, S_X] + kx - st[b, S_KX]
            one[0, 1] = st[b, S_Y] + ky - st[b, S_KY]
            f1[0] = last
            if sharp_rms > 0.0 and math.hypot(one[0, 0] - kx, one[0, 1] - ky) > CHAIN_GAP * st[b, S_R]:
                f1[0] = 0   # noise-free, and last frame's correction of the tracker too big to carry
        else:
            # from the tracker's centre a wider pass first (a colour centroid can sit half a
            # radius off a dark ball, too far for the narrow window)
            one[0, 0] = kx
            one[0, 1] = ky
            f1[0] = 0
        r1[0] = st[b, S_R]
        # the other balls within reach of this one's windows
        reach = (2.0 + halves[0]) * st[b, S_R] + 2.0
        k = 0
        for o in range(nb):
            if o != b and ball_i[o, I_STATE] == ON_TABLE and \
                    (out[o, O_X] - one[0, 0]) ** 2 + (out[o, O_Y] - one[0, 1]) ** 2 < reach * reach:
                others[k, 0] = out[o, O_X]
                others[k, 1] = out[o, O_Y]
                others[k, 2] = st[o, S_R]
                k += 1
        fit_silhouettes(frame, one, r1, halves, f1, rays, step, taps, others[:k], res)
        if res[0, 3] < 0.5:
            continue
        if sharp_rms > 0.0:
            # noise-free: a fit leans to its start, so one that moved from it is run again from
            # where it ended until it stays (a start off a lagging tracker's centre)
            for _ in range(REFIT_MAX):
                if math.hypot(res[0, 0] - one[0, 0], res[0, 1] - one[0, 1]) <= REFIT_STILL * st[b, S_R]:
                    break
                one[0, 0] = res[0, 0]
                one[0, 1] = res[0, 1]
                f1[0] = 0
                fit_silhouettes(frame, one, r1, halves, f1, rays, step, taps, others[:k], res2)
                if res2[0, 3] < 0.5:
                    break
                for q in range(4):
                    res[0, q] = res2[0, q]
        if streaked:
            rms = edge_rms(frame, res[0, 0], res[0, 1], res[0, 2], halves[last], rays, step, taps, others[:k])
            if rms < 0.0 or rms > sharp_rms * st[b, S_R]:
                continue
            st[b, S_N] = 0.0
            st[b, S_SX] = 0.0
            st[b, S_SY] = 0.0
            st[b, S_LN] = 0.0
        fitted += 1
        st[b, S_OK] = 1.0
        st[b, S_X] = res[0, 0]
        st[b, S_Y] = res[0, 1]
        st[b, S_KX] = kx
        st[b, S_KY] = ky
        rx = res[0, 0]
        ry = res[0, 1]
        if recheck:
            if math.hypot(rx - ball_f[b, F_LX], ry - ball_f[b, F_LY]) <= lock_tol:
                st[b, S_OK] = 0.0   # still where its lock says: nothing changes
                continue
            st[b, S_N] = 0.0        # nudged less than the tracker's lock takes in: a new mean
            st[b, S_SX] = 0.0
            st[b, S_SY] = 0.0
        if locked:
            if st[b, S_N] > 0.0 and math.hypot(rx - st[b, S_SX] / st[b, S_N], ry - st[b, S_SY] / st[b, S_N]) > lock_tol:
                st[b, S_N] = 0.0
                st[b, S_SX] = 0.0
                st[b, S_SY] = 0.0
            if sharp_rms > 0.0:
                # noise-free: a fit has no jitter to average away, and a mean of the fits lags
                # a ball still creeping in (its last tenths of a pixel): the latest fit stands
                st[b, S_N] += 1.0
                st[b, S_SX] = rx * st[b, S_N]
                st[b, S_SY] = ry * st[b, S_N]
            else:
                st[b, S_SX] += rx
                st[b, S_SY] += ry
                st[b, S_N] += 1.0
                rx = st[b, S_SX] / st[b, S_N]
                ry = st[b, S_SY] / st[b, S_N]
            ball_f[b, F_DX] = rx - ball_f[b, F_MX]
            ball_f[b, F_DY] = ry - ball_f[b, F_MY]
            ball_f[b, F_LX] = rx
            ball_f[b, F_LY] = ry
        ball_f[b, F_OX] = rx
        ball_f[b, F_OY] = ry
        out[b, O_X] = rx
        out[b, O_Y] = ry
    return fitted
