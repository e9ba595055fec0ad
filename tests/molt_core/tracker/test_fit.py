"""molt_core.tracker.fit (the circle_fit improvement): the silhouette kernels against NumPy
references, and what the reports do in the tracker on small rendered scenes."""
import cv2
import numpy as np
import pytest

from molt_core.tracker import MoltParams
from molt_core.tracker import fit as mf
from molt_core.tracker.bench import DiscRenderer, run_tracker

HALVES = np.array([0.5, 0.3])
RAYS = 32
STEP = 0.25


def _ball_image(centres, r=9.0, size=(96, 72), seed=0, noise=2.0, spec=True):
    """A float-rendered shaded ball per centre (highlight up-left, as the disc renderer's) on a
    mottled green cloth, noise, uint8."""
    w, h = size
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    img = np.empty((h, w, 3))
    img[:] = (40.0, 120.0, 30.0)
    img += rng.normal(0.0, 3.0, (h, w, 1))
    for (x, y) in centres:
        d = np.hypot(xx - x, yy - y)
        cov = np.clip(r + 0.5 - d, 0.0, 1.0)[..., None]
        nz = np.sqrt(np.clip(1.0 - (d / r) ** 2, 0.0, 1.0))[..., None]
        col = np.array([30.0, 30.0, 200.0]) * (0.55 + 0.45 * nz)
        if spec:
            col = col + np.exp(-((xx - x + 0.3 * r) ** 2 + (yy - y + 0.3 * r) ** 2) / (0.08 * r * r))[..., None] * 120.0
        img = img * (1.0 - cov) + np.clip(col, 0, 255) * cov
    img += rng.normal(0.0, noise, img.shape)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


# ---------------------------------------------------------------- NumPy references

def _bilinear_ref(img, x, y):
    h, w = img.shape[:2]
    x = np.clip(x, 0.0, w - 1.0)
    y = np.clip(y, 0.0, h - 1.0)
    x0 = np.floor(x).astype(int)
    y0 = np.floor(y).astype(int)
    x1 = np.minimum(x0 + 1, w - 1)
    y1 = np.minimum(y0 + 1, h - 1)
    fx = (x - x0)[..., None]
    fy = (y - y0)[..., None]
    f = img.astype(np.float64)
    top = f[y0, x0] * (1 - fx) + f[y0, x1] * fx
    bot = f[y1, x0] * (1 - fx) + f[y1, x1] * fx
    return top * (1 - fy) + bot * fy


def edge_points_ref(img, cx, cy, radius, half, rays, step, taps, others):
    lo, hi = (1.0 - half) * radius, (1.0 + half) * radius
    ns = int(np.ceil((hi + 0.5 * step - lo) / step))
    s = lo + np.arange(ns) * step
    ang = np.arange(rays) * 2.0 * np.pi / rays
    ex, ey = np.cos(ang), np.sin(ang)
    kh = len(taps) // 2
    px, py, strength, kidx = (np.zeros(rays) for _ in range(4))
    for a in range(rays):
        samp = _bilinear_ref(img, cx + s * ex[a], cy + s * ey[a])           # (ns, 3)
        pad = np.pad(samp, ((kh, kh), (0, 0)), mode="reflect")              # BORDER_REFLECT_101
        sm = np.stack([np.convolve(pad[:, c], taps, mode="valid") for c in range(3)], axis=1)
        der = np.abs(np.diff(sm, axis=0)).max(axis=1) / step
        k = int(np.argmax(der))
        kk = min(max(k, 1), len(der) - 2)
        den = der[kk - 1] - 2 * der[kk] + der[kk + 1]
        frac = np.clip(0.5 * (der[kk - 1] - der[kk + 1]) / den, -0.5, 0.5) if abs(den) > 1e-9 else 0.0
        dist = lo + (kk + 0.5) * step + frac * step
        px[a], py[a], strength[a], kidx[a] = cx + dist * ex[a], cy + dist * ey[a], der[k], k
    nd = ns - 1
    valid = (kidx > 0) & (kidx < nd - 1) & (strength >= max(0.3 * np.median(strength), mf.EDGE_MIN))
    for (ox, oy, orad) in others:
        valid &= (px - ox) ** 2 + (py - oy) ** 2 >= orad ** 2
    return px, py, valid


