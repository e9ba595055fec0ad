"""MOLT shared kernels against slow, obvious NumPy references."""
import cv2
import numpy as np
import pytest

from molt_core.tracker import kernels as mk

M32 = 0xFFFFFFFF


# ---------------------------------------------------------------- references

def ref_bin(h, s, v):
    hb = ((int(h) + mk.HUE_SHIFT) % 180) * mk.H_BINS // 180
    return hb * mk.S_BINS * mk.V_BINS + (int(s) * mk.S_BINS // 256) * mk.V_BINS + int(v) * mk.V_BINS // 256


def ref_rng(state):
    x = int(state[0])
    x ^= (x << 13) & M32
    x ^= x >> 17
    x ^= (x << 5) & M32
    state[0] = x
    return x


def ref_disc(state, radius):
    while True:
        u = 2.0 * ref_rng(state) / 4294967296.0 - 1.0
        v = 2.0 * ref_rng(state) / 4294967296.0 - 1.0
        if u * u + v * v <= 1.0:
            return u * radius, v * radius


def ref_window_hist(bins, cx, cy, half):
    ix, iy = int(np.floor(cx + 0.5)), int(np.floor(cy + 0.5))
    win = bins[max(iy - half, 0):max(iy + half + 1, 0), max(ix - half, 0):max(ix + half + 1, 0)]
    hist = np.bincount(win.ravel(), minlength=mk.N_BINS).astype(np.float64)
    return hist / max(win.size, 1), win.size


# ---------------------------------------------------------------- tests

def test_hsv_bins_match_reference_on_random_pixels():
    rng = np.random.default_rng(0)
    hsv = np.stack([rng.integers(0, 180, (17, 23)), rng.integers(0, 256, (17, 23)), rng.integers(0, 256, (17, 23))], -1).astype(np.uint8)
    got = mk.hsv_to_bins(hsv)
    want = np.vectorize(ref_bin)(hsv[..., 0], hsv[..., 1], hsv[..., 2])
    assert got.dtype == np.uint8 and np.array_equal(got, want)
    assert got.max() < mk.N_BINS


def test_red_either_side_of_hue_zero_shares_a_bin():
    assert ref_bin(2, 200, 150) == ref_bin(176, 200, 150) == mk.hsv_bin(2, 200, 150)


def test_hsv_to_bins_rejects_bad_input():
    with pytest.raises(ValueError, match="uint8"):
        mk.hsv_to_bins(np.zeros((4, 4, 3), np.float32))


def test_bgr_lut_agrees_with_opencv_hsv_away_from_bin_edges():
    rng = np.random.default_rng(1)
    frame = rng.integers(0, 256, (40, 50, 3)).astype(np.uint8)
    lut = mk.bgr_bin_lut()
    assert lut.shape == (mk.LUT_SIZE,) and lut.dtype == np.uint8
    via_lut = mk.bins_via_lut(frame, lut)
    # the LUT holds the bin of each 5-bit cell's centre: compare with OpenCV on those centres
    centre = (frame & 0xF8) + 4
    want = mk.hsv_to_bins(cv2.cvtColor(centre.astype(np.uint8), cv2.COLOR_BGR2HSV))
    assert np.array_equal(via_lut, want)
    # and on the raw pixels it agrees for the great majority (cells straddle few bin edges)
    raw = mk.hsv_to_bins(cv2.cvtColor(frame, cv2.COLOR_BGR2HSV))
    assert np.mean(raw == via_lut) > 0.8


def test_rng_sequence_and_disc_match_reference():
    s1 = mk.rng_state(42)
    s2 = s1.copy()
    got = [mk.rng_next(s1) for _ in range(100)]
    want = [ref_rng(s2) for _ in range(100)]
    assert got == want and all(0 < g <= M32 for g in got)
    out = np.zeros((500, 2))
    s1 = mk.rng_state(7)
    s2 = [int(s1[0])]
    mk.fill_disc(s1, 10.0, out)
    want = np.array([ref_disc(s2, 10.0) for _ in range(500)])
    np.testing.assert_allclose(out, want, rtol=0, atol=1e-12)
    assert np.all(np.hypot(out[:, 0], out[:, 1]) <= 10.0)
    # uniform in the disc: the inner half-radius disc holds about a quarter of the points
    assert 0.18 < np.mean(np.hypot(out[:, 0], out[:, 1]) < 5.0) < 0.32


def test_rng_state_differs_by_seed_and_is_never_zero():
    assert mk.rng_state(0)[0] != 0 and mk.rng_state(1)[0] != mk.rng_state(2)[0]


@pytest.mark.parametrize("cx,cy,half", [(10.2, 7.7, 3), (0.0, 0.0, 4), (38.6, 29.4, 5), (-3.0, 5.0, 2)])
def test_window_hist_matches_reference(cx, cy, half):
    rng = np.random.default_rng(2)
    bins = rng.integers(0, mk.N_BINS, (30, 40)).astype(np.uint8)
    hist = np.zeros(mk.N_BINS)
    n = mk.window_hist(bins, cx, cy, half, hist)
    want, wn = ref_window_hist(bins, cx, cy, half)
    assert n == wn
    np.testing.assert_allclose(hist, want, atol=1e-12)


def test_bhattacharyya_matches_reference_and_bounds():
    rng = np.random.default_rng(3)
    p = rng.random(mk.N_BINS)
    p /= p.sum()
    q = rng.random(mk.N_BINS)
    q /= q.sum()
    assert mk.bhattacharyya(p, q) == pytest.approx(np.sum(np.sqrt(p * q)), abs=1e-12)
    assert mk.bhattacharyya(p, p) == pytest.approx(1.0)
    a = np.zeros(mk.N_BINS)
    b = np.zeros(mk.N_BINS)
    a[0] = 1.0
    b[1] = 1.0
    assert mk.bhattacharyya(a, b) == 0.0


def test_disc_hist_matches_reference():
    rng = np.random.default_rng(4)
    bins = rng.integers(0, mk.N_BINS, (30, 40)).astype(np.uint8)
    got = mk.disc_hist(bins, 12.3, 9.8, 4.5)
    yy, xx = np.mgrid[0:30, 0:40]
    sel = (xx - 12.3) ** 2 + (yy - 9.8) ** 2 <= 4.5 ** 2
    want = np.bincount(bins[sel], minlength=mk.N_BINS) / sel.sum()
    np.testing.assert_allclose(got, want, atol=1e-12)
