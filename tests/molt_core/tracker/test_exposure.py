"""molt_core.tracker.exposure (the exposure measured from movers' streaks): the kernel against a NumPy
reference, what it measures on swept balls with a shadow, and the pooling of ExposureEstimate."""
import numpy as np
import pytest

from molt_core.tracker import exposure as me
from molt_core.tracker import layout as ml
from molt_core.tracker.search import M_BG, N_MEMO
from tests.molt_core.tracker.test_streak import CLOTH, _swept_image

R = 9.0


def _memo(shape):
    memo = np.zeros(shape[:2] + (N_MEMO,))
    memo[:, :, M_BG:M_BG + 3] = CLOTH
    return memo


def _moments_ref(frame, memo, cx, cy, radius, ux, uy, rho):
    """streak_moments the slow, obvious way: (var_along - var_across, contrast) or None."""
    h, w = frame.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    bg = memo[:, :, M_BG:M_BG + 3]
    c = bg / np.linalg.norm(bg, axis=2, keepdims=True)
    f = frame.astype(np.float64)
    perp = f - (f * c).sum(axis=2, keepdims=True) * c
    d2 = (xx - cx) ** 2 + (yy - cy) ** 2
    core = d2 <= (me.EXPO_CORE * radius) ** 2
    u = perp[core].sum(axis=0)
    contrast = np.linalg.norm(u) / core.sum()
    if contrast < me.EXPO_CONTRAST:
        return None
    wt = np.where(d2 <= rho * rho, perp @ (u / np.linalg.norm(u)), 0.0)
    dx = xx - cx
    dy = yy - cy
    a = ux * dx + uy * dy
    b = -uy * dx + ux * dy
    m = wt.sum()
    va = (wt * a * a).sum() / m - ((wt * a).sum() / m) ** 2
    vb = (wt * b * b).sum() / m - ((wt * b).sum() / m) ** 2
    return va - vb, contrast


@pytest.mark.parametrize("length,angle", [(0.0, 0.0), (6.0, 0.0), (14.0, 0.0), (9.0, 0.6), (20.0, 2.0)])
def test_streak_moments_matches_reference(length, angle):
    img = _swept_image(25.0, 36.0, length, r=R, seed=3)
    memo = _memo(img.shape)
    cx, cy = 25.0 + length / 2 + 0.3, 35.8
    ux, uy = np.cos(angle), np.sin(angle)
    rho = R + 0.5 * max(length, 4.0) / 0.5 + me.EXPO_MARGIN
    rho = min(rho, 30.0)
    res = np.zeros(3)
    ok = me.streak_moments(img, memo, cx, cy, R, ux, uy, rho, res)
    ref = _moments_ref(img, memo, cx, cy, R, ux, uy, rho)
    assert ok == (ref is not None)
    assert res[0] == pytest.approx(ref[0], abs=1e-7)
    assert res[1] == pytest.approx(ref[1], abs=1e-7)


@pytest.mark.parametrize("length", [4.0, 8.0, 13.0, 18.0])
@pytest.mark.parametrize("seed", [0, 1])
def test_streak_length_is_measured_whatever_the_shadow_and_shading(length, seed):
    # the shaded ball with a highlight and a shadow, swept along +x, noise 2: the window is the
    # one measure_streaks takes for a ball at that speed (a streak over the whole interval)
    speed = length / 0.6
    img = _swept_image(35.0, 36.0, length, r=R, seed=seed, size=(120, 72))
    memo = _memo(img.shape)
    res = np.zeros(3)
    assert me.streak_moments(img, memo, 35.0 + length / 2, 36.0, R, 1.0, 0.0, R + 0.5 * speed + me.EXPO_MARGIN, res)
    assert np.sqrt(max(12.0 * res[0], 0.0)) == pytest.approx(length, abs=1.2)


def test_a_black_ball_is_not_measured():
    img = _swept_image(15.0, 36.0, 10.0, r=R, ball=(12.0, 14.0, 12.0), size=(120, 72))
    res = np.zeros(3)
    assert not me.streak_moments(img, _memo(img.shape), 20.0, 36.0, R, 1.0, 0.0, 30.0, res)


def _state(xy, found=True):
    nb = len(xy)
    ball_f = np.zeros((nb, ml.NF))
    ball_f[:, ml.F_R] = R
    ball_i = np.zeros((nb, ml.NI), np.int64)
    out = np.zeros((nb, ml.NO))
    out[:, ml.O_X] = [p[0] for p in xy]
    out[:, ml.O_Y] = [p[1] for p in xy]
    out[:, ml.O_FOUND] = 1.0 if found else 0.0
    return ball_f, ball_i, out


