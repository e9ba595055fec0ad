"""The baize plane under the seen cushion noses (molt_core.baize.bed), the weak-edge second
search and the arm-tolerant side comparison of molt_core.baize, on synthetic arrays; and the
segmentation over clips of the independent renderer against its exact truth."""
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from molt_core.baize import BaizeNotFound, BaizeParams, find_baize
from molt_core.baize.bed import band_side, snap_to_falling_edges, to_bed_plane
from molt_core.baize.refine import refine_corners
from tests.helpers.drawn_table import draw_table

SIZE = (1854.0, 935.0)
RISE = 37.0 / 1853.0
INDEPENDENT = Path(__file__).resolve().parents[3].parent / "shared" / "synthdata" / "independent-renders"


def _raised_table(foot: np.ndarray, rise: float, cloth=(150.0, 110.0, 40.0), band_gain: float = 0.55,
                  cushion_gain: float = 0.95, ss: int = 8, size=(640, 480)) -> np.ndarray:
    """A 640x480 frame: cloth inside the foot quadrilateral, the dark band out to the nose's
    image (the foot scaled away from the image centre by 1 / (1 - rise)), the lit cushion top
    beyond. Drawn ``ss`` times larger and area-averaged down, then lightly blurred."""
    w, h = size
    centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    nose = centre + (foot - centre) / (1.0 - rise)
    big = np.zeros((h * ss, w * ss, 3), np.float32)
    big[:] = np.array(cloth, np.float32) * cushion_gain

    def fill(quad, colour):
        pts = np.round(((quad + 0.5) * ss - 0.5) * 16).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(big, [pts], colour, cv2.LINE_AA, 4)

    fill(nose, tuple(float(v) * band_gain for v in cloth))
    fill(foot, tuple(float(v) for v in cloth))
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    img = cv2.GaussianBlur(img, (0, 0), 0.8)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)


