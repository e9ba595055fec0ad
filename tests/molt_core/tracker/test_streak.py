"""molt_core.tracker.streak (a streaked mover's centre at mid-exposure): the kernels against a NumPy
reference, and what the measure does on swept balls with a shadow."""
import numpy as np
import pytest

from molt_core.tracker import fit as mf
from molt_core.tracker import layout as ml
from molt_core.tracker import streak as mk
from molt_core.tracker.cores import STREAK_NOISE
from molt_core.tracker.search import M_BG, N_MEMO
from tests.molt_core.tracker.test_fit import _bilinear_ref  # one bilinear sampler for both kernels' references

CLOTH = np.array([40.0, 120.0, 30.0])   # BGR
RAYS = 32
STEP = 0.5
TAPS = mf.silhouette_taps(STEP)


def _swept_image(x0, y0, length, r=9.0, size=(110, 72), ball=(30.0, 30.0, 200.0), shadow=(3.5, 2.5), seed=0,
                 noise=2.0, n_sub=24):
    """A shaded ball with a soft shadow (the cloth darkened to 0.55 in a disc offset by ``shadow``
    px) swept along +x over ``length`` px during the exposure (n_sub sub-samples averaged), on a
    mottled cloth, noise: its mid-exposure centre is (x0 + length / 2, y0)."""
    w, h = size
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    cloth = np.empty((h, w, 3))
    cloth[:] = CLOTH
    cloth *= 1.0 + 0.03 * rng.standard_normal((h, w, 1))
    acc = np.zeros((h, w, 3))
    for k in range(n_sub):
        x = x0 + length * (k + 0.5) / n_sub
        img = cloth.copy()
        ds = np.hypot(xx - x - shadow[0], yy - y0 - shadow[1])
        img *= (1.0 - 0.45 * np.clip((r + 2.0 - ds) / 4.0, 0.0, 1.0))[..., None]
        d = np.hypot(xx - x, yy - y0)
        cov = np.clip(r + 0.5 - d, 0.0, 1.0)[..., None]
        nz = np.sqrt(np.clip(1.0 - (d / r) ** 2, 0.0, 1.0))[..., None]
        col = np.array(ball) * (0.55 + 0.45 * nz)
        col = col + np.exp(-((xx - x + 0.3 * r) ** 2 + (yy - y0 + 0.3 * r) ** 2) / (0.08 * r * r))[..., None] * 60.0
        acc += img * (1.0 - cov) + np.clip(col, 0, 255) * cov
    out = acc / n_sub + rng.normal(0.0, noise, acc.shape)
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def _unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


# ---------------------------------------------------------------- NumPy references

def chroma_edges_ref(img, cx, cy, radius, length, rays, step, taps, cloth, others):
    lo, hi = mk.STREAK_LO * radius, mk.STREAK_HI * radius + 0.5 * length
    ns = int(np.ceil((hi + 0.5 * step - lo) / step))
    s = lo + np.arange(ns) * step
    kh = len(taps) // 2
    px, py, strength, span = (np.zeros(rays) for _ in range(4))
    edge = np.zeros(rays, bool)
    for a in range(rays):
        ang = a * 2.0 * np.pi / rays
        samp = _bilinear_ref(img, cx + s * np.cos(ang), cy + s * np.sin(ang))          # (ns, 3)
        q = samp - (samp @ cloth)[:, None] * cloth[None, :]                            # off the cloth's shade
        prof = np.convolve(np.pad(np.linalg.norm(q, axis=1), kh, mode="reflect"), taps, mode="valid")
        fall = np.maximum(-np.diff(prof), 0.0) / step
        k = int(np.argmax(fall))
        ramp = fall >= mk.STREAK_THR * fall[k]
        i0, i1 = k, k
        while i0 > 0 and ramp[i0 - 1]:
            i0 -= 1
        while i1 < len(fall) - 1 and ramp[i1 + 1]:
            i1 += 1
        wts = fall[i0:i1 + 1] - mk.STREAK_THR * fall[k]
        pos = np.arange(i0, i1 + 1) + 0.5
        dist = lo + (np.sum(wts * pos) / wts.sum() if wts.sum() > 0 else k + 0.5) * step
        px[a], py[a] = cx + dist * np.cos(ang), cy + dist * np.sin(ang)
        strength[a], span[a], edge[a] = fall[k], prof.max() - prof.min(), i0 > 0 and i1 < len(fall) - 1
    valid = edge & (strength >= max(0.3 * np.median(strength), mf.EDGE_MIN))
    for (ox, oy, orad) in others:
        valid &= (px - ox) ** 2 + (py - oy) ** 2 >= orad ** 2
    return px, py, valid, float(np.median(span))


# ---------------------------------------------------------------- kernels

