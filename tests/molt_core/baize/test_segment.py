"""Baize segmentation (paper Procedure 1) on drawn tables, simulator renders and real stills."""
import json

import cv2
import numpy as np
import pytest

from molt_core.baize import BaizeNotFound, BaizeParams, find_baize
from molt_core.baize.refine import refine_corners
from tests.helpers.drawn_table import draw_table, sim_clip
from tests.helpers.known_misses import case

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


STILLS = "overhead-snooker-stills"
STILL_FOLDERS = {"projector_off": (1, 5, 10, 15), "projector_on-with_halo": (1,) + tuple(range(11, 20)),
                 "projector_on-with_halo_2": tuple(range(1, 33)), "projector_on-without_halo": tuple(range(1, 8)) + (23,)}
# Stills where the segmentation is still wrong, each looked at on 4x crops with the found sides
# drawn. A still that starts passing fails the run (strict xfail): take it off this list.
REAL_MISSES = {
    ("projector_on-with_halo_2", "18.png"): "no quadrilateral of the baize's aspect: the right nose's Hough lines "
                                           "(4, tilted 0.5-2.5 deg) all fail the refit's runs-along test (80-160 "
                                           "oriented edge px near them), so no line is left there",
}
_STILL_CACHE = {}


def _still_sides(realdata, folder, name):
    """Per-axis px/mm (length, width) and the four sides' mid-points (px at 1280 wide) of the
    baize found on one still, or the BaizeNotFound message."""
    key = (folder, name)
    if key not in _STILL_CACHE:
        frame = cv2.imread(str(realdata / STILLS / folder / name))
        k = frame.shape[1] / 1280.0  # projector_off is 1920 x 1080
        try:
            geom = find_baize(frame, (1881.0, 943.0), expected_px_per_mm=0.6017 * k)
        except BaizeNotFound as exc:
            _STILL_CACHE[key] = str(exc)
        else:
            c = geom.corners() / k
            lengths = np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)
            mids = (c + np.roll(c, -1, axis=0)) / 2.0
            _STILL_CACHE[key] = ((lengths[0] + lengths[2]) / 2.0 / 1881.0, (lengths[1] + lengths[3]) / 2.0 / 943.0,
                                 mids, geom.corners())
    return _STILL_CACHE[key]


def _stills(realdata, folder):
    return sorted(p.name for p in (realdata / STILLS / folder).glob("*.png"))


@pytest.mark.realdata
def test_real_still_folders_are_the_expected_ones(realdata):
    assert {f: _stills(realdata, f) for f in STILL_FOLDERS} == {f: sorted(f"{i}.png" for i in ns)
                                                                 for f, ns in STILL_FOLDERS.items()}


def _real_still_params():
    return [case((folder, name), (folder, name), REAL_MISSES, f"{folder}-{name}")
            for folder, numbers in STILL_FOLDERS.items() for name in [f"{i}.png" for i in numbers]]


@pytest.mark.realdata
@pytest.mark.parametrize("folder, name", _real_still_params())
def test_real_still_baize_is_the_cushion_noses(realdata, folder, name):
    """Every real still of the rig: the playing area ends at the cushion noses.

    Inside each nose this rig's lights throw a dark band, 10-12 px wide, onto the cloth; its
    inner edge is a straight line that fits the baize's shape nearly as well as the nose
    (2 % too small across the table when both long sides take it, 0.9 % along it for one
    short side). The noses give 0.596 px/mm along both axes (0.5958-0.5970 on every still
    found right); the band's inner edge gives 0.585 (width) or 0.591 (length), the cushion
    backs about +4 %. So: both axes' px/mm in [0.594, 0.5995], every side within 2 px of the
    median side of its folder (one camera set-up per folder), and every ground-truth ball
    inside the rectangle."""
    got = _still_sides(realdata, folder, name)
    assert not isinstance(got, str), got
    ppm_len, ppm_wid, mids, corners = got
    assert 0.594 <= ppm_len <= 0.5995 and 0.594 <= ppm_wid <= 0.5995, (ppm_len, ppm_wid)
    others = [_still_sides(realdata, folder, n) for n in _stills(realdata, folder)]
    ref = np.median(np.array([o[2] for o in others if not isinstance(o, str)]), axis=0)
    # Distance of each side's line from the folder's median mid-point of that side.
    d = np.roll(corners, -1, axis=0) - corners
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.linalg.norm(d, axis=1)[:, None]
    off = np.abs(np.sum((ref - mids) * normal, axis=1))
    assert off.max() <= 2.0, f"sides (top, right, bottom, left) off the folder's median by {np.round(off, 1)} px"
    cases_file = realdata / STILLS / folder / "testcases.json"
    if cases_file.is_file():
        cases = {c["image"].split("/")[-1]: c for c in json.loads(cases_file.read_text())["cases"]}
        poly = corners.astype(np.float32).reshape(-1, 1, 2)
        for b in cases.get(name, {"balls": []})["balls"]:
            if "pixelX" in b:
                assert cv2.pointPolygonTest(poly, (b["pixelX"], b["pixelY"]), True) >= 0.7 * 15.6, b


@pytest.mark.realdata
def test_an_arm_over_a_cushion_gives_no_baize_rather_than_a_wrong_one(realdata):
    """video_1_0233_0240 starts with the player's arm over the left cushion: on the median of
    its first frames (what ``molt track`` segments first) every quadrilateral of the baize's
    shape pairs a side with something unlike its opposite side (before: one 2 % too large, its
    right side on the cushion back 23 px beyond the nose, was taken and tracked with). Nothing
    is found there, and the pipeline's look-ahead finds the noses on a later frame."""
    from molt_core.pipeline import PipelineOptions
    cap = cv2.VideoCapture(str(realdata / "overhead-snooker-clips" / "video_1_0233_0240.mp4"))
    frames = []
    try:
        for _ in range(max(PipelineOptions().still_frames, 9)):
            ok, im = cap.read()
            assert ok
            frames.append(im)
    finally:
        cap.release()
    median = np.median(np.stack(frames[:PipelineOptions().still_frames]), axis=0).astype(np.uint8)
    with pytest.raises(BaizeNotFound, match="does not look like its opposite side"):
        find_baize(median, (1881.0, 943.0), expected_px_per_mm=0.6017)
    geom = find_baize(frames[8], (1881.0, 943.0), expected_px_per_mm=0.6017)
    c = geom.corners()
    assert abs(c[:, 0].max() - 1183.0) < 2.0 and abs(c[:, 0].min() - 55.0) < 3.0
    assert 0.594 <= geom.px_per_mm() <= 0.5995
