"""The motion analysis kernels (molt_core.insights.smooth_kernels, molt_core.insights.partition_kernels) against their NumPy references: the
chain fit against the dense null-space solve, the boundary profile scan, the segment costs of
the partition, the still/moving test's quadratic gain and the boundary time search."""
import numpy as np
import pytest

from molt_core.insights import partition_kernels as PK
from molt_core.insights import smooth_kernels as K
from molt_core.insights.segments import quad_chi, quad_chis
from molt_core.insights.smooth import (
    C0,
    C1,
    FREE,
    MOVING,
    STILL,
    _profile_scan,
    fit_piecewise,
    search_boundary_tau,
    segment_costs,
    weighted_rss,
)
from molt_core.insights.smooth_reference import fit_piecewise_reference
from molt_core.insights.smooth_reference import profile_scan_reference as _profile_scan_reference


def _chain(rng, n, pieces):
    t = np.sort(rng.choice(np.arange(2 * n), n, replace=False)).astype(float)
    taus = np.sort(rng.uniform(t[0], t[-1], pieces - 1))
    kinds = rng.integers(0, 2, pieces)
    conts = rng.choice([FREE, C0, C1], pieces - 1)
    for b in range(pieces - 1):
        if kinds[b] == STILL and kinds[b + 1] == STILL:
            conts[b] = FREE
        elif conts[b] == C1 and kinds[b] == STILL:
            conts[b] = C0
    y = rng.normal(size=(n, 4)) * 10.0 + np.cumsum(rng.normal(size=(n, 4)), axis=0)
    return t, y, rng.uniform(0.2, 1.0, n), kinds, taus, conts


@pytest.mark.parametrize("seed", range(6))
def test_chain_fit_matches_the_dense_reference(seed):
    rng = np.random.default_rng(seed)
    for _ in range(25):
        t, y, w, kinds, taus, conts = _chain(rng, int(rng.integers(10, 200)), int(rng.integers(1, 12)))
        ridge = float(rng.choice([0.0, 0.5, 5.0]))
        fast = fit_piecewise(t, y, w, kinds, taus, conts, ridge)
        slow = fit_piecewise_reference(t, y, w, kinds, taus, conts, ridge)
        assert np.allclose(fast.position(t), slow.position(t), atol=1e-5)
        assert np.allclose(fast.mids, slow.mids)


def test_chain_fit_keeps_its_constraints_and_falls_back_on_a_free_empty_piece():
    t = np.arange(30.0)
    y = np.column_stack([np.where(t < 10, 5.0, 5.0 + 3.0 * (t - 10) - 0.05 * (t - 10) ** 2), np.full(30, 2.0)])
    m = fit_piecewise(t, y, np.ones(30), np.array([STILL, MOVING]), np.array([10.0]), np.array([C0]))
    assert np.allclose(m.position(np.array([10.0]), "left"), m.position(np.array([10.0]), "right"))
    assert np.allclose(m.coef[0, 1:], 0.0)
    assert np.allclose(m.position(t), y, atol=1e-6)
    # a moving piece holding no sample between two FREE boundaries: singular for the kernel
    kinds, taus, conts = np.array([STILL, MOVING, STILL]), np.array([9.2, 9.6]), np.array([FREE, FREE])
    mids, coef = np.empty(3), np.empty((3, 3, 2))
    assert not K._fit_chain(t, np.ascontiguousarray(y), np.ones(30), kinds, taus, conts, 0.0, mids, coef)
    fast = fit_piecewise(t, y, np.ones(30), kinds, taus, conts)
    slow = fit_piecewise_reference(t, y, np.ones(30), kinds, taus, conts)
    assert np.allclose(fast.coef, slow.coef)


@pytest.mark.parametrize("flags", [(True, True, False), (True, False, False), (True, False, True), (False, True, False),
                                   (False, False, False)])