@pytest.mark.parametrize("cx, cy, length, others", [
    (50.3, 35.6, 0.0, ()),
    (54.1, 36.2, 8.0, ()),
    (55.0, 35.0, 12.0, ((72.0, 40.0, 9.0),)),
])
def test_chroma_edges_match_the_numpy_reference(cx, cy, length, others):
    img = _swept_image(50.3, 35.6, length, seed=4)
    cloth = _unit(CLOTH)
    oth = np.array(others, np.float64).reshape(-1, 3)
    pxs, pys = np.zeros(RAYS), np.zeros(RAYS)
    valid = np.zeros(RAYS, bool)
    got = mk.chroma_edges(img, cx, cy, 9.0, length, RAYS, STEP, TAPS, cloth, oth, pxs, pys, valid)
    rpx, rpy, rvalid, rspan = chroma_edges_ref(img, cx, cy, 9.0, length, RAYS, STEP, TAPS, cloth, others)
    assert got == pytest.approx(rspan, abs=1e-6)
    np.testing.assert_array_equal(valid, rvalid)
    np.testing.assert_allclose(pxs, rpx, atol=1e-6)
    np.testing.assert_allclose(pys, rpy, atol=1e-6)
    assert valid.sum() >= RAYS // 2


@pytest.mark.parametrize("length", [5.0, 9.0, 13.0])
@pytest.mark.parametrize("start", [(0.0, 0.0), (1.5, -1.0), (-1.8, 0.6)])
def test_a_swept_ball_is_centred_at_mid_exposure_from_a_start_near_it(length, start):
    """Streaks of 0.55 to 1.45 radii, a shadow leading the ball (down-right), noise: the streak fit
    is within 0.2 px of the exposure's middle (0.4 px for the longest from starts 1.8 px off;
    measured 0.05-0.15 and 0.2-0.37); one narrow circle fit (the silhouette, as tracker.fit chains
    it) from those starts stays 0.7-1.8 px off, leaning to them."""
    x0, y0 = 44.2, 35.4
    img = _swept_image(x0, y0, length, seed=7)
    mid = np.array([x0 + length / 2.0, y0])
    res = np.zeros(4)
    sx, sy = mid + np.array(start)
    mk.streak_centre(img, sx, sy, 9.0, length, RAYS, STEP, TAPS, _unit(CLOTH), np.zeros((0, 3)), res)
    assert res[3] == 1.0
    assert res[2] >= mk.STREAK_CONTRAST
    err = np.hypot(res[0] - mid[0], res[1] - mid[1])
    assert err < (0.2 if length < 10.0 else 0.4)
    if start != (0.0, 0.0):
        out = np.zeros((1, 4))
        mf.fit_silhouettes(img, np.array([[sx, sy]]), np.array([9.0]), np.array([0.3]), np.array([0]), RAYS, STEP,
                           TAPS, np.zeros((0, 3)), out)
        assert np.hypot(out[0, 0] - mid[0], out[0, 1] - mid[1]) > max(0.6, 2.0 * err)


def test_a_ball_of_the_cloths_shade_or_a_fit_far_from_its_start_is_refused():
    # a black ball on green: its colour is the cloth's, darker; there is too little off its shade
    img = _swept_image(44.2, 35.4, 8.0, ball=(18.0, 22.0, 18.0), seed=2)
    res = np.zeros(4)
    mk.streak_centre(img, 48.2, 35.4, 9.0, 8.0, RAYS, STEP, TAPS, _unit(CLOTH), np.zeros((0, 3)), res)
    assert res[3] == 0.0 and res[2] < mk.STREAK_CONTRAST
    assert (res[0], res[1]) == (48.2, 35.4)
    # a start more than STREAK_MOVE radii from where the fit goes: the start stands
    img = _swept_image(44.2, 35.4, 8.0, seed=2)
    mk.streak_centre(img, 48.2 + 3.5, 35.4, 9.0, 8.0, RAYS, STEP, TAPS, _unit(CLOTH), np.zeros((0, 3)), res)
    assert res[3] == 0.0 and (res[0], res[1]) == (48.2 + 3.5, 35.4)


def _arrays(balls):
    """ball_f, ball_i, out for (x, y, vx, vy, locked) balls of radius 9 on the table, all found."""
    nb = len(balls)
    ball_f = np.zeros((nb, ml.NF))
    ball_i = np.zeros((nb, ml.NI), np.int64)
    out = np.zeros((nb, ml.NO))
    for b, (x, y, vx, vy, locked) in enumerate(balls):
        ball_f[b, [ml.F_OX, ml.F_OY, ml.F_VX, ml.F_VY, ml.F_R]] = (x, y, vx, vy, 9.0)
        ball_i[b, ml.I_STATE] = ml.ON_TABLE
        ball_i[b, ml.I_LOCKED] = locked
        out[b, [ml.O_X, ml.O_Y, ml.O_FOUND]] = (x, y, 1.0)
    return ball_f, ball_i, out


