"""Renderer: kernels against NumPy references, truth against the rendered balls, camera and
tier properties."""
import numpy as np
import pytest

from molt_core.geometry import BaizeGeometry, order_corners
from molt_core.sim import kernels, simulate_shot
from molt_core.sim.session import FrameMaker, build_scene
from molt_core.sim.truth import build_truth


# ----------------------------------------------------------------------------- references
def ref_draw_balls(img, balls, shade, colours):
    out = img.astype(np.float64)
    h, w = img.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    for i in range(balls.shape[0]):
        acc = np.zeros((h, w, 3))
        cov_sum = np.zeros((h, w))
        S = balls.shape[1]
        lx, ly, lz, h1x, h1y, h2x, h2y, spec, amb = shade[i]
        for s in range(S):
            x, y, rad, vis, bright = balls[i, s]
            if vis <= 0:
                continue
            dx, dy = xx - x, yy - y
            d = np.hypot(dx, dy)
            cov = np.clip(rad - d + 0.5, 0.0, 1.0) * vis
            nx, ny = dx / rad, dy / rad
            nz = np.sqrt(np.clip(1 - nx ** 2 - ny ** 2, 0, None))
            diff = amb + (1 - amb) * np.clip(nx * lx + ny * ly + nz * lz, 0, None)
            sp = spec * (np.exp(-((nx - h1x) ** 2 + (ny - h1y) ** 2) * 60) + 0.6 * np.exp(-((nx - h2x) ** 2 + (ny - h2y) ** 2) * 80))
            acc += (cov * bright)[..., None] * (colours[i][None, None, :] * diff[..., None] + 255.0 * sp[..., None])
            cov_sum += cov
        a = (cov_sum / S)[..., None]
        touched = cov_sum > 0
        new = np.minimum(out * (1 - a) + acc / S, 255.0)
        out[touched] = np.floor(new[touched] + 0.5)
        out = out  # the next ball composites over this one, as in the kernel
    return out.astype(np.uint8)


def ref_draw_shadows(img, shadows, vis, strength):
    out = img.astype(np.float64)
    h, w = img.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    n, S, K = shadows.shape[:3]
    for i in range(n):
        acc = np.zeros((h, w))
        for s in range(S):
            if vis[i, s] <= 0:
                continue
            for k in range(K):
                x, y, r = shadows[i, s, k]
                d = np.hypot(xx - x, yy - y) / r
                t = np.clip((d - 0.55) / 0.8, 0, 1)
                acc += vis[i, s] * (1 - t * t * (3 - 2 * t))
        f = np.maximum(1 - strength * acc / S, 0.25)
        m = f < 1
        out[m] = np.floor(out[m] * f[m, None] + 0.5)
    return out.astype(np.uint8)


def ref_sensor(img, gain, row_gain, noise, offs, sigma, colour):
    h, w = img.shape[:2]
    v = img.astype(np.float32) * (gain * row_gain[:, None])[..., None] * colour[None, None, :3]
    m = v.mean(axis=2, keepdims=True)
    v = m + colour[3] * (v - m)
    if sigma > 0:
        na = noise[0, offs[0]:offs[0] + h, offs[1]:offs[1] + w]
        nb = noise[1, offs[2]:offs[2] + h, offs[3]:offs[3] + w]
        v = v + (sigma * 0.6 + sigma * 0.7 / 255.0 * v) * (na + nb) * 0.70710678
    return np.clip(v + 0.5, 0, 255).astype(np.uint8)


def _random_balls(rng, n, S, h, w):
    balls = np.zeros((n, S, 5))
    for i in range(n):
        start = rng.uniform([5, 5], [w - 5, h - 5])
        step = rng.normal(0, 1.5, 2)
        for s in range(S):
            balls[i, s] = (*(start + s * step), rng.uniform(3, 8), 1.0 if rng.uniform() > 0.1 else 0.0, rng.uniform(0.3, 1.0))
    shade = np.zeros((n, kernels.N_SHADE))
    for i in range(n):
        l = rng.normal(0, 0.3, 3) + [0, 0, 1]
        shade[i, :3] = l / np.linalg.norm(l)
        shade[i, 3:7] = rng.uniform(-0.5, 0.5, 4)
        shade[i, 7:] = (0.55, 0.45)
    return balls, shade, rng.uniform(0, 255, (n, 3))


