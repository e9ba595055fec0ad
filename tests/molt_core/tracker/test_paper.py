"""The paper-faithful MOLT kernel (Procedures 5-7) against a slow NumPy reference, and its rules."""
import numpy as np
import pytest

from molt_core.tracker import kernels as mk
from molt_core.tracker import paper as mp
from tests.molt_core.tracker.test_kernels import ref_disc, ref_window_hist


def ref_paper_frame(bins, pop, ball_i, ball_f, model, pockets, params, state):
    """Procedures 5, 6 and 7 written out with NumPy, one population at a time."""
    alpha, diag, step = params
    out = np.zeros((len(ball_i), 4))
    for b in range(len(ball_i)):
        off, n, half, st = ball_i[b]
        blk = pop[off:off + n]
        if st == mp.ON_TABLE:
            best = blk[0, :2].copy()
            for t in range(n):
                q, _ = ref_window_hist(bins, blk[t, 0], blk[t, 1], half)
                hw = min(np.sum(np.sqrt(model[b] * q)), 1.0)
                dw = max(0.0, 1.0 - np.hypot(*(blk[t, :2] - best)) / diag)
                blk[t, 2] = hw
                blk[t, 3] = alpha * hw + (1 - alpha) * dw
            blk[:] = blk[np.argsort(-blk[:, 3], kind="mergesort")]
        elif st == mp.SINKING:
            if ball_f[b, 0] > -ball_f[b, 2]:
                ball_f[b, 0] -= step
            if ball_f[b, 0] <= -ball_f[b, 2]:
                ball_i[b, 3] = mp.POTTED
        out[b] = (blk[0, 0], blk[0, 1], ball_f[b, 0], float(ball_i[b, 3] == mp.POTTED))
        if ball_i[b, 3] == mp.ON_TABLE:
            over = any(np.hypot(blk[0, 0] - px, blk[0, 1] - py) <= pr for px, py, pr in pockets)
            if over:
                ball_i[b, 3] = mp.SINKING
            else:
                bt = [blk[0, :2].copy(), blk[min(1, n - 1), :2].copy(), blk[min(2, n - 1), :2].copy()]
                for t in range(2, n + 1):
                    c = bt[0] if t <= n * 0.5 else (bt[1] if t <= n * 0.8 else bt[2])
                    dx, dy = ref_disc(state, ball_f[b, 1])
                    blk[t - 1, 0] = c[0] + dx
                    blk[t - 1, 1] = c[1] + dy
    return out


def _setup(seed=0, n=(30, 12), pockets=None):
    rng = np.random.default_rng(seed)
    bins = rng.integers(0, 8, (60, 80)).astype(np.uint8)
    bins[20:27, 30:37] = 50  # a "ball" of its own colour
    bins[40:47, 10:17] = 90
    balls = [(33.0, 23.0), (13.0, 43.0)]
    pop = np.zeros((sum(n), 4))
    ball_i = np.zeros((2, 4), np.int64)
    ball_f = np.zeros((2, 3))
    model = np.zeros((2, mk.N_BINS))
    off = 0
    for b, (x, y) in enumerate(balls):
        ball_i[b] = (off, n[b], 3, mp.ON_TABLE)
        ball_f[b] = (0.0, 6.0, 20.0)
        mk.window_hist(bins, x, y, 3, model[b])
        pop[off:off + n[b]] = (x, y, 1.0, 1.0)
        off += n[b]
    pk = np.zeros((0, 3)) if pockets is None else np.asarray(pockets, dtype=np.float64)
    params = np.array([0.5, 100.0, 4.0])
    return bins, pop, ball_i, ball_f, model, pk, params


def _shift(bins, dx, dy):
    out = np.roll(np.roll(bins, dy, axis=0), dx, axis=1)
    return np.ascontiguousarray(out)


def test_paper_frame_matches_numpy_reference_over_several_frames():
    bins, pop, ball_i, ball_f, model, pk, params = _setup()
    ref = [a.copy() for a in (pop, ball_i, ball_f)]
    rng = mk.rng_state(3)
    state = [int(rng[0])]
    out = np.zeros((2, 4))
    for f in range(6):
        frame_bins = _shift(bins, f, f // 2)
        mp.paper_frame(frame_bins, pop, ball_i, ball_f, model, pk, params, rng, out)
        want = ref_paper_frame(frame_bins, ref[0], ref[1], ref[2], model, pk, params, state)
        np.testing.assert_allclose(out, want, atol=1e-9)
        np.testing.assert_allclose(pop, ref[0], atol=1e-9)
    assert int(rng[0]) == state[0]


def test_first_frame_keeps_the_ball_and_resamples_within_the_radius():
    bins, pop, ball_i, ball_f, model, pk, params = _setup()
    out = np.zeros((2, 4))
    mp.paper_frame(bins, pop, ball_i, ball_f, model, pk, params, mk.rng_state(0), out)
    np.testing.assert_allclose(out[:, :2], [(33.0, 23.0), (13.0, 43.0)])
    blk = pop[0:30]
    assert tuple(blk[0, :2]) == (33.0, 23.0)              # tracker 1 carries the best
    d = np.hypot(blk[1:, 0] - 33.0, blk[1:, 1] - 23.0)
    assert np.all(d <= 6.0) and d.max() > 1.0              # the rest drawn in the exploration radius


def test_ball_over_a_pocket_sinks_and_is_potted_below_minus_diameter():
    bins, pop, ball_i, ball_f, model, pk, params = _setup(pockets=[(33.0, 23.0, 5.0)])
    out = np.zeros((2, 4))
    rng = mk.rng_state(0)
    zs = []
    for _ in range(8):
        mp.paper_frame(bins, pop, ball_i, ball_f, model, pk, params, rng, out)
        zs.append((out[0, 2], out[0, 3]))
    # z: 0 on the frame the ball is found over the pocket, then -4, -8, ... potted once <= -20
    assert zs[0] == (0.0, 0.0)
    assert [z for z, _ in zs[1:6]] == [-4.0, -8.0, -12.0, -16.0, -20.0]
    assert zs[4][1] == 0.0 and zs[5][1] == 1.0 and zs[7] == (-20.0, 1.0)
    assert ball_i[0, 3] == mp.POTTED and ball_i[1, 3] == mp.ON_TABLE
    frozen = pop[0:30].copy()
    moving = pop[30:].copy()
    mp.paper_frame(bins, pop, ball_i, ball_f, model, pk, params, rng, out)
    assert np.array_equal(pop[0:30], frozen)          # a potted ball gets no new population
    assert not np.array_equal(pop[30:], moving)       # the other ball is still tracked


def test_paper_frame_checks_its_arrays():
    bins, pop, ball_i, ball_f, model, pk, params = _setup()
    out = np.zeros((2, 4))
    rng = mk.rng_state(0)
    with pytest.raises(ValueError, match="bins"):
        mp.paper_frame(bins.astype(np.int32), pop, ball_i, ball_f, model, pk, params, rng, out)
    with pytest.raises(ValueError, match="pop must have 4 columns"):
        mp.paper_frame(bins, pop[:, :3].copy(), ball_i, ball_f, model, pk, params, rng, out)
    with pytest.raises(ValueError, match="C-contiguous"):
        mp.paper_frame(bins, np.asfortranarray(pop), ball_i, ball_f, model, pk, params, rng, out)
    bad = ball_i.copy()
    bad[1, 1] = 1000
    with pytest.raises(ValueError, match="offsets"):
        mp.paper_frame(bins, pop, bad, ball_f, model, pk, params, rng, out)
