"""Randomised looks (molt_core.sim.looks): drawn per seed within real ranges, rendered as drawn,
and no look at all unless one is asked for."""
import colorsys

import cv2
import numpy as np
import pytest

from molt_core.sim import simulate_shot, tier_params
from molt_core.sim.looks import CLOTH_HSV, CLOTHS, LOOKS, SMALL_CUE_FACTOR, check_look, draw_look
from molt_core.sim.session import FrameMaker, build_scene
from molt_core.table import modality_preset


def _hsv(rgb):
    h, s, v = colorsys.rgb_to_hsv(*rgb)
    return h * 360.0, s, v


def _in_hue(h, lo, hi):
    return lo <= h <= hi or lo <= h - 360.0 <= hi


def test_no_look_unless_asked_and_bad_names_are_named():
    m, tp = modality_preset("snooker"), tier_params("realistic")
    assert draw_look(m, tp, 3, "tier") is None and draw_look(m, tp, 3, None) is None
    assert tier_params("realistic").look == "tier" and tier_params("looks").look == "random"
    with pytest.raises(ValueError, match="unknown look 'muddy'; allowed: tier, random, green"):
        check_look("muddy")
    with pytest.raises(ValueError, match="unknown look 'muddy'"):
        simulate_shot("carom", 1, tier="clean", look="muddy")


def test_looks_are_deterministic_per_seed_and_differ_between_seeds():
    m, tp = modality_preset("blackball"), tier_params("realistic")
    a, b, c = draw_look(m, tp, 5), draw_look(m, tp, 5), draw_look(m, tp, 6)
    assert a == b
    assert a.baize_rgb != c.baize_rgb and a.ball_rgb != c.ball_rgb and a.lamps_mm != c.lamps_mm


def test_cloths_come_from_their_families_and_six_seeds_see_them_all():
    tp = tier_params("realistic")
    for name in ("carom", "blackball", "snooker"):
        m = modality_preset(name)
        seen = set()
        for seed in range(12):
            lk = draw_look(m, tp, seed)
            if seed < 6:
                seen.add(lk.cloth)
            (h0, h1), (s0, s1), (v0, v1) = CLOTH_HSV[lk.cloth]
            h, s, v = _hsv(lk.baize_rgb)
            assert s0 - 1e-9 <= s <= s1 + 1e-9, (name, seed, lk.cloth, s)
            assert v0 * 0.85 - 1e-9 <= v <= v1 * 1.15 + 1e-9, (name, seed, lk.cloth, v)
            if s > 0.2:  # a grey's hue is barely defined
                assert _in_hue(h, h0 - 1e-6, h1 + 1e-6), (name, seed, lk.cloth, h)
        assert seen == set(CLOTHS), name


def test_a_named_cloth_keeps_the_rest_of_the_seeds_look():
    m, tp = modality_preset("snooker"), tier_params("hard")
    r, blue = draw_look(m, tp, 4, "random"), draw_look(m, tp, 4, "blue")
    assert blue.cloth == "blue" and blue.name == "blue"
    assert (blue.ball_rgb, blue.lamps_mm, blue.tier, blue.radius_scale) == (r.ball_rgb, r.lamps_mm, r.tier, r.radius_scale)
    assert LOOKS == ("tier", "random") + CLOTHS