def fit_circle_ref(px, py, valid, cx0, cy0, r0, min_points):
    """The robust Kasa fit with least squares (numpy.linalg.lstsq) instead of Cramer's rule."""
    def med(v, m):
        return float(np.median(v[m])) if m.any() else 0.0
    res0 = np.hypot(px - cx0, py - cy0) - r0
    dev = np.abs(res0 - med(res0, valid))
    lim0 = max(1.0, 3.0 * 1.4826 * med(dev, valid))
    keep = valid & (dev <= lim0)
    ok = False
    cx = cy = r = 0.0
    for _ in range(4):
        n = int(keep.sum())
        xm, ym = px[keep].mean(), py[keep].mean()
        u, v = px[keep] - xm, py[keep] - ym
        sol = np.linalg.lstsq(np.column_stack([u, v, np.ones(n)]), u * u + v * v, rcond=None)[0]
        cx, cy = xm + sol[0] / 2, ym + sol[1] / 2
        r = np.sqrt(sol[2] + (sol[0] ** 2 + sol[1] ** 2) / 4)
        ok = n >= min_points
        absr = np.abs(np.hypot(px - cx, py - cy) - r)
        keep = valid & (absr <= max(0.5, 2.5 * 1.4826 * med(absr, keep))) & (dev <= lim0)
    return cx, cy, r, bool(ok and keep.sum() >= min_points)


# ---------------------------------------------------------------- kernels

def test_taps_are_opencvs_gaussian_and_bad_steps_are_refused():
    taps = mf.silhouette_taps()
    assert len(taps) == 27
    assert np.allclose(taps, cv2.getGaussianKernel(27, 0.8 / 0.25, cv2.CV_64F).ravel(), atol=1e-12)
    assert len(mf.silhouette_taps(0.5)) == 15
    with pytest.raises(ValueError, match=r"step_px=0.0 must be in \[0.01, 2\] px"):
        mf.silhouette_taps(0.0)


@pytest.mark.parametrize("cx,cy,half,others", [
    (40.3, 35.7, 0.5, ()),
    (41.9, 33.2, 0.3, ()),
    (9.8, 8.6, 0.5, ()),                              # rays off the frame: clamped samples
    (40.3, 35.7, 0.5, ((58.3, 35.7, 10.5),)),         # a ball touching on the right (claimed a bit larger)
])
def test_edge_points_match_the_numpy_reference(cx, cy, half, others):
    img = _ball_image([(40.0, 36.0), (58.3, 35.7), (9.5, 9.0)], seed=3)
    taps = mf.silhouette_taps(STEP)
    oth = np.asarray(others, np.float64).reshape(-1, 3)
    px, py, valid = np.zeros(RAYS), np.zeros(RAYS), np.zeros(RAYS, bool)
    assert mf.edge_points(img, cx, cy, 9.0, half, RAYS, STEP, taps, oth, px, py, valid)
    rx, ry, rv = edge_points_ref(img, cx, cy, 9.0, half, RAYS, STEP, taps, others)
    np.testing.assert_allclose(px, rx, atol=1e-9)
    np.testing.assert_allclose(py, ry, atol=1e-9)
    np.testing.assert_array_equal(valid, rv)
    if others:
        assert 0 < (~valid).sum() < RAYS // 2   # the rays into the neighbour are left out


def test_fit_circle_matches_the_numpy_reference_with_outliers():
    rng = np.random.default_rng(5)
    ang = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    px = 30.2 + 8.7 * np.cos(ang) + rng.normal(0, 0.1, 32)
    py = 20.9 + 8.7 * np.sin(ang) + rng.normal(0, 0.1, 32)
    px[:5] += 3.0          # a shadow's edge
    valid = np.ones(32, bool)
    valid[7] = False
    res = np.zeros(4)
    mf.fit_circle(px, py, valid, 30.0, 21.0, 9.0, 10, res)
    ref = fit_circle_ref(px, py, valid, 30.0, 21.0, 9.0, 10)
    np.testing.assert_allclose(res[:3], ref[:3], atol=1e-9)
    assert res[3] == 1.0 and ref[3]
    assert np.hypot(res[0] - 30.2, res[1] - 20.9) < 0.1
    few = np.zeros(32, bool)
    few[:6] = True
    mf.fit_circle(px, py, few, 30.0, 21.0, 9.0, 10, res)
    assert res[3] == 0.0