def test_draw_balls_matches_reference():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 255, (40, 60, 3)).astype(np.uint8)
    balls, shade, colours = _random_balls(rng, 5, 4, 40, 60)
    got = img.copy()
    kernels.draw_balls(got, balls, shade, colours)
    want = ref_draw_balls(img, balls, shade, colours)
    assert np.abs(got.astype(int) - want).max() <= 1
    assert (got != img).sum() > 100


def test_draw_shadows_matches_reference():
    rng = np.random.default_rng(1)
    img = rng.integers(30, 255, (40, 60, 3)).astype(np.uint8)
    sh = np.zeros((3, 4, 2, 3))
    sh[..., 0] = rng.uniform(5, 55, (3, 4, 2))
    sh[..., 1] = rng.uniform(5, 35, (3, 4, 2))
    sh[..., 2] = rng.uniform(3, 8, (3, 4, 2))
    vis = rng.uniform(0, 1, (3, 4))
    got = img.copy()
    kernels.draw_shadows(got, sh, vis, 0.42)
    want = ref_draw_shadows(img, sh, vis, 0.42)
    assert np.abs(got.astype(int) - want).max() <= 1
    assert (got < img).sum() > 100


def test_sensor_matches_reference():
    rng = np.random.default_rng(2)
    img = rng.integers(0, 255, (30, 50, 3)).astype(np.uint8)
    gain = rng.uniform(0.7, 1.1, (30, 50)).astype(np.float32)
    rows = rng.uniform(0.9, 1.1, 30).astype(np.float32)
    noise = rng.standard_normal((2, 40, 60, 3)).astype(np.float32)
    offs = np.array([3, 7, 1, 9], np.int64)
    for sigma, colour in ((0.0, (1.0, 1.0, 1.0, 1.0)), (3.0, (1.03, 0.98, 0.96, 0.85))):
        colour = np.array(colour, np.float32)
        out = np.empty_like(img)
        kernels.sensor(img, gain, rows, noise, offs, sigma, colour, out)
        assert np.abs(out.astype(int) - ref_sensor(img, gain, rows, noise, offs, sigma, colour)).max() <= 1


# ----------------------------------------------------------------------------- truth vs pixels
@pytest.fixture(scope="module")
def clean_snooker():
    m, tp, world, ren = build_scene("snooker", 4, "clean", (640, 480), 20.0, "rack")
    shot = world.plan_shot(1.0, 1.5, 20.0)
    n = int((shot.t_end_s + 1.0) * 20)
    truth = build_truth(world, ren, shot, 20.0, 0, n - 1)
    return world, ren, FrameMaker(world, ren, 4), truth


def _render(world, ren, fm, f, hide=None):
    times = fm.subsample_times(f)
    c, _, _, vis, br, sh = world.states_at(times)
    vis = vis.T.copy()
    if hide is not None:
        vis[hide] = 0.0
    return ren.render(c.transpose(1, 0, 2), vis, br.T.copy(), sh.T.copy(), f / fm.fps)


def test_truth_is_the_centre_of_the_rendered_ball(clean_snooker):
    world, ren, fm, truth = clean_snooker
    ren.shadow_strength = 0.0  # isolate each ball's own footprint
    try:
        s = truth.extra["start_frame"]
        worst = 0.0
        for f in (0, s, s + 1, s + 3):
            full = _render(world, ren, fm, f).astype(int)
            for b in truth.balls:
                i = world.ids.index(b.id)
                if b.potted[f]:
                    continue
                diff = np.abs(full - _render(world, ren, fm, f, hide=i)).max(axis=2)
                ys, xs = np.nonzero(diff > 0)
                assert len(xs) > 50, f"{b.id} not visible in frame {f}"
                err = float(np.hypot(xs.mean() - b.xy_px[f, 0], ys.mean() - b.xy_px[f, 1]))
                worst = max(worst, err)
        assert worst < 0.35, f"rendered ball centroid off its truth by {worst:.3f} px"
    finally:
        ren.shadow_strength = 0.42


