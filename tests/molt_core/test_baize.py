"""Baize segmentation (paper Procedure 1) on drawn tables, simulator renders and real stills."""
import json

import cv2
import numpy as np
import pytest

from drawn_table import draw_table, sim_clip
from molt_core.baize import BaizeNotFound, BaizeParams, find_baize
from molt_core.baize_refine import refine_corners

SIZE = (1854.0, 935.0)


@pytest.mark.parametrize("baize_bgr", [(40, 120, 20), (140, 70, 10), (40, 40, 150), (110, 110, 110)],
                         ids=["green", "blue", "red", "grey"])
def test_finds_the_cushion_noses_whatever_the_cloth_colour(baize_bgr):
    cushion = tuple(int(v * 0.8) for v in baize_bgr)
    frame, nose, _ = draw_table(baize_bgr=baize_bgr, cushion_bgr=cushion, pockets_mm=45.0, rotation_deg=2.0)
    geom = find_baize(frame, SIZE)
    assert np.abs(geom.corners() - nose).max() < 0.6
    assert 0.5 < geom.confidence <= 1.0
    assert geom.size_mm == SIZE


def test_picks_the_noses_not_the_rail_or_the_cushion_backs():
    # Rails, cushion backs and noses all make rectangles; only the noses have the baize's shape.
    frame, nose, _ = draw_table(cushion_mm=50.0, rail_mm=80.0, rotation_deg=-1.0, keystone=0.008)
    geom = find_baize(frame, SIZE)
    assert np.abs(geom.corners() - nose).max() < 0.6
    assert geom.px_per_mm() == pytest.approx(0.2833, rel=0.01)


def test_corners_follow_the_geometry_order():
    frame, nose, _ = draw_table(rotation_deg=3.0)
    c = find_baize(frame, SIZE).corners()
    # Clockwise from the top-left, corners[0] -> corners[1] along a long side.
    assert np.linalg.norm(c[1] - c[0]) > 1.5 * np.linalg.norm(c[3] - c[0])
    a, b = c[1] - c[0], c[2] - c[1]
    assert a[0] * b[1] - a[1] * b[0] > 0  # clockwise with image y down


def test_scale_filter_rejects_a_table_at_the_wrong_scale():
    frame, _, _ = draw_table(px_per_mm=0.2833)
    assert find_baize(frame, SIZE, expected_px_per_mm=0.28).px_per_mm() == pytest.approx(0.2833, rel=0.01)
    with pytest.raises(BaizeNotFound, match=r"0\.500 px/mm"):
        find_baize(frame, SIZE, expected_px_per_mm=0.5)


def test_wrong_aspect_is_not_found_and_the_message_says_why():
    frame, _, _ = draw_table()
    with pytest.raises(BaizeNotFound, match=r"aspect 3\.000.*3000 x 1000 mm"):
        find_baize(frame, (3000.0, 1000.0))


def test_no_table_at_all():
    rng = np.random.default_rng(1)
    noise = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
    with pytest.raises(BaizeNotFound, match="no baize found in the 320x240 frame"):
        find_baize(noise, SIZE)
    assert issubclass(BaizeNotFound, ValueError)


@pytest.mark.parametrize("bad, message", [
    (np.zeros((480, 640), np.uint8), r"\(h, w, 3\) uint8"),
    (np.zeros((480, 640, 3), np.float32), "must be uint8"),
    (np.zeros((20, 30, 3), np.uint8), "too small"),
])
def test_bad_frames_are_named(bad, message):
    with pytest.raises(ValueError, match=message):
        find_baize(bad, SIZE)


def test_bad_size_is_named():
    frame, _, _ = draw_table()
    with pytest.raises(ValueError, match="length_mm >= width_mm"):
        find_baize(frame, (900.0, 1800.0))
    with pytest.raises(ValueError, match="BaizeParams.aspect_tolerance"):
        BaizeParams(aspect_tolerance=2.0)


def test_refinement_is_sub_pixel_from_a_two_pixel_guess():
    frame, nose, _ = draw_table(rotation_deg=1.0)
    guess = nose + np.array([[1.5, -1.2], [-1.8, 1.0], [1.1, 1.6], [-1.4, -1.9]])
    refined, rms = refine_corners(frame, guess)
    assert np.abs(refined - nose).max() < 0.3
    assert rms < 0.5


def test_simulator_renders_all_modalities():
    pytest.importorskip("molt_core.sim")
    from molt_core.table import modality_preset
    for name, seed in (("blackball", 0), ("carom", 1), ("snooker", 2)):
        m = modality_preset(name)
        clip = sim_clip(name, seed)
        truth = np.asarray(clip.truth.corners_px)
        geom = find_baize(clip.frames[0], (m.table.length_mm, m.table.width_mm), m.camera.px_per_mm(640))
        assert np.abs(geom.corners() - truth).max() < 1.0, name


@pytest.mark.realdata
def test_real_overhead_stills(realdata):
    """Every still of the real rig: the found rectangle holds every ball and has the rig's
    scale (0.597 px/mm from the ground-truth homography; the cushion backs would give +4 %,
    the rail +8 %; the shadow line just inside the noses -2 %)."""
    stills = realdata / "overhead-snooker-stills"
    checked = 0
    for folder in ("projector_on-without_halo", "projector_on-with_halo_2"):
        cases = json.loads((stills / folder / "testcases.json").read_text())["cases"]
        for case in cases[::4]:
            frame = cv2.imread(str(stills / folder / case["image"].split("/")[-1]))
            geom = find_baize(frame, (1881.0, 943.0), expected_px_per_mm=0.6017)
            assert 0.58 <= geom.px_per_mm() <= 0.605, case["image"]
            poly = geom.corners().astype(np.float32).reshape(-1, 1, 2)
            for b in case["balls"]:
                inside = cv2.pointPolygonTest(poly, (b["pixelX"], b["pixelY"]), True)
                assert inside >= 0.7 * 15.6, (case["image"], b)
            checked += 1
    assert checked >= 10