def test_fit_silhouettes_centres_a_shaded_ball_and_refuses_a_blank_frame():
    img = _ball_image([(40.37, 35.81)], seed=1)
    taps = mf.silhouette_taps(STEP)
    out = np.zeros((2, 4))
    xy = np.array([[42.0, 34.5], [40.37, 35.81]])
    mf.fit_silhouettes(img, xy, np.array([9.0, 9.0]), HALVES, np.array([0, 1]), RAYS, STEP, taps, np.zeros((0, 3)), out)
    assert np.all(out[:, 3] == 1.0)
    assert np.all(np.hypot(out[:, 0] - 40.37, out[:, 1] - 35.81) < 0.1)
    blank = np.full_like(img, 90)
    mf.fit_silhouettes(blank, xy, np.array([9.0, 9.0]), HALVES, np.array([0, 0]), RAYS, STEP, taps, np.zeros((0, 3)), out)
    assert np.all(out[:, 3] == 0.0)
    np.testing.assert_array_equal(out[:, :2], xy)
    np.testing.assert_array_equal(out[:, 2], 9.0)


def test_a_fit_on_a_ball_touching_another_keeps_clear_of_it():
    img = _ball_image([(40.0, 36.0), (58.0, 36.0)], seed=2)
    taps = mf.silhouette_taps(STEP)
    out = np.zeros((1, 4))
    start = np.array([[41.0, 36.4]])
    mf.fit_silhouettes(img, start, np.array([9.0]), HALVES, np.array([0]), RAYS, STEP, taps,
                       np.array([[58.0, 36.0, 9.0]]), out)
    assert out[0, 3] == 1.0 and np.hypot(out[0, 0] - 40.0, out[0, 1] - 36.0) < 0.15
    # a neighbour claimed where the fit would overlap it: the fit is refused (hard bodies)
    mf.fit_silhouettes(img, start, np.array([9.0]), HALVES, np.array([0]), RAYS, STEP, taps,
                       np.array([[50.0, 36.0, 9.0]]), out)
    assert out[0, 3] == 0.0 and tuple(out[0, :2]) == (41.0, 36.4)


def test_new_state_scales_the_radius_by_diameter_and_marks_reset_locks():
    st = mf.new_state(np.array([[10.0, 20.0], [30.0, 40.0], [50.0, 60.0]]), np.array([7.0, 8.0, 7.5]),
                      np.array([50.0, 50.0, 100.0]), np.array([8.0, 8.0, 8.0]), -1.0, 8)
    assert st.shape == (3, mf.NS)
    np.testing.assert_allclose(st[:, mf.S_R], [7.0, 7.0, 14.0])     # the median, 0.14 px/mm
    assert np.all(st[:, mf.S_N] == 8) and not st[:, mf.S_OK].any()  # reset locks never refitted
    st = mf.new_state(np.array([[10.0, 20.0]]), np.array([7.0]), np.array([50.0]), np.array([8.0]), 2.0, 8)
    assert st[0, mf.S_N] == 2.0 and tuple(st[0, [mf.S_SX, mf.S_SY]]) == (20.0, 40.0)


# ---------------------------------------------------------------- in the tracker

def _rolling_to_rest(n_still=3, n_move=10, n_rest=16, seed=4):
    """Snooker disc scene: the cue ball, still, is sent off and rolls to rest (decelerating);
    a red stays still away from it."""
    ren = DiscRenderer("snooker")
    rng = np.random.default_rng(seed)
    mid = ren.geom.corners().mean(axis=0)
    v0 = 6.0
    t = np.clip(np.arange(n_still + n_move + n_rest, dtype=np.float64) - n_still, 0.0, n_move)
    s = v0 * t - 0.5 * (v0 / n_move) * t * t
    white = np.column_stack([mid[0] - 60.0 + s + 0.37, mid[1] + 0.21 + 0.3 * s])
    red = np.tile([mid[0] + 120.0, mid[1] - 70.0], (len(t), 1))
    r_red, r_white = ren.radius_px("red_1"), ren.radius_px("white")
    frames = [ren.frame([[(red[f, 0], red[f, 1], r_red, "red"), (white[f, 0], white[f, 1], r_white, "white")]], rng)
              for f in range(len(t))]
    balls = [("red_1", "red", float(red[0, 0]), float(red[0, 1]), r_red),
             ("white", "white", float(white[0, 0]), float(white[0, 1]), r_white)]
    return ren, frames, balls, white, n_still + n_move