def test_profile_scan_matches_reference(flags):
    rng = np.random.default_rng(11)
    for _ in range(60):
        m = int(rng.integers(2, 40))
        t = np.sort(rng.choice(np.arange(3 * m), m, replace=False)).astype(float)
        y = np.cumsum(rng.normal(size=(m, 2)), axis=0) * 3.0
        w = rng.uniform(0.0, 1.0, m)
        w[rng.uniform(size=m) < 0.1] = 0.0
        grid = np.arange(t[0] - 1.0, t[-1] + 1.0, 0.3)
        ridge = float(rng.choice([0.0, 0.3]))
        th, rss, g = _profile_scan(t, y, w, grid, flags[0], flags[1], ridge, flags[2])
        th0, rss0, g0 = _profile_scan_reference(t, y, w, grid, flags[0], flags[1], ridge, flags[2])
        ok = np.isfinite(rss0)
        assert np.array_equal(np.isfinite(rss), ok)
        assert np.allclose(rss[ok], rss0[ok], rtol=1e-7, atol=1e-7)
        assert np.allclose(th[ok], th0[ok], atol=1e-5)
        assert np.allclose(g, g0)


@pytest.mark.parametrize("ridge", [0.0, 0.4])
def test_partition_costs_match_segment_costs(ridge):
    rng = np.random.default_rng(4)
    for _ in range(30):
        n = int(rng.integers(3, 150))
        t = np.sort(rng.choice(np.arange(2 * n), n, replace=False)).astype(float)
        y = np.cumsum(rng.normal(size=(n, 2)), axis=0) * 5.0
        w = rng.uniform(0.1, 1.0, n)
        L = int(rng.integers(4, 60))
        ref = segment_costs(t, y, w, L, ridge)
        out = np.empty((n, min(L, n)))
        PK._segment_costs(t, y, w, L, ridge, out)
        ok = np.isfinite(ref)
        assert np.array_equal(np.isfinite(out), ok)
        assert np.allclose(out[ok], ref[ok], rtol=1e-8, atol=1e-7)


def test_partition_back_pointers_are_the_dynamic_programme():
    rng = np.random.default_rng(9)
    cost = rng.uniform(0.0, 50.0, (40, 8))
    cost[np.arange(8)[None, :] > np.arange(40)[:, None]] = np.inf
    back = np.zeros(41, np.int64)
    PK._partition(cost, 0.5, 3.0, back)
    best = np.full(41, np.inf)
    best[0] = 0.0
    for e in range(40):
        cand = [best[e - l] + 0.5 * cost[e, l] + 3.0 for l in range(min(8, e + 1))]
        best[e + 1] = min(cand)
        assert back[e + 1] == e - int(np.argmin(cand))


def test_quadratic_gain_matches_reference():
    rng = np.random.default_rng(7)
    for _ in range(200):
        n = int(rng.integers(1, 60))
        t = np.sort(rng.choice(np.arange(2 * n + 2), n, replace=False)).astype(float) + 300.0
        y = np.cumsum(rng.normal(size=(n, 2)), axis=0) * 3.0 + 900.0
        w = rng.uniform(0.0, 1.0, n)
        w[rng.uniform(size=n) < 0.2] = 0.0
        assert quad_chis(t, y, w, [0], [n], 0.7)[0] == pytest.approx(quad_chi(t, y, w, 0.7), rel=1e-9, abs=1e-9)


def test_boundary_time_search_finds_the_grid_minimum_of_reference_fits():
    rng = np.random.default_rng(2)
    t = np.arange(40.0)
    tau = 19.4
    x = np.where(t < tau, 4.0 * t, 4.0 * tau - 3.0 * (t - tau)) + rng.normal(0.0, 0.3, 40)
    y = np.column_stack([x, np.full(40, 50.0) + rng.normal(0.0, 0.3, 40)])
    w = np.ones(40)
    kinds, taus, conts = np.array([MOVING, MOVING]), np.array([19.5]), np.array([C0])
    got = search_boundary_tau(t, y, w, kinds, taus, conts, 0, 19.025, 20.0, 0.25, 0.0, 2)
    grid = list(np.arange(19.025, 20.0 + 1e-9, 0.25))
    best = min(grid, key=lambda g: weighted_rss(t, y, w, fit_piecewise_reference(t, y, w, kinds, np.array([g]), conts)))
    fine = np.arange(max(19.025, best - 0.125), min(20.0, best + 0.125) + 1e-9, 0.05)
    ref = min(list(fine) + [best], key=lambda g: weighted_rss(t, y, w, fit_piecewise_reference(t, y, w, kinds,
                                                                                             np.array([g]), conts)))
    assert got == pytest.approx(ref, abs=1e-9)
    assert abs(got - tau) < 0.3
