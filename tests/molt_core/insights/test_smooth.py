"""Piecewise motion models: segment costs against a slow reference, partition, constrained fits,
boundary placement, and whole-ball analysis on synthetic tracks with known truth."""
import numpy as np
import pytest

from molt_core.insights.ball_motion import JUMP, KINK, START, STOP, analyse_motion
from molt_core.insights.smooth import (
    C0,
    C1,
    FREE,
    MOVING,
    STILL,
    SmoothParams,
    fit_piecewise,
    noise_sigma,
    partition,
    profile_boundary,
    robust_weights,
    segment_costs,
)


def _reference_costs(t, y, w, max_len, ridge):
    """Slow, obvious segment costs: one weighted least squares per segment."""
    n = len(t)
    out = np.full((n, min(max_len, n)), np.inf)
    for j in range(n):
        for l in range(min(max_len, j + 1)):
            i = j - l
            tt, yy, ww = t[i:j + 1], y[i:j + 1], w[i:j + 1]
            if l + 1 <= 2:
                out[j, l] = 0.0
                continue
            u = tt - tt[-1]
            deg = 2 if l + 1 >= 4 else 1
            a = np.column_stack([u ** k for k in range(deg + 1)])
            sw = np.sqrt(ww)[:, None]
            design, rhs = sw * a, sw * yy
            if deg == 2 and ridge > 0:
                design = np.vstack([design, [[0.0, 0.0, np.sqrt(ridge)]]])
                rhs = np.vstack([rhs, np.zeros((1, yy.shape[1]))])
            th, *_ = np.linalg.lstsq(design, rhs, rcond=None)
            res = rhs - design @ th
            out[j, l] = float(np.sum(res ** 2))
    return out


@pytest.mark.parametrize("ridge", [0.0, 0.5])
def test_segment_costs_match_reference(ridge):
    rng = np.random.default_rng(3)
    t = np.arange(30, dtype=float)
    t[20:] += 2.0  # a gap of two lost frames
    y = np.column_stack([3.0 * t + 0.2 * t ** 2, -t]) + rng.normal(0.0, 1.5, (30, 2))
    y[12:] += np.column_stack([0.0 * t[12:], 4.0 * (t[12:] - 12)])
    w = rng.uniform(0.2, 1.0, 30)
    fast = segment_costs(t, y, w, 10, ridge)
    slow = _reference_costs(t, y, w, 10, ridge)
    finite = np.isfinite(slow)
    assert np.array_equal(finite, np.isfinite(fast))
    assert np.allclose(fast[finite], slow[finite], rtol=1e-4, atol=1e-5)


def test_noise_sigma_recovers_jitter_on_moving_and_still_tracks():
    rng = np.random.default_rng(0)
    t = np.arange(400, dtype=float)
    truth = np.column_stack([5.0 * t - 0.004 * t ** 2, np.full(400, 300.0)])
    y = truth + rng.normal(0.0, 1.2, truth.shape)
    sigma, count = noise_sigma(t, y)
    assert count == 2 * 397   # x and y pooled
    assert sigma == pytest.approx(1.2, rel=0.12)
    assert noise_sigma(t[:3], y[:3]) == (0.0, 0)


def test_partition_cuts_at_velocity_changes_only():
    rng = np.random.default_rng(1)
    t = np.arange(60, dtype=float)
    v = np.where(t < 25, 8.0, -6.0)
    x = np.concatenate([[0.0], np.cumsum(v[:-1])])
    y = np.column_stack([x, 0.5 * t]) + rng.normal(0.0, 0.8, (60, 2))
    starts = partition(t, y, np.ones(60), 0.8, 30.0, 40)
    assert starts[0] == 0
    assert len(starts) == 2 and abs(int(starts[1]) - 25) <= 1