def test_report_streaks_moves_only_the_reports_of_streaked_movers():
    length = 9.0
    img = _swept_image(30.2, 30.4, length, size=(140, 90), seed=3)
    mid = (30.2 + length / 2.0, 30.4)
    memo = np.zeros(img.shape[:2] + (N_MEMO,))
    memo[:, :, M_BG:M_BG + 3] = CLOTH
    # the mover reported 1.2 px ahead of its middle (18 px a frame, half the interval exposed), a
    # slow mover and a locked ball elsewhere (no streak: untouched)
    ball_f, ball_i, out = _arrays([(mid[0] + 1.2, mid[1], 18.0, 0.0, 0), (100.0, 60.0, 2.0, 0.0, 0),
                                   (110.0, 25.0, 0.0, 0.0, 1)])
    before = out.copy()
    n = mk.report_streaks(img, ball_f, ball_i, out, memo, 0.5, RAYS, STEP, TAPS)
    assert n == 1
    assert np.hypot(out[0, ml.O_X] - mid[0], out[0, ml.O_Y] - mid[1]) < 0.2
    assert (ball_f[0, ml.F_OX], ball_f[0, ml.F_OY]) == (out[0, ml.O_X], out[0, ml.O_Y])
    np.testing.assert_array_equal(out[1:], before[1:])
    # the same ball not seen this frame, or with no exposure to streak it: nothing changes
    for found, exposure in ((0.0, 0.5), (1.0, 0.0)):
        ball_f, ball_i, out = _arrays([(mid[0] + 1.2, mid[1], 18.0, 0.0, 0)])
        out[0, ml.O_FOUND] = found
        assert mk.report_streaks(img, ball_f, ball_i, out, memo, exposure, RAYS, STEP, TAPS) == 0
        assert out[0, ml.O_X] == mid[0] + 1.2


def _disc_pass(speed_px, seed, noise_sigma):
    """Carom disc scene (tracker.bench.DiscRenderer, JPEG 85 when noisy): the white still for 4
    frames, then ``speed_px`` a frame, swept over half the interval (16 sub-samples), the red
    still. Returns the renderer, frames, reset list and the white's mid-exposure centres."""
    from molt_core.tracker.bench import DiscRenderer
    ren = DiscRenderer("carom")
    rng = np.random.default_rng(seed)
    mid = ren.geom.corners().mean(axis=0)
    r_w, r_r = ren.radius_px("white"), ren.radius_px("red")
    t = np.clip(np.arange(16, dtype=np.float64) - 3.0, 0.0, None)
    white = np.column_stack([mid[0] - 150.0 + speed_px * t + 0.31, mid[1] + 0.17 + 0.3 * speed_px * t])
    red = (mid[0] + 100.0, mid[1] - 90.0)
    frames = []
    for f in range(len(t)):
        n_sub = 16 if f > 3 else 1
        subs = []
        for k in range(n_sub):
            off = (k + 0.5) / n_sub - 0.5 if n_sub > 1 else 0.0
            subs.append([(red[0], red[1], r_r, "red"),
                         (white[f, 0] + 0.5 * speed_px * off, white[f, 1] + 0.15 * speed_px * off, r_w, "white")])
        frames.append(ren.frame(subs, rng, noise_sigma=noise_sigma, jpeg_quality=85 if noise_sigma > 0 else 0))
    balls = [("red", "red", red[0], red[1], r_r), ("white", "white", float(white[0, 0]), float(white[0, 1]), r_w)]
    return ren, frames, balls, white


def _white_track(scene, monkeypatch, streak_fit):
    from molt_core.tracker import MoltParams, cores
    from molt_core.tracker.bench import run_tracker
    ren, frames, balls, white = scene
    monkeypatch.setattr(cores, "STREAK_NOISE", STREAK_NOISE if streak_fit else 0.0)
    tr = run_tracker(MoltParams.shipped("carom", ren.ppm), frames, balls, ren.geom)
    return tr.result()["white"].xy_px


def test_the_tracker_reports_a_streaked_mover_at_its_streaks_middle_on_noisy_frames(monkeypatch):
    """14 px a frame (a 7 px streak, 0.86 radii), noise 1.5 and JPEG: mean error over the moving
    frames with the streak fit 0.064-0.067 px on seeds 5-7, without it 0.076-0.139."""
    on, off = [], []
    for seed in (5, 6, 7):
        scene = _disc_pass(14.0, seed, 1.5)
        white = scene[3]
        on.append(np.linalg.norm(_white_track(scene, monkeypatch, True) - white, axis=1)[5:].mean())
        off.append(np.linalg.norm(_white_track(scene, monkeypatch, False) - white, axis=1)[5:].mean())
    assert np.mean(on) < 0.08
    assert np.mean(on) < 0.75 * np.mean(off)


def test_the_streak_fit_leaves_noise_free_frames_alone(monkeypatch):
    scene = _disc_pass(14.0, 5, 0.0)
    np.testing.assert_array_equal(_white_track(scene, monkeypatch, True), _white_track(scene, monkeypatch, False))