def _foot(px_per_mm: float = 0.2833, rotation_deg: float = 1.0, offset=(4.0, -3.0)) -> np.ndarray:
    """The playing area's corners on the bed (px), clockwise from the top-left."""
    a = np.deg2rad(rotation_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    half = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array(SIZE) / 2.0 * px_per_mm
    return half @ rot.T + np.array([319.5, 239.5]) + np.array(offset)


FOOT = _foot()


def _nose(foot: np.ndarray, rise: float) -> np.ndarray:
    centre = np.array([319.5, 239.5])
    return centre + (foot - centre) / (1.0 - rise)


def test_a_seen_nose_moves_onto_its_foot():
    frame = _raised_table(FOOT, RISE)
    out, moved = to_bed_plane(frame, _nose(FOOT, RISE), RISE)
    assert moved == 4
    assert np.abs(out - FOOT).max() < 0.05  # a homothety about the nadir: exact for a raised rectangle


def test_a_foot_is_left_where_it_is():
    frame = _raised_table(FOOT, RISE)
    out, moved = to_bed_plane(frame, FOOT, RISE)
    assert moved == 0
    assert np.array_equal(out, FOOT)


def test_no_band_no_move():
    # Cloth straight against a cushion top of another shade: no dark strip on either side.
    frame = _raised_table(FOOT, RISE, band_gain=0.95)
    out, moved = to_bed_plane(frame, _nose(FOOT, RISE), RISE)
    assert moved == 0
    assert np.array_equal(out, _nose(FOOT, RISE))


def test_band_side_reads_the_band_from_either_edge():
    frame = cv2.GaussianBlur(_raised_table(FOOT, 0.04).astype(np.float32), (0, 0), 0.7)
    nose = _nose(FOOT, 0.04)
    # The left side: its outward normal points to -x.
    n_out = np.array([-1.0, 0.0])
    band = (319.5 - FOOT[:, 0].min()) * 0.04 / 0.96
    assert band_side(frame, nose[3], nose[0], n_out, band) == -1
    assert band_side(frame, FOOT[3], FOOT[0], n_out, band) == 1
    flat = np.full_like(frame, 120.0)
    assert band_side(flat, FOOT[3], FOOT[0], n_out, band) == 0


def test_a_side_half_on_the_nose_is_refitted_to_the_foot():
    # The bottom side's right end starts on the nose (the band there is 2.7 px) and the lit
    # cushion top is brighter than the cloth, so the nose is the stronger edge: a fit of either
    # sign goes to it; the falls alone are the foot all along.
    frame = _raised_table(FOOT, RISE, cushion_gain=1.3)
    d = FOOT[2] - FOOT[3]
    out = np.array([-d[1], d[0]]) / np.linalg.norm(d)  # the bottom side's outward normal (y down)
    guess = FOOT.copy()
    guess[2] = FOOT[2] + 2.7 * out
    snapped = snap_to_falling_edges(frame, guess)
    assert np.abs(snapped - FOOT).max() < 0.75  # the band is 2.7 px: the blurred rise pulls on the fall
    either, _ = refine_corners(frame, guess)
    assert np.abs(either - FOOT).max() > 1.0  # what the sign-blind refinement leaves


def test_zero_rise_is_the_identity_and_a_bad_rise_is_named():
    frame = _raised_table(FOOT, RISE)
    out, moved = to_bed_plane(frame, FOOT, 0.0)
    assert moved == 0 and np.array_equal(out, FOOT)
    with pytest.raises(ValueError, match=r"rise=0\.6"):
        to_bed_plane(frame, FOOT, 0.6)


@pytest.mark.parametrize("expected_px_per_mm", [0.2833, 0.2833 / (1.0 - RISE)], ids=["foot-scale", "nose-scale"])
def test_find_baize_gives_the_foot_whatever_the_expected_scale(expected_px_per_mm):
    # Told the heights, the perspective decides between the band's two edges, not the expected
    # scale (a camera's height and focal length are known to a few per cent, the band is 2 %).
    frame = _raised_table(FOOT, RISE)
    bed = find_baize(frame, SIZE, expected_px_per_mm, camera_height_mm=1853.0, cushion_height_mm=37.0).corners()
    assert np.abs(bed - FOOT).max() < 0.75  # the long sides' band is 2.7 px: its two edges pull on each other


def test_without_the_heights_the_expected_scale_decides_as_before():
    frame = _raised_table(FOOT, RISE)
    seen = find_baize(frame, SIZE, 0.2833 / (1.0 - RISE)).corners()
    assert np.abs(seen - _nose(FOOT, RISE)).max() < 0.75


def test_heights_come_together_and_in_range():
    frame = _raised_table(FOOT, RISE)
    with pytest.raises(ValueError, match="give both or neither"):
        find_baize(frame, SIZE, camera_height_mm=1853.0)
    with pytest.raises(ValueError, match="cushion_height_mm=1000"):
        find_baize(frame, SIZE, camera_height_mm=1853.0, cushion_height_mm=1000.0)
    with pytest.raises(ValueError, match="BaizeParams.weak_edge_factor"):
        BaizeParams(weak_edge_factor=0.0)


def test_faint_edges_are_found_by_the_second_search():
    # A dark cloth against a cushion only a little darker, blurred: under Canny's default
    # thresholds, above half of them.
    frame, nose, _ = draw_table(baize_bgr=(30, 62, 18), cushion_bgr=(24, 49, 14), rail_bgr=(19, 39, 11), noise=1.0)
    frame = cv2.GaussianBlur(frame, (0, 0), 1.2)
    with pytest.raises(BaizeNotFound):
        find_baize(frame, SIZE, 0.2833, BaizeParams(weak_edge_factor=1.0))
    geom = find_baize(frame, SIZE, 0.2833)
    assert np.abs(geom.corners() - nose).max() < 1.0
    assert geom.confidence >= BaizeParams().retry_min_confidence


def _with_arm(frame: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """A player's sleeve and forearm over the middle of the left cushion (two thirds of the
    side's middle), reaching onto the cloth, and a cue."""
    out = frame.copy()
    left_mid = (corners[0] + corners[3]) / 2.0
    arm = np.array([left_mid + [-60, -62], left_mid + [70, -30], left_mid + [70, 34], left_mid + [-60, 62]])
    cv2.fillPoly(out, [np.round(arm).astype(np.int32)], (120, 150, 205), cv2.LINE_AA)
    cv2.line(out, tuple(np.round(left_mid + [-60, 40]).astype(int)), tuple(np.round(left_mid + [150, 60]).astype(int)),
             (90, 170, 210), 3, cv2.LINE_AA)
    return out


def test_an_arm_over_part_of_a_cushion_does_not_hide_the_baize():
    frame, nose, _ = draw_table(rotation_deg=1.0)
    geom = find_baize(_with_arm(frame, nose), SIZE, 0.2833)
    assert np.abs(geom.corners() - nose).max() < 1.0


# Frame 0 of clips of the independent renderer (../shared/synthdata/independent-renders): the
# table it draws has its own cloths, dark rails, lens distortion and a tilted camera. Corner
# errors against the truth's projected playing-area corners (bed plane), measured at this
# commit: max / mean px.
#   snooker_hard_shot00      1.5 / 1.0   (before: no baize, the faint bed edges under Canny's thresholds)
#   snooker_hard_shot01      3.4 / 1.7   (before: no baize, rail edges paired with noses only)
#   carom_realistic_shot00   0.7 / 0.4   (before: 7.4 / 6.3, the seen noses)
#   blackball_hard_shot03    0.7 / 0.5   (before: 20.3 / 19.1, the cushion backs on the short sides)
#   snooker_realistic_session01 3.5 / 2.2 (before: 19.9 / 17.6)
#   blackball_realistic_shot02  0.5 / 0.3 (unchanged)
INDEPENDENT_CLIPS = ("snooker_hard_shot00_s1", "snooker_hard_shot01_s1", "carom_realistic_shot00_s1",
                     "blackball_hard_shot03_s1", "snooker_realistic_session01_s1", "blackball_realistic_shot02_s1")


@pytest.mark.parametrize("clip", INDEPENDENT_CLIPS)
def test_independent_renders_baize_corners(clip):
    folder = INDEPENDENT / clip
    if not (folder / "gt.json").is_file():
        pytest.skip(f"independent renders folder {INDEPENDENT} is absent (it is not part of a clone)")
    from molt_core.pipeline import ShotPipeline
    from molt_core.table import modality_preset
    truth = json.loads((folder / "gt.json").read_text())
    cap = cv2.VideoCapture(str(folder / "video.avi"))
    try:
        ok, frame = cap.read()
    finally:
        cap.release()
    assert ok, f"{folder / 'video.avi'}: no first frame"
    geom = ShotPipeline(modality_preset(truth["modality"]), 20.0, (640, 480)).find_geometry(frame)
    want = np.asarray(truth["baize"]["corners_px"], dtype=np.float64)
    got = geom.corners()
    err = np.array([np.linalg.norm(want - p, axis=1).min() for p in got])
    assert err.max() <= 4.0 and err.mean() <= 2.5, f"corner errors {np.round(err, 2)} px"
    assert geom.confidence >= 0.6


@pytest.mark.realdata
def test_real_stills_ball_millimetres_through_the_bed_plane(realdata):
    """The real rig (tests/data/realrig-snooker.toml: camera 1524 mm above the bed, 37 mm
    cushions, 52.3 mm balls) with balls at hand-measured table mm (projector_on-with_halo_2,
    origin the table's centre, y up): a ball's pixel centre, pulled to its contact point (the
    pipeline's parallax rule), through the geometry found with the heights. On the first ten
    stills the median of the per-still mean errors is 4.2 mm at this commit; through the seen
    noses' rectangle (no heights) it is 12.3 mm: the noses' band on this rig is the perspective
    of the raised nose, not cloth."""
    folder = realdata / "overhead-snooker-stills" / "projector_on-with_halo_2"
    cases = json.loads((folder / "testcases.json").read_text())["cases"][:10]
    height, radius, size = 1524.0, 52.3 / 2.0, (1881.0, 943.0)
    per_still = []
    for case in cases:
        frame = cv2.imread(str(folder / case["image"].split("/")[-1]))
        geom = find_baize(frame, size, 0.6017, camera_height_mm=height, cushion_height_mm=37.0)
        px = np.array([[b["pixelX"], b["pixelY"]] for b in case["balls"]], dtype=np.float64)
        want = np.array([[b["x"], b["y"]] for b in case["balls"]], dtype=np.float64)
        nadir = np.array([(frame.shape[1] - 1) / 2.0, (frame.shape[0] - 1) / 2.0])
        xy = geom.px_to_mm(nadir + (px - nadir) * (height - radius) / height)
        got = np.column_stack([xy[:, 0] - size[0] / 2.0, size[1] / 2.0 - xy[:, 1]])
        per_still.append(float(np.linalg.norm(got - want, axis=1).mean()))
    assert np.median(per_still) <= 6.0, np.round(per_still, 1)