def test_fit_piecewise_still_piece_is_the_weighted_mean_and_constraints_hold():
    rng = np.random.default_rng(2)
    t = np.arange(40, dtype=float)
    y = np.where(t[:, None] < 15.5, [100.0, 50.0], [100.0, 50.0] + np.column_stack([6.0 * (t - 15.5), 0.1 * (t - 15.5) ** 2]))
    y = y + rng.normal(0.0, 0.5, y.shape)
    w = np.ones(40)
    w[3] = 0.0   # an ignored sample
    free = fit_piecewise(t, y, w, np.array([STILL, MOVING]), np.array([15.5]), np.array([FREE]))
    still = y[:16][w[:16] > 0].mean(axis=0)
    assert np.allclose(free.position(t[:16]), still, atol=1e-9)
    m = fit_piecewise(t, y, w, np.array([STILL, MOVING]), np.array([15.5]), np.array([C0]))
    assert np.allclose(m.velocity(t[:16]), 0.0, atol=1e-12)
    assert np.ptp(m.position(t[:16]), axis=0).max() < 1e-9
    assert np.linalg.norm(m.position(t[:1])[0] - still) < 0.5
    left = m.position(np.array([15.5]), side="left")
    right = m.position(np.array([15.5]), side="right")
    assert np.allclose(left, right, atol=1e-9)
    # C1: velocity continuous too.
    m1 = fit_piecewise(t, y, np.ones(40), np.array([MOVING, MOVING]), np.array([20.0]), np.array([C1]))
    assert np.allclose(m1.velocity(np.array([20.0]), "left"), m1.velocity(np.array([20.0]), "right"), atol=1e-9)
    two = fit_piecewise(t, y, np.ones(40), np.array([STILL, STILL]), np.array([15.5]), np.array([FREE]))
    assert not np.allclose(two.position(np.array([15.0])), two.position(np.array([16.0])))


def test_fit_piecewise_recovers_noise_free_piecewise_quadratic_exactly():
    t = np.arange(30, dtype=float)
    tau = 12.3
    a = np.column_stack([2.0 * t - 0.05 * t ** 2, t])
    p_tau = np.array([2.0 * tau - 0.05 * tau ** 2, tau])
    b = p_tau + np.column_stack([-3.0 * (t - tau) + 0.02 * (t - tau) ** 2, 0.5 * (t - tau)])
    y = np.where(t[:, None] < tau, a, b)
    m = fit_piecewise(t, y, np.ones(30), np.array([MOVING, MOVING]), np.array([tau]), np.array([C0]))
    assert np.allclose(m.position(t), y, atol=1e-8)
    assert np.allclose(m.velocity(np.array([tau]), "right")[0], [-3.0, 0.5], atol=1e-8)


def test_profile_boundary_places_a_bounce_between_frames():
    rng = np.random.default_rng(4)
    t = np.arange(20, dtype=float)
    tau = 9.62
    x = np.where(t < tau, 10.0 * t, 10.0 * tau - 7.5 * (t - tau))
    y = np.column_stack([x, 3.0 * t]) + rng.normal(0.0, 0.5, (20, 2))
    fit = profile_boundary(t, y, np.ones(20), True, True, 8.0, 11.0, 0.5)
    assert fit.tau == pytest.approx(tau, abs=0.15)
    assert np.allclose(fit.v_left, [10.0, 3.0], atol=0.4)
    assert np.allclose(fit.v_right, [-7.5, 3.0], atol=0.4)
    assert fit.chi2 > 1000


def test_profile_boundary_times_a_start_from_rest():
    t = np.arange(24, dtype=float)
    tau = 11.4
    x = np.where(t < tau, 500.0, 500.0 + 20.0 * (t - tau) - 0.1 * (t - tau) ** 2)
    fit = profile_boundary(t, np.column_stack([x, np.full(24, 80.0)]), np.ones(24), False, True, 9.0, 14.0, 0.2)
    assert fit.tau == pytest.approx(tau, abs=0.05)
    assert fit.v_right[0] == pytest.approx(20.0, abs=0.2)


def test_robust_weights_keep_samples_next_to_boundaries():
    res = np.zeros((10, 2))
    res[2] = (9.0, 0.0)
    res[6] = (9.0, 0.0)
    w = robust_weights(res, 1.0, 3.0, np.arange(10.0), np.array([6.5]))
    assert w[2] == pytest.approx(1.0 / 3.0)
    assert w[6] == 1.0 and w[0] == 1.0