def test_balls_lamps_camera_and_diameters_stay_in_real_ranges():
    counts, small_cue = set(), 0
    for name in ("carom", "blackball", "snooker"):
        m = modality_preset(name)
        for tier in ("realistic", "hard"):
            tp = tier_params(tier)
            for seed in range(25):
                lk = draw_look(m, tp, seed)
                by_colour = {}
                for b, rgb in zip(m.balls, lk.ball_rgb):
                    by_colour.setdefault(b.colour, []).append(np.asarray(rgb))
                    h, s, v = _hsv(rgb)
                    h0, s0, v0 = _hsv(m.colours[b.colour].display_rgb)
                    if s0 >= 0.15:
                        dh = (h - h0 + 180.0) % 360.0 - 180.0
                        assert abs(dh) <= 7.0 and 0.8 * v0 <= v <= 1.08 * v0
                for colour, rgbs in by_colour.items():  # one set: the same colour, a little wear apart
                    assert np.ptp(np.stack(rgbs), axis=0).max() <= 0.04 * max(1.0, float(np.max(rgbs))) + 1e-9
                assert 1 <= len(lk.lamps_mm) <= 4
                counts.add(len(lk.lamps_mm))
                for x, y, hgt in lk.lamps_mm:
                    assert 750.0 <= hgt <= 1300.0 and -200 < y - m.table.width_mm / 2 < 200
                    assert 0.0 < x < m.table.length_mm
                assert 0.28 * 0.85 <= min(lk.gloss) and max(lk.gloss) <= 0.85 * 1.15
                t = lk.tier
                assert 0.5 * tp.exposure_s <= t.exposure_s <= 1.6 * tp.exposure_s
                assert 0.6 * tp.noise_sigma <= t.noise_sigma <= 1.7 * tp.noise_sigma
                assert 30 <= t.jpeg_quality <= 95 and abs(t.jpeg_quality - tp.jpeg_quality) <= 25
                assert (t.arm, t.k1, t.speed_mps, t.picture_every) == (tp.arm, tp.k1, tp.speed_mps, tp.picture_every)
                assert all(0.8 < g < 1.2 for g in lk.wb_gains)
                others = [s for b, s in zip(m.balls, lk.radius_scale) if b.id != "white"]
                assert len(set(others)) == 1 and abs(others[0] - 1.0) <= 0.015 + 1e-12
                white = lk.radius_scale[[b.id for b in m.balls].index("white")]
                if white != others[0]:
                    assert name == "blackball" and white == pytest.approx(others[0] * SMALL_CUE_FACTOR)
                    small_cue += 1
    assert counts == {1, 2, 3, 4}
    assert 5 <= small_cue <= 30, small_cue   # 50 blackball draws at 0.3


def test_a_clean_tier_keeps_a_clean_camera_under_a_look():
    lk = draw_look(modality_preset("carom"), tier_params("clean"), 2)
    assert lk.tier.noise_sigma == 0.0 and lk.tier.jpeg_quality == 0 and lk.tier.lens_blur_sigma_px == 0.0
    assert lk.wb_gains == (1.0, 1.0, 1.0) and lk.tier.flicker == 0.0


@pytest.fixture(scope="module")
def carom_pair():
    """Carom seed 2, clean: the tier's look and a drawn one (the same camera, the same shot)."""
    plain = simulate_shot("carom", 2, tier="clean", frame_size=(320, 240))
    looked = simulate_shot("carom", 2, tier="clean", frame_size=(320, 240), look="red")
    return plain, looked


def test_the_truth_records_the_look_and_the_ball_set_it_played(carom_pair):
    plain, looked = carom_pair
    assert "look" not in plain.truth.extra["sim"]
    lk = looked.truth.extra["sim"]["look"]
    assert lk["cloth"] == "red" and lk["name"] == "red"
    assert looked.truth.extra["sim"]["baize_rgb"] == [round(c, 4) for c in lk["baize_rgb"]]
    # the same camera draws, so the radii differ by the set's diameter factor (and the bigger
    # ball's centre standing higher, nearer the camera: ~2e-4 here)
    assert looked.truth.extra["sim"]["camera"] == plain.truth.extra["sim"]["camera"]
    for a, b, s in zip(plain.truth.balls, looked.truth.balls, lk["radius_scale"]):
        assert b.radius_px / a.radius_px == pytest.approx(s, rel=1e-3)
        assert (b.radius_px / a.radius_px - 1.0) * (s - 1.0) > 0