def test_white_blob_centroid_on_a_clean_clip_matches_truth():
    clip = simulate_shot("blackball", 9, tier="clean")
    w = clip.truth.ball("white")
    checked = 0
    for f in (0, len(clip.frames) - 1):
        if w.potted[f]:
            continue
        checked += 1
        g = clip.frames[f].astype(float).mean(axis=2)
        x0, y0 = w.xy_px[f]
        yy, xx = np.mgrid[0:g.shape[0], 0:g.shape[1]]
        win = np.hypot(xx - x0, yy - y0) < w.radius_px + 3
        img = clip.frames[f].astype(float)
        grey = (img.max(axis=2) - img.min(axis=2)) < 60  # white, not the yellow next to it
        m = win & (g > 110) & grey
        assert m.sum() > 0.5 * np.pi * w.radius_px ** 2
        assert np.hypot(xx[m].mean() - x0, yy[m].mean() - y0) < 0.5
    assert checked


def test_corners_scale_and_orientation(clean_snooker):
    world, ren, fm, truth = clean_snooker
    c = truth.corners_px
    assert np.allclose(order_corners(c), c)
    w, h = truth.frame_size
    assert np.all((c[:, 0] > 0) & (c[:, 0] < w - 1) & (c[:, 1] > 0) & (c[:, 1] < h - 1))
    geom = BaizeGeometry(tuple(map(tuple, c)), truth.size_mm)
    assert geom.px_per_mm() == pytest.approx(525.0 / 1853.0, rel=0.04)
    # a resting ball's table position maps near its pixel position (parallax of its height only)
    b = truth.ball("white")
    d = np.hypot(*(geom.mm_to_px(b.xy_mm[:1]) - b.xy_px[:1]).T)
    assert d[0] < 5.0
    yaw = np.degrees(np.arctan2(c[1, 1] - c[0, 1], c[1, 0] - c[0, 0]))
    assert 0.8 < abs(yaw) < 3.5


def test_hard_tier_has_barrel_distortion_and_realistic_is_noisy():
    def bow(cam):
        a, b, mid = cam.project_plane(np.array([[0.0, 0.0], [1854.0, 0.0], [927.0, 0.0]]))
        u, v = b - a, mid - a
        return abs(u[0] * v[1] - u[1] * v[0]) / np.hypot(*u)
    _, _, _, hard = build_scene("carom", 1, "hard", (640, 480), 20.0)
    assert hard.camera.k1 < 0
    assert bow(hard.camera) > 0.5  # a straight cushion images as a curve (bowing outwards)
    assert bow(build_scene("carom", 1, "clean", (640, 480), 20.0)[3].camera) < 0.01
    _, _, world, ren = build_scene("carom", 1, "realistic", (640, 480), 20.0)
    c, _, _, vis, br, sh = world.states_at(np.array([0.0]))
    f1 = ren.render(c.transpose(1, 0, 2), vis.T.copy(), br.T.copy(), sh.T.copy(), 0.0, rng=np.random.default_rng(1)).astype(float)
    f2 = ren.render(c.transpose(1, 0, 2), vis.T.copy(), br.T.copy(), sh.T.copy(), 0.0, rng=np.random.default_rng(2)).astype(float)
    geom = BaizeGeometry(tuple(map(tuple, ren.camera.baize_corners_px(1854.0, 935.0))), (1854.0, 935.0))
    m = geom.mask((640, 480), inset_px=10) > 0
    noise = np.std((f1 - f2)[m]) / np.sqrt(2)  # frame-to-frame noise on the baize, after JPEG
    assert 1.2 < noise < 4.0