def test_measure_streaks_skips_slow_locked_and_crowded_balls():
    img = _swept_image(30.0, 36.0, 12.0, r=R, size=(200, 72))
    memo = _memo(img.shape)
    ball_f, ball_i, out = _state([(36.0, 36.0), (150.0, 36.0), (175.0, 36.0)])
    vel = np.array([[20.0, 0.0], [20.0, 0.0], [2.0, 0.0]])
    l2 = np.zeros(3)
    assert me.measure_streaks(img, memo, ball_f, ball_i, out, vel, l2) == 1
    assert np.isfinite(l2[0]) and np.isnan(l2[1]) and np.isnan(l2[2])   # 1: 2 too near; 2: too slow
    ball_i[0, ml.I_LOCKED] = 1
    assert me.measure_streaks(img, memo, ball_f, ball_i, out, vel, l2) == 0


def test_estimate_pairs_each_streak_with_the_speed_across_it():
    est = me.ExposureEstimate(0.5, 2)
    _, _, out = _state([(0.0, 0.0), (0.0, 50.0)])
    v = np.array([10.0, 6.0])
    for f in range(12):
        out[:, ml.O_X] = v * f
        vel = est.velocity(out, 1)
        if f >= 1:
            assert vel[:, 0] == pytest.approx(v)
        est.l2[:] = (0.8 * v) ** 2          # a streak of 0.8 of the interval
        if f == 5:
            est.l2[0] = 1e4                 # one outlier
        est.update(out, 1)
        if len(est.samples) < me.EXPO_SAMPLES:
            assert est.value == 0.5
    # the first streak has no report before it; each later one is paired at the next frame
    assert len(est.samples) == 2 * 10
    assert est.value == pytest.approx(0.8) and est.measured == pytest.approx(0.8)


def test_a_measurement_that_agrees_leaves_the_assumption():
    est = me.ExposureEstimate(0.5, 1)
    _, _, out = _state([(0.0, 0.0)])
    for f in range(10):
        out[0, ml.O_X] = 10.0 * f
        est.l2[:] = (0.1 * 10.0 * (0.5 + 0.9 * me.EXPO_AGREE * 0.5)) ** 2 * 100.0
        est.update(out, 1)
    assert est.measured == pytest.approx(0.5 + 0.9 * me.EXPO_AGREE * 0.5)
    assert est.value == 0.5


def test_estimate_ignores_turns_and_counts_gaps():
    est = me.ExposureEstimate(0.5, 1)
    _, _, out = _state([(0.0, 0.0)])
    xs = [0.0, 10.0, 20.0, 20.0, 10.0]        # a cushion between frames 2 and 4
    for x in xs:
        out[0, ml.O_X] = x
        est.l2[:] = 64.0
        est.update(out, 1)
    assert est.samples == [pytest.approx(0.8)]
    est = me.ExposureEstimate(0.5, 1)
    for f, x in ((0, 0.0), (2, 20.0), (3, 30.0)):   # a dropped frame: 10 px a frame throughout
        out[0, ml.O_X] = x
        est.l2[:] = 36.0
        est.update(out, 2 if f == 2 else 1)
    assert est.samples == [pytest.approx(0.6)]


@pytest.mark.parametrize("exposure,expect", [(0.9, 0.9), (0.5, 0.5), (0.3, 0.3)])
def test_the_tracker_measures_the_shutter(exposure, expect):
    # tracker.bench's disc clip, three balls swept over ``exposure`` of the interval at 12-18 px a
    # frame (noise 2, JPEG 85): the tracker, assuming 0.5, measures a long or short shutter (0.890, 0.296) and keeps
    # its assumption when the shutter is what it assumed
    from molt_core.tracker import MoltParams
    from molt_core.tracker import bench as mb
    clip = mb.disc_clip("carom", n_frames=24, seed=2, speed_px=(12.0, 18.0), exposure=exposure)
    tr = mb.run_tracker(MoltParams.shipped("carom", clip.px_per_mm), clip.frames[:1], clip.balls, clip.geom)
    assert tr.exposure_fraction == 0.5
    for i in range(1, len(clip.frames)):
        tr.step(clip.frames[i], i)
    assert tr.exposure_fraction == pytest.approx(expect, abs=0.06)