def test_the_frame_shows_the_drawn_cloth_and_balls(carom_pair):
    _, looked = carom_pair
    lk = looked.truth.extra["sim"]["look"]
    img = looked.frames[0]
    corners = looked.truth.corners_px
    mask = np.zeros(img.shape[:2], np.uint8)
    cv2.fillPoly(mask, [np.round(corners).astype(np.int32)], 255)
    for b in looked.truth.balls:   # the cloth only: balls and their shadows out
        cv2.circle(mask, tuple(int(v) for v in np.round(b.xy_px[0])), int(3 * b.radius_px), 0, -1)
    cloth_bgr = np.median(img[mask > 0], axis=0)
    h, s, v = _hsv(cloth_bgr[::-1] / 255.0)
    assert _in_hue(h, -14.0, 8.0) and s > 0.55, (h, s, v)
    # each ball's brightest quarter is its albedo lit (its colour's hue), not the cloth's
    for b, rgb in zip(looked.truth.balls, lk["ball_rgb"]):
        x, y = b.xy_px[0]
        r = b.radius_px * 0.7
        yy, xx = np.mgrid[0:img.shape[0], 0:img.shape[1]]
        px = img[(xx - x) ** 2 + (yy - y) ** 2 <= r * r].astype(float)
        mean = px.mean(axis=0)[::-1] / 255.0
        want = np.asarray(rgb)
        if _hsv(want)[1] > 0.3:
            dh = (_hsv(mean)[0] - _hsv(want)[0] + 180.0) % 360.0 - 180.0
            assert abs(dh) < 12.0, (b.id, mean, want)
        else:
            assert _hsv(mean)[1] < 0.3, (b.id, mean, want)


def test_one_lamp_one_highlight_and_the_light_pools_under_the_lamps():
    m, tp = modality_preset("snooker"), tier_params("realistic")
    seed = next(s for s in range(40) if len(draw_look(m, tp, s).lamps_mm) == 1)
    _, _, world, r = build_scene(m, seed, "realistic", (320, 240), 20.0, look="random")
    lamp = np.asarray(r.look.lamps_mm[0])
    centres = np.tile([[60.0, 60.0, -25.0]], (len(m.balls), 1))   # one row per ball of the set
    centres[0, :2] = lamp[:2]
    shade = r._shading(centres)
    assert np.all(shade[:, 5:7] == 10.0)                   # no second highlight on the disc
    assert np.allclose(shade[:, 7], r.look.gloss) and np.all(shade[:, 8] == r.look.ambient)
    # the ball under the lamp has its highlight at the top of the sphere, the far one off-centre
    assert np.hypot(*shade[0, 3:5]) < 0.15 < np.hypot(*shade[1, 3:5])
    under = np.round(r.camera.project_plane(lamp[None, :2], 0.0)[0]).astype(int)
    corner = np.round(r.camera.project_plane(np.array([[40.0, 40.0]]), 0.0)[0]).astype(int)
    assert r.gain[under[1], under[0]] > 1.15 * r.gain[corner[1], corner[0]]


def test_three_lamps_give_three_shadows_and_the_nearest_two_highlights():
    m, tp = modality_preset("carom"), tier_params("realistic")
    seed = next(s for s in range(40) if len(draw_look(m, tp, s).lamps_mm) == 3)
    _, _, world, r = build_scene(m, seed, "realistic", (320, 240), 20.0, look="random")
    lamps = np.asarray(r.look.lamps_mm)
    c = np.array([[lamps[2, 0], lamps[2, 1], -28.5], [lamps[0, 0], lamps[0, 1], -28.5], [900.0, 300.0, -28.5]])
    one = np.ones((3, 1))
    balls, shadows, shade = r.ball_layers(c[:, None, :], one, one, one)
    assert shadows.shape == (3, 1, 3, 3)
    again = r._shading(c)
    assert np.allclose(again, shade)
    assert np.hypot(*shade[0, 3:5]) < np.hypot(*shade[0, 5:7])  # the lamp overhead is the first highlight


def test_frames_under_a_look_are_deterministic_and_not_the_tiers():
    def frame(look, seed=1):
        _, _, world, r = build_scene("blackball", seed, "realistic", (160, 120), 20.0, look=look)
        world.plan_shot(still_before_s=1.0, lead_s=1.5, fps=20.0)
        return FrameMaker(world, r, seed).frame(3)[0]
    a, b, tier = frame("random"), frame("random"), frame(None)
    assert np.array_equal(a, b)
    assert np.abs(a.astype(int) - tier).mean() > 5.0