def test_circle_fit_reports_a_ball_come_to_rest_on_its_disc_and_still():
    ren, frames, balls, white, stop = _rolling_to_rest()
    on = run_tracker(MoltParams.shipped("snooker", ren.ppm), frames, balls, ren.geom).result()["white"]
    off = run_tracker(MoltParams.shipped("snooker", ren.ppm, circle_fit=False), frames, balls, ren.geom).result()["white"]
    e_on = np.linalg.norm(on.xy_px - white, axis=1)
    e_off = np.linalg.norm(off.xy_px - white, axis=1)
    rest = slice(stop + 10, None)
    # at rest: on the disc, and the same centre every frame once the lock's mean has settled
    assert e_on[rest].max() < 0.1
    assert np.all(on.xy_px[rest] == on.xy_px[rest][0])
    # the colour centroid is pulled towards the highlight; the silhouette is not
    assert e_off[rest].mean() > 2.0 * e_on[rest].mean()
    assert e_on[4:stop].mean() < 0.15


def test_paper_mode_turns_circle_fit_off():
    p = MoltParams.paper("snooker", 0.3)
    assert not p.circle_fit
    with pytest.raises(ValueError, match="turn off circle_fit"):
        MoltParams.paper("snooker", 0.3, circle_fit=True)


# ---------------------------------------------------------------- sharp fast balls (noise-free frames)

def edge_rms_ref(img, cx, cy, radius, half, rays, step, taps, others):
    px, py, valid = edge_points_ref(img, cx, cy, radius, half, rays, step, taps, others)
    if 2 * int(valid.sum()) < rays:
        return -1.0
    d = np.hypot(px[valid] - cx, py[valid] - cy) - radius
    return float(np.sqrt(np.mean(d * d)))