def _jitter(n, sigma_mm, seed, outliers=0.02):
    rng = np.random.default_rng(seed)
    e = rng.normal(0.0, sigma_mm, (n, 2))
    hit = rng.random(n) < outliers
    ang = rng.uniform(0, 2 * np.pi, n)
    e[hit] += 5.0 * sigma_mm * np.column_stack([np.cos(ang), np.sin(ang)])[hit]
    return e


def test_still_ball_is_locked_to_one_sub_pixel_position():
    t = np.arange(200, dtype=float)
    truth = np.array([812.3, 401.7])
    px_per_mm = 0.283
    y = truth + _jitter(200, 1.5, 5)
    m = analyse_motion(t, np.column_stack([y, y * px_per_mm]), 1.5, 28.5, 20.0)
    assert not m.moved and m.boundaries == []
    fit = m.motion.position(t)
    assert np.max(np.abs(np.diff(fit[:, 2:4], axis=0))) < 0.1  # px, frame to frame
    assert np.linalg.norm(fit[0, :2] - truth) < 0.5


def _roll_and_bounce(fps=20.0):
    """A ball struck at t = 10.3 frames rolling along x, hitting the cushion at x = 1825.5."""
    n = 160
    t = np.arange(n, dtype=float)
    v0, dec, x0 = 40.0, 0.25, 1300.0      # mm/frame, mm/frame^2, mm
    t_hit = 10.3 + (v0 - np.sqrt(v0 ** 2 - 2 * dec * (1825.5 - x0))) / dec
    v_hit = v0 - dec * (t_hit - 10.3)
    x = np.full(n, x0)
    go = (t >= 10.3) & (t < t_hit)
    x[go] = x0 + v0 * (t[go] - 10.3) - 0.5 * dec * (t[go] - 10.3) ** 2
    back = t >= t_hit
    vb = 0.7 * v_hit
    u = np.minimum(t[back] - t_hit, vb / dec)
    x[back] = 1825.5 - vb * u + 0.5 * dec * u ** 2
    return t, np.column_stack([x, np.full(n, 467.5)]), t_hit, t_hit + vb / dec


def test_rolling_ball_bouncing_off_a_cushion_gives_start_jump_stop():
    t, truth, t_hit, t_rest = _roll_and_bounce()
    y = truth + _jitter(len(t), 1.5, 6)
    m = analyse_motion(t, y, 1.5, 28.5, 20.0)
    labels = [b.label for b in m.boundaries if b.label != KINK]
    assert labels == [START, JUMP, STOP]
    start, jump, stop = [b for b in m.boundaries if b.label != KINK]
    assert start.tau == pytest.approx(10.3, abs=0.5)
    assert jump.tau == pytest.approx(t_hit, abs=0.5)
    # The last centimetres of a roll to rest are below the noise: the time is loose, the place is not.
    assert stop.tau == pytest.approx(t_rest, abs=15.0)
    assert np.linalg.norm(m.motion.position(np.array([t[-1]]))[0, :2] - truth[-1]) < 2.0
    assert jump.v_left[0] > 0 > jump.v_right[0]
    # No lag: the smoothed path stays within noise of the truth even right at the bounce.
    err = np.linalg.norm(m.motion.position(t)[:, :2] - truth, axis=1)
    assert np.median(err) < 1.0 and np.max(err) < 6.0


def test_tiny_jitter_drift_is_not_motion():
    t = np.arange(120, dtype=float)
    y = np.array([300.0, 200.0]) + _jitter(120, 1.5, 7)
    y[60:] += (2.0, 0.0)    # a 2 mm tracker drift, far below a ball's radius
    m = analyse_motion(t, y, 1.5, 28.5, 20.0)
    assert not m.moved


def test_smooth_params_are_checked():
    with pytest.raises(ValueError, match="penalty"):
        SmoothParams(penalty=0.0)
    with pytest.raises(ValueError, match="max_segment_samples"):
        SmoothParams(max_segment_samples=2)
    with pytest.raises(ValueError, match="no samples"):
        analyse_motion(np.zeros(0), np.zeros((0, 2)), 1.0, 28.5, 20.0)