def test_potted_ball_sinks_then_is_reported_potted():
    found = False
    for seed in range(40):
        clip_truth = None
        m, tp, world, ren = build_scene("blackball", seed, "clean", (320, 240), 20.0)
        shot = world.plan_shot(1.0, 1.5, 20.0)
        if not np.isfinite(shot.physics.pot_t_s).any():
            continue
        n = int((shot.t_end_s + 1.0) * 20)
        clip_truth = build_truth(world, ren, shot, 20.0, 0, n - 1)
        for e in clip_truth.extra["events"]:
            if e["type"] != "pot":
                continue
            b = clip_truth.ball(e["balls"][0])
            first = b.potted_frame()
            assert first in (e["frame"], e["frame"] + 1)
            assert np.all(b.potted[first:]) and not np.any(b.potted[:first])
            assert np.all(b.z_mm[:first] == 0) and b.z_mm[-1] == pytest.approx(-2 * 28.5)
            assert np.all(np.diff(b.z_mm[first:]) <= 0)
            pk = world.modality.table.pockets()[e["pocket"]]
            assert np.hypot(*(b.xy_mm[-1] - pk.centre_mm)) < 1e-6
            found = True
        if found:
            break
    assert found, "no pot in 40 seeds"


# ----------------------------------------------------------------------------- pocket set-back
def _static_with(setback_mm, kind="side", seed=4):
    from dataclasses import replace

    from molt_core.table import modality_preset
    m = modality_preset("snooker")
    m = replace(m, table=replace(m.table, **{f"{kind}_pocket_setback_mm": setback_mm}))
    _, _, _, renderer = build_scene(m, seed, "clean", (960, 720), 20.0)
    return m.table, renderer


def _pixel(renderer, x_mm, y_mm):
    u, v = renderer.camera.project_plane(np.array([[x_mm, y_mm]]), 0.0)[0]
    return renderer.static[int(round(v)), int(round(u))].astype(int)


@pytest.mark.parametrize("setback", [-30.0, 30.0])
def test_the_drawn_side_hole_is_where_tablespec_puts_it(setback):
    t, moved = _static_with(setback)
    _, preset = _static_with(0.0)
    xc, yc = t.pockets()[4].centre_mm
    assert yc == pytest.approx(setback * -1.0)
    # 20 mm inside the moved hole, towards the cloth, and 20 mm beyond its cloth-side edge
    y_in, y_out = yc + 25.0, yc + 65.0
    dark, green = _pixel(moved, xc, y_in), _pixel(moved, xc, y_out)
    assert dark.max() < 45, f"moved hole not drawn at y={y_in}: {dark}"
    assert green[1] > 90, f"cloth expected at y={y_out}: {green}"
    # the preset's hole (centred on the line) draws the other way round at one of the two
    old_in = np.hypot(0.0, y_in) < 45.0
    old_out = np.hypot(0.0, y_out) < 45.0
    assert (_pixel(preset, xc, y_in).max() < 45) == old_in and (_pixel(preset, xc, y_out).max() < 45) == old_out
    # the cushions end where the simulator's jaws are (about the line point), wherever the hole is
    assert np.array_equal(moved.art.top_alpha, preset.art.top_alpha)
    # away from the pockets the two tables are the same picture
    diff = np.abs(moved.static.astype(int) - preset.static.astype(int)).max(axis=2)
    sides = np.array([p.line_mm for p in t.pockets() if p.kind == "side"])
    px = moved.camera.project_plane(sides, 0.0)
    mm = np.hypot(*(moved.camera.project_plane(sides + [100.0, 0.0], 0.0) - px).T).min() / 100.0  # px per mm
    ys, xs = np.nonzero(diff)
    near = np.min(np.hypot(xs[:, None] - px[None, :, 0], ys[:, None] - px[None, :, 1]), axis=1)
    assert len(ys) > 0 and near.max() < (abs(setback) + 45.0 + 15.0) * mm * 1.3