def _streak_image(x0, y0, length, r=9.0, size=(120, 72), n_sub=24):
    """One ball swept along +x over ``length`` px during the exposure (n_sub sub-samples averaged),
    no noise: its mid-exposure centre is (x0 + length / 2, y0)."""
    subs = [_ball_image([(x0 + length * (k + 0.5) / n_sub, y0)], r=r, size=size, noise=0.0, seed=1).astype(np.float64)
            for k in range(n_sub)]
    return np.clip(np.mean(subs, axis=0) + 0.5, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("length", [0.0, 12.0])
def test_edge_rms_matches_the_numpy_reference_and_tells_a_sharp_ball_from_a_streak(length):
    taps = mf.silhouette_taps(0.5)
    img = _streak_image(40.3, 35.6, length)
    cx, cy = 40.3 + length / 2.0, 35.6
    out = np.zeros((1, 4))
    mf.fit_silhouettes(img, np.array([[cx + 0.6, cy - 0.4]]), np.array([9.0]), HALVES, np.array([0]), RAYS, 0.5, taps,
                       np.zeros((0, 3)), out)
    fx, fy, fr = out[0, :3]
    got = mf.edge_rms(img, fx, fy, fr, 0.3, RAYS, 0.5, taps, np.zeros((0, 3)))
    assert got == pytest.approx(edge_rms_ref(img, fx, fy, fr, 0.3, RAYS, 0.5, taps, ()), abs=1e-9)
    if length == 0.0:
        assert 0.0 <= got < 0.01 * 9.0           # a frozen ball: its edges on the circle
    else:
        assert got > 0.03 * 9.0 or got < 0.0     # a streak 1.3 radii long: no circle follows its ends
    assert mf.edge_rms(np.zeros_like(img), fx, fy, fr, 0.3, RAYS, 0.5, taps, np.zeros((0, 3))) == -1.0


def test_frame_noise_is_the_change_from_the_still_less_the_light():
    from molt_core.tracker.cores import frame_noise
    rng = np.random.default_rng(3)
    still = _ball_image([(40.0, 30.0)], noise=0.0, seed=2)
    xy = np.column_stack([rng.integers(0, 96, 400), rng.integers(0, 72, 400)]).astype(np.int64)
    xy = xy[np.hypot(xy[:, 0] - 40.0, xy[:, 1] - 30.0) > 12.0]     # baize pixels, as the light samples
    ref = still[xy[:, 1], xy[:, 0]].astype(np.float64)
    assert frame_noise(still, xy, ref) == 0.0
    brighter = np.clip(still.astype(np.int64) + 7, 0, 255).astype(np.uint8)    # the light, not noise
    assert frame_noise(brighter, xy, ref) < 0.2
    noisy = np.clip(still + rng.normal(0.0, 2.0, still.shape) + 0.5, 0, 255).astype(np.uint8)
    assert 1.7 < frame_noise(noisy, xy, ref) < 2.3
    assert frame_noise(still, np.zeros((0, 2), np.int64), np.zeros((0, 3))) == 0.0


def _fast_pass(n_sub, seed=5):
    """Snooker disc scene, no noise, no JPEG: the cue ball still for 3 frames, then 22 px a frame
    (three radii: the motion model calls it streaked at the default exposure); n_sub exposure
    sub-samples over half the frame interval (1: frozen)."""
    ren = DiscRenderer("snooker")
    rng = np.random.default_rng(seed)
    mid = ren.geom.corners().mean(axis=0)
    r_w, r_r = ren.radius_px("white"), ren.radius_px("red_1")
    t = np.clip(np.arange(12, dtype=np.float64) - 3.0, 0.0, None)
    white = np.column_stack([mid[0] - 150.0 + 22.0 * t + 0.31, mid[1] + 0.17 + 4.0 * t])
    red = (mid[0] + 100.0, mid[1] - 90.0)
    frames = []
    for f in range(len(t)):
        moving = f > 3
        subs = []
        for k in range(n_sub if moving else 1):
            off = (k + 0.5) / n_sub - 0.5 if moving else 0.0   # across half the interval, centred
            subs.append([(red[0], red[1], r_r, "red"),
                         (white[f, 0] + 11.0 * off, white[f, 1] + 2.0 * off, r_w, "white")])
        frames.append(ren.frame(subs, rng, noise_sigma=0.0, jpeg_quality=0))
    balls = [("red_1", "red", red[0], red[1], r_r), ("white", "white", float(white[0, 0]), float(white[0, 1]), r_w)]
    return ren, frames, balls, white


def _white_errors(ren, frames, balls, white, monkeypatch, sharp):
    from molt_core.tracker import cores
    monkeypatch.setattr(cores, "FIT_SHARP_RMS", cores.FIT_SHARP_RMS if sharp else 0.0)
    tr = run_tracker(MoltParams.shipped("snooker", ren.ppm), frames, balls, ren.geom)
    got = tr.result()["white"]
    return np.linalg.norm(got.xy_px - white, axis=1), got.xy_px


def test_a_fast_ball_frozen_by_a_short_exposure_reports_its_silhouette(monkeypatch):
    ren, frames, balls, white = _fast_pass(1)
    on, _ = _white_errors(ren, frames, balls, white, monkeypatch, True)
    off, _ = _white_errors(ren, frames, balls, white, monkeypatch, False)
    fast = slice(5, None)
    assert on[fast].max() < 0.3
    assert off[fast].mean() > 2.0 * on[fast].mean()   # the streak model's centre on a sharp ball


def test_a_streaked_ball_is_not_reported_from_a_circle_fit(monkeypatch):
    ren, frames, balls, white = _fast_pass(16)
    _, on = _white_errors(ren, frames, balls, white, monkeypatch, True)
    _, off = _white_errors(ren, frames, balls, white, monkeypatch, False)
    np.testing.assert_array_equal(on, off)


def test_on_noise_free_frames_a_lock_reports_its_latest_fit_and_fits_finer():
    """Clean-tier carom render (no noise, 4 ms shutter): the red rolls to rest, its last frames
    creeping 0.19, 0.12, 0.05 px; the lock forms in that creep. Mean error over its rest frames:
    0.057 px reporting the lock's latest fit with the fine sampling (64 rays, 0.25 px), 0.067
    with the mean of its fits but the first, 0.109 with the mean of them all; 0.078 with the
    usual sampling (32 rays, 0.5 px)."""
    from molt_core.pipeline import PipelineOptions, track_frames
    from molt_core.sim import simulate_shot
    from molt_core.table import modality_preset

    m = modality_preset("carom")
    clip = simulate_shot(m, 0, tier="clean")
    got = track_frames(clip.frames, m, clip.fps, PipelineOptions(seed=0, insights=False)).ball("red")
    true = clip.truth.ball("red")
    step = np.r_[np.inf, np.linalg.norm(np.diff(true.xy_px, axis=0), axis=1)]
    moved = np.flatnonzero(step > 0.05)
    rest = true.frames[true.frames > true.frames[moved[-1]]]
    assert len(rest) >= 20
    pos = {int(f): xy for f, xy in zip(got.frames, got.xy_px)}
    err = [np.hypot(*(pos[int(f)] - true.xy_px[np.flatnonzero(true.frames == f)[0]])) for f in rest]
    assert np.mean(err) < 0.062


def test_the_fits_sample_finer_on_noise_free_frames_only():
    from molt_core.tracker import cores
    ren = DiscRenderer("snooker")
    mid = ren.geom.corners().mean(axis=0)
    r = ren.radius_px("red_1")
    balls = [("red_1", "red", float(mid[0]), float(mid[1]), r)]
    for sigma, want in ((0.0, (64, 0.25)), (2.0, (32, 0.5))):
        rng = np.random.default_rng(1)
        frames = [ren.frame([[(mid[0], mid[1], r, "red")]], rng, noise_sigma=sigma, jpeg_quality=0) for _ in range(3)]
        frames[0] = ren.frame([[(mid[0], mid[1], r, "red")]], np.random.default_rng(1), noise_sigma=0.0, jpeg_quality=0)
        core = run_tracker(MoltParams.shipped("snooker", ren.ppm), frames, balls, ren.geom)._core
        assert isinstance(core, cores.ShippedCore)
        assert core.fit_sampling[:2] == want
        assert (core.sharp_rms > 0.0) == (sigma == 0.0)


def test_on_noise_free_frames_a_fit_started_far_from_the_tracker_takes_the_wide_pass():
    """Clean carom render seed 3: at the strike (frame 21) the tracker's centre lags the white by
    2.7 px and the fit corrects it; frame 22's fit, started from that correction moved as the
    tracker moved (2.8 px ahead of the ball), ended 1.24 px off with the narrow pass alone."""
    from molt_core.pipeline import PipelineOptions, track_frames
    from molt_core.sim import simulate_shot
    from molt_core.table import modality_preset

    m = modality_preset("carom")
    clip = simulate_shot(m, 3, tier="clean")
    got = track_frames(clip.frames, m, clip.fps, PipelineOptions(seed=0, insights=False)).ball("white")
    true = clip.truth.ball("white")
    pos = {int(f): xy for f, xy in zip(got.frames, got.xy_px)}
    err = np.array([np.hypot(*(pos[int(f)] - xy)) for f, xy in zip(true.frames, true.xy_px) if 20 <= f <= 40])
    assert err.max() < 0.3


def _clean_render_errors(modality, seed, ball, first, last):
    """A clean render tracked through the pipeline: (the true BallTrack of ``ball``, the
    distances (px) of the ball it was matched to from it over frames first..last)."""
    from molt_core.metrics import evaluate_tracks
    from molt_core.pipeline import PipelineOptions, track_frames
    from molt_core.sim import simulate_shot
    from molt_core.table import modality_preset

    m = modality_preset(modality)
    clip = simulate_shot(m, seed, tier="clean")
    shot = track_frames(clip.frames, m, clip.fps, PipelineOptions(seed=0, insights=False))
    got = shot.ball(evaluate_tracks(clip.truth, shot)["identity"][ball])
    true = clip.truth.ball(ball)
    pos = {int(f): xy for f, xy in zip(got.frames, got.xy_px)}
    return true, np.array([np.hypot(*(pos[int(f)] - xy)) for f, xy in zip(true.frames, true.xy_px)
                           if first <= f <= last])


def test_on_noise_free_frames_a_settled_lock_nudged_by_a_neighbour_is_refitted():
    """Clean snooker render seed 1: red_13, locked at the reset in the pack, is nudged 0.41 px by a
    neighbour (frames 31-34), under the tracker's lock tolerance, so its lock holds; the settled
    report stayed 0.44 px off (the old place) until the ball moved again at frame 51."""
    true, err = _clean_render_errors("snooker", 1, "red_13", 36, 50)
    assert np.linalg.norm(true.xy_px[true.frames == 36] - true.xy_px[true.frames == 30]) > 0.35   # it was nudged
    assert err.max() < 0.2


def test_on_noise_free_frames_a_fit_that_moved_from_its_start_is_run_again_from_its_end():
    """Clean carom render seed 7: after a kiss the red's tracker centre lags it by 2-3.7 px every
    other frame (frames 73-81); the fit from there, one narrow pass from the chained start, moved
    only part of the way (it leans to its start) and ended 0.8-1.9 px off; run again from its end
    until it stays, it ends on the ball."""
    _, err = _clean_render_errors("carom", 7, "red", 72, 90)
    assert err.max() < 0.3
