"""Ball detection and identification (paper Procedure 2): kernels against NumPy references,
drawn tables with exact centres, simulator renders and the real rig's stills."""
import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from molt_core.detect import Detection, DetectionParams, TooFewBalls, detect_balls, identify_balls
from molt_core.detect.kernels import hough_votes, hough_votes_reference
from molt_core.detect.refine import fit_circles
from molt_core.geometry import BaizeGeometry
from molt_core.table import modality_preset
from tests.helpers.drawn_table import ball_colours_bgr, draw_table, sim_clip

C = ball_colours_bgr()
R = 25.5  # snooker ball radius, mm
DATA = Path(__file__).resolve().parents[2] / "data"


def _geom(nose):
    return BaizeGeometry(tuple(map(tuple, nose.tolist())), (1854.0, 935.0), 1.0)


def _nearest(dets, x, y):
    d = min(dets, key=lambda q: (q.x_px - x) ** 2 + (q.y_px - y) ** 2)
    return d, float(np.hypot(d.x_px - x, d.y_px - y))


# --- kernels --------------------------------------------------------------------------------

def test_hough_kernel_matches_numpy_reference():
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(0, 60, 500), rng.uniform(0, 40, 500)])
    ang = rng.uniform(0, 2 * np.pi, 500)
    pts = np.column_stack([pts, np.cos(ang), np.sin(ang), rng.uniform(0.5, 2.0, 500)])
    radii = np.array([5.0, 6.5, 8.0])
    fast = hough_votes(pts, radii, (40, 60))
    slow = hough_votes_reference(pts, radii, (40, 60))
    assert fast.dtype == np.float32 and fast.shape == (40, 60)
    np.testing.assert_allclose(fast, slow, rtol=1e-4, atol=1e-4)
    assert fast.sum() > 0


def test_hough_votes_peak_at_a_circle_centre():
    ang = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    c = np.array([30.3, 20.7])
    pts = np.column_stack([c[0] + 8 * np.cos(ang), c[1] + 8 * np.sin(ang), np.cos(ang), np.sin(ang), np.ones(90)])
    acc = hough_votes(pts, np.array([8.0]), (40, 60))
    y, x = np.unravel_index(np.argmax(acc), acc.shape)
    assert abs(x - c[0]) <= 1 and abs(y - c[1]) <= 1


def test_hough_votes_rejects_bad_input():
    with pytest.raises(ValueError, match="NaN"):
        hough_votes(np.full((3, 5), np.nan), np.array([5.0]), (10, 10))
    with pytest.raises(ValueError, match="at least 2x2"):
        hough_votes(np.zeros((0, 5)), np.array([5.0]), (1, 10))


def test_circle_fit_recovers_centre_despite_outliers():
    rng = np.random.default_rng(3)
    a = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    x = 12.34 + 7.5 * np.cos(a) + rng.normal(0, 0.05, 48)
    y = -4.56 + 7.5 * np.sin(a) + rng.normal(0, 0.05, 48)
    x[:8] += 3.0  # a shadow's edge on one side
    cx, cy, r, ok = fit_circles(x[None], y[None], np.ones((1, 48), bool), init=([12.0], [-4.0], [7.5]))
    assert ok[0]
    assert cx[0] == pytest.approx(12.34, abs=0.05) and cy[0] == pytest.approx(-4.56, abs=0.05)
    assert r[0] == pytest.approx(7.5, abs=0.05)
    _, _, _, ok = fit_circles(x[None, :5], y[None, :5], np.ones((1, 5), bool))
    assert not ok[0]


# --- drawn tables ---------------------------------------------------------------------------

SNOOKER_SET = [(300, 300, "red"), (351, 300, "red"), (900, 500, "white"), (1500, 200, "black"),
               (1200, 700, "pink"), (400, 800, "yellow"), (700, 450, "blue"), (1000, 300, "brown"),
               (1600, 600, "green"), (30, 30, "red")]


@pytest.mark.parametrize("baize_bgr", [(140, 70, 10), (110, 110, 110)], ids=["blue-cloth", "grey-cloth"])
def test_drawn_balls_found_sub_pixel_with_colours(baize_bgr):
    balls = [(x, y, R, C[c]) for x, y, c in SNOOKER_SET]
    frame, nose, centres = draw_table(baize_bgr=baize_bgr, cushion_bgr=tuple(int(v * 0.8) for v in baize_bgr),
                                      balls=balls, pockets_mm=45.0, halos=[(1200, 700, 50)])
    dets = detect_balls(frame, _geom(nose), modality_preset("snooker"))
    assert len(dets) == len(balls)  # no pocket, halo or rail taken for a ball
    for (x, y), (_, _, colour) in zip(centres, SNOOKER_SET):
        d, err = _nearest(dets, x, y)
        assert err < 0.25, (colour, err)
        assert d.colour == colour
        assert d.radius_px == pytest.approx(R * 0.2833, rel=0.1)
        assert 0.0 <= d.score <= 1.0


def test_touching_balls_are_two_detections():
    balls = [(800, 400, R, C["red"]), (851, 400, R, C["red"]), (825.5, 444.2, R, C["red"])]
    frame, nose, centres = draw_table(balls=balls)
    dets = detect_balls(frame, _geom(nose), modality_preset("snooker"))
    assert len(dets) == 3
    for x, y in centres:
        assert _nearest(dets, x, y)[1] < 0.5


def test_paper_variant_uses_paper_ranges_and_integer_centres():
    balls = [(600, 400, R, C["white"]), (1200, 500, R, C["yellow"])]
    frame, nose, centres = draw_table(balls=balls)
    params = DetectionParams.paper()
    assert params.paper_hsv and not params.refine
    dets = detect_balls(frame, _geom(nose), modality_preset("snooker"), params)
    for (x, y), colour in zip(centres, ("white", "yellow")):
        d, err = _nearest(dets, x, y)
        assert d.colour == colour and err < 1.0
        assert d.x_px == pytest.approx(round(d.x_px), abs=1e-9)  # no sub-pixel refinement


def test_bad_arguments_are_named():
    frame, nose, _ = draw_table()
    m = modality_preset("snooker")
    with pytest.raises(ValueError, match="uint8 BGR"):
        detect_balls(frame[..., 0], _geom(nose), m)
    with pytest.raises(ValueError, match="BaizeGeometry"):
        detect_balls(frame, nose, m)
    tiny = BaizeGeometry(tuple(map(tuple, nose.tolist())), (185400.0, 93500.0), 1.0)
    with pytest.raises(ValueError, match="ball radius"):
        detect_balls(frame, tiny, m)
    with pytest.raises(ValueError, match="DetectionParams.min_separation"):
        DetectionParams(min_separation=5.0)


# --- identification -------------------------------------------------------------------------

def _det(x, y, colour, score, votes=None):
    return Detection(x, y, 7.0, colour, score, votes or ((colour, score),))


def test_identify_numbers_balls_in_reading_order_and_keeps_the_best():
    m = modality_preset("carom")
    dets = [_det(100, 50, "white", 0.9), _det(300, 80, "white", 0.5), _det(50, 200, "red", 0.8),
            _det(200, 120, "yellow", 0.7)]
    ids = identify_balls(dets, m)
    assert [i for i, _ in ids] == ["white", "yellow", "red"]
    assert dict(ids)["white"].x_px == 100  # the better of the two whites
    snooker = modality_preset("snooker")
    reds = [_det(x, y, "red", 0.9) for x, y in ((300, 40), (100, 60), (200, 40.2), (50, 40.1))]
    ids = dict(identify_balls(reds, snooker))
    assert (ids["red_1"].y_px, ids["red_2"].y_px, ids["red_3"].y_px, ids["red_4"].y_px) == (40, 40.1, 40.2, 60)


def test_identify_moves_a_surplus_ball_to_a_missing_colour_it_voted_for():
    m = modality_preset("carom")
    dets = [_det(100, 50, "white", 0.9), _det(300, 80, "white", 0.6, (("white", 0.6), ("yellow", 0.5))),
            _det(50, 200, "red", 0.8)]
    ids = dict(identify_balls(dets, m))
    assert ids["yellow"].x_px == 300


def test_too_few_balls_names_the_counts():
    m = modality_preset("carom")
    with pytest.raises(TooFewBalls, match=r"found 1 balls .* needs at least 3 .*white 1/1, yellow 0/1, red 0/1"):
        identify_balls([_det(1, 1, "white", 0.9)], m)
    assert issubclass(TooFewBalls, ValueError)
    with pytest.raises(ValueError, match="'pink' is not in the carom set"):
        identify_balls([_det(1, 1, "pink", 0.9)], m)


# --- simulator renders ----------------------------------------------------------------------

@pytest.mark.parametrize("name, seed", [("blackball", 0), ("carom", 1), ("snooker", 2)])
def test_simulator_renders_every_ball_found_with_its_colour(name, seed):
    pytest.importorskip("molt_core.sim")
    from molt_core.baize import find_baize
    m = modality_preset(name)
    clip = sim_clip(name, seed)
    frame = clip.frames[0]
    geom = find_baize(frame, (m.table.length_mm, m.table.width_mm), m.camera.px_per_mm(frame.shape[1]))
    ids = identify_balls(detect_balls(frame, geom, m), m)
    assert len(ids) == len(clip.truth.balls)
    errors = []
    for b in clip.truth.balls:
        gt = b.xy_px[0]
        d, err = _nearest([d for _, d in ids], gt[0], gt[1])
        assert d.colour == b.colour, b.id
        isolated = all(np.hypot(*(o.xy_px[0] - gt)) > 2.6 * d.radius_px for o in clip.truth.balls if o is not b)
        # The simulator draws snooker's green ball in the cloth's own colour: only its
        # shading outlines it, so it is found but not to half a pixel.
        clear = isolated and not (name == "snooker" and b.colour == "green")
        errors.append((err, clear))
    assert max(e for e, _ in errors) < 3.0
    # Balls with a clear silhouette are located to half a pixel; racked balls are not yet.
    assert max(e for e, clear in errors if clear) < 0.5


# --- the real rig ---------------------------------------------------------------------------

def _match(gt, pred, tol):
    pairs = sorted((float(np.hypot(*(g - p))), i, j) for i, g in enumerate(gt) for j, p in enumerate(pred))
    used_g, used_p, n = set(), set(), 0
    for d, i, j in pairs:
        if d > tol:
            break
        if i not in used_g and j not in used_p:
            used_g.add(i)
            used_p.add(j)
            n += 1
    return n


@pytest.fixture(scope="module")
def rig():
    from appliance.config import build_modality, load_config
    return build_modality(load_config(str(DATA / "realrig-snooker.toml")).game)


@pytest.mark.realdata
@pytest.mark.parametrize("folder, step", [("projector_on-with_halo_2", 1), ("projector_on-without_halo", 1),
                                          ("projector_on-with_halo", 1)])
def test_real_stills_precision_and_recall(realdata, rig, folder, step):
    """Detection on the rig's stills: precision and recall >= 0.95 within 4 px. The baize is
    found once per session (the camera is fixed); mm-only ground truth goes through the
    homography fitted on the pixel/mm pairs of projector_on-with_halo_2."""
    from molt_core.baize import find_baize
    stills = realdata / "overhead-snooker-stills"
    cases = json.loads((stills / folder / "testcases.json").read_text())["cases"][::step]
    ref = json.loads((stills / "projector_on-with_halo_2" / "testcases.json").read_text())["cases"]
    mm = np.array([(b["x"], b["y"]) for c in ref for b in c["balls"]], float)
    px = np.array([(b["pixelX"], b["pixelY"]) for c in ref for b in c["balls"]], float)
    h_mm, _ = cv2.findHomography(mm, px, 0)
    geom = None
    tp = n_pred = n_gt = colour_ok = 0
    for case in cases:
        frame = cv2.imread(str(stills / folder / case["image"].split("/")[-1]))
        if geom is None:
            geom = find_baize(frame, (rig.table.length_mm, rig.table.width_mm), rig.camera.px_per_mm(frame.shape[1]))
        ids = identify_balls(detect_balls(frame, geom, rig), rig)
        pred = np.array([(d.x_px, d.y_px) for _, d in ids])
        if "pixelX" in case["balls"][0]:
            gt = np.array([(b["pixelX"], b["pixelY"]) for b in case["balls"]])
        else:
            gt = cv2.perspectiveTransform(np.array([[(b["x"], b["y"]) for b in case["balls"]]], float), h_mm)[0]
        tp += _match(gt, pred, 4.0)
        n_pred += len(pred)
        n_gt += len(gt)
        if "type" in case["balls"][0]:
            for b, g in zip(case["balls"], gt):
                d = min((d for _, d in ids), key=lambda q: np.hypot(q.x_px - g[0], q.y_px - g[1]))
                colour_ok += np.hypot(d.x_px - g[0], d.y_px - g[1]) < 4.0 and d.colour == b["type"].lower()
    assert tp / n_pred >= 0.95 and tp / n_gt >= 0.95, (tp, n_pred, n_gt)
    if "type" in cases[0]["balls"][0]:
        assert colour_ok / n_gt >= 0.95


def test_dominant_gradient_kernel_matches_numpy_reference():
    from molt_core.detect.kernels import dominant_gradient, dominant_gradient_reference
    rng = np.random.default_rng(5)
    gx3 = rng.normal(0, 10, (23, 31, 3)).astype(np.float32)
    gy3 = rng.normal(0, 10, (23, 31, 3)).astype(np.float32)
    fast = dominant_gradient(gx3, gy3)
    slow = dominant_gradient_reference(gx3, gy3)
    np.testing.assert_array_equal(fast[0], slow[0])
    np.testing.assert_array_equal(fast[1], slow[1])
    with pytest.raises(ValueError, match="must be the same"):
        dominant_gradient(gx3, gy3[:, :5])


# --- balls inside a rack --------------------------------------------------------------------

def test_third_corners_are_equilateral_and_only_for_touching_pairs():
    from molt_core.detect.rack import third_corners
    r = 10.0
    xy = np.array([[0.0, 0.0], [20.0, 0.0], [100.0, 0.0]])  # one touching pair, one far ball
    got = third_corners(xy, r)
    want = np.array([[10.0, 20.0 * np.sqrt(3) / 2], [10.0, -20.0 * np.sqrt(3) / 2]])
    assert got.shape == (2, 2)
    np.testing.assert_allclose(sorted(got.tolist()), sorted(want.tolist()), atol=1e-9)
    assert third_corners(xy[:1], r).shape == (0, 2)


def test_ring_covered_matches_a_brute_force_count():
    from molt_core.detect.rack import ring_covered
    r = 10.0
    hexagon = np.array([[2 * r * np.cos(a), 2 * r * np.sin(a)] for a in np.arange(6) * np.pi / 3])
    got = ring_covered(np.array([0.0, 0.0]), np.array([0.0, 50.0]), hexagon, r)
    ang = (np.arange(48) + 0.5) * 2 * np.pi / 48
    pts = [(rho * np.cos(a), rho * np.sin(a)) for a in ang for rho in np.linspace(1.2, 1.45, 3) * r]
    brute = np.mean([min(np.hypot(px - hx, py - hy) for hx, hy in hexagon) <= 1.05 * r for px, py in pts])
    assert got[0] == pytest.approx(brute)
    assert 0.85 <= got[0] < 1.0  # a hexagon of touching neighbours covers most of the ring
    assert got[1] == 0.0  # far from every neighbour


def _rack(apex_mm, r_mm, rows=5):
    """Centres (mm) of a triangle of touching balls, apex first, pointing to -x."""
    out = []
    for row in range(rows):
        for k in range(row + 1):
            out.append((apex_mm[0] + row * r_mm * np.sqrt(3), apex_mm[1] + (k - row / 2.0) * 2 * r_mm))
    return out


def _paint_balls(frame, centres_px, radius_px, bgr, limb=0.15):
    """Flat, glossy-looking balls (weak limb darkening, as the real rig's saturated reds), 4x
    supersampled: touching balls meet in a thin seam, with no cloth between them."""
    out = frame.astype(np.float32)
    ss = 4
    for cx, cy in centres_px:
        x0, y0 = int(cx - radius_px - 2), int(cy - radius_px - 2)
        n = int(2 * radius_px + 5)
        yy, xx = np.mgrid[0:n * ss, 0:n * ss].astype(np.float32)
        xx, yy = x0 + (xx + 0.5) / ss - 0.5, y0 + (yy + 0.5) / ss - 0.5
        d = np.hypot(xx - cx, yy - cy) / radius_px
        inside = d <= 1.0
        shade = 1.0 - limb * (1.0 - np.sqrt(np.clip(1.0 - d * d, 0.0, 1.0)))
        cover = inside.reshape(n, ss, n, ss).mean(axis=(1, 3))[..., None]
        col = (np.array(bgr, np.float32) * np.where(inside, shade, 0.0)[..., None]).reshape(n, ss, n, ss, 3).sum(axis=(1, 3))
        col = col / np.maximum(inside.reshape(n, ss, n, ss).sum(axis=(1, 3)), 1)[..., None]
        patch = out[y0:y0 + n, x0:x0 + n]
        out[y0:y0 + n, x0:x0 + n] = patch * (1.0 - cover) + col * cover
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def _rack_frame(drop=None, cloth=(140, 70, 10)):
    from molt_core.geometry import apply_homography
    from tests.helpers.drawn_table import table_homography
    hm = table_homography((1280, 720), (1854.0, 935.0), 0.6, 0.5, 0.01)
    mm = _rack((1300.0, 467.5), R)
    if drop is not None:
        mm.pop(drop)
    frame, nose, _ = draw_table(frame_size=(1280, 720), px_per_mm=0.6, baize_bgr=cloth,
                                cushion_bgr=tuple(int(v * 0.8) for v in cloth), rotation_deg=0.5)
    px = apply_homography(hm, np.array(mm, float))
    return _paint_balls(frame, px, R * 0.6, C["red"]), nose, px


def test_the_three_balls_inside_a_rack_of_fifteen_are_found():
    """A triangle of fifteen touching reds at the real rig's scale (ball radius 15 px), drawn
    flat as that camera sees its reds: the three inside it touch only reds, so their ring is
    red all round and their edges are thin seams; they are found where the touching balls
    leave room for them."""
    frame, nose, centres = _rack_frame()
    m = modality_preset("snooker")
    dets = detect_balls(frame, _geom(nose), m)
    plain = detect_balls(frame, _geom(nose), m, DetectionParams(surrounded=False))
    inside = [4, 7, 8]  # row 3's middle ball and row 4's two middle balls
    assert len(dets) == 15
    for k, (x, y) in enumerate(centres):
        d, err = _nearest(dets, x, y)
        assert err < 1.0 and d.colour == "red", (k, err)
    # Without the rack search the inside balls are missed (this is what the search is for).
    missed = [k for k, (x, y) in enumerate(centres) if _nearest(plain, x, y)[1] > 4.0]
    assert missed and set(missed) <= set(inside), missed


@pytest.mark.parametrize("cloth", [(140, 70, 10), (110, 110, 110)], ids=["blue-cloth", "grey-cloth"])
def test_no_ball_is_invented_in_a_gap_of_the_rack(cloth):
    """The same rack with its middle ball taken out: cloth shows there, no red is found there.
    (On the blue cloth the hole is taken for a blue ball, as before the rack search: a ball of
    the cloth's colour is found by its circle alone; on a grey cloth nothing is found.)"""
    frame, nose, centres = _rack_frame(drop=4, cloth=cloth)
    dets = detect_balls(frame, _geom(nose), modality_preset("snooker"))
    reds = [d for d in dets if d.colour == "red"]
    assert len(reds) == 14
    for x, y in centres:
        assert _nearest(reds, x, y)[1] < 1.0
    if cloth == (110, 110, 110):
        assert len(dets) == 14


def test_widest_gap_of_a_pack_and_of_a_ball_on_its_edge():
    from molt_core.detect.rack import widest_gap
    r = 10.0
    hexagon = np.array([[2 * r * np.cos(a), 2 * r * np.sin(a)] for a in np.arange(6) * np.pi / 3])
    assert widest_gap(0.0, 0.0, hexagon, r) == pytest.approx(60.0)
    # Neighbours off their places (turned alternately by +-9 degrees, 0.3 radii sideways, and
    # 1.8 to 2.6 radii away, as fits inside a blurred pack) still close the ring; a missing one opens it.
    ang = np.arange(6) * np.pi / 3 + np.radians(9.0) * np.array([1, -1, 1, -1, 1, -1])
    dist = r * np.array([1.8, 2.6, 2.0, 2.4, 1.9, 2.2])
    moved = np.column_stack([dist * np.cos(ang), dist * np.sin(ang)])
    assert widest_gap(0.0, 0.0, moved, r) == pytest.approx(78.0)
    assert widest_gap(0.0, 0.0, hexagon[1:], r) == pytest.approx(120.0)
    # Only touching neighbours count: the hexagon pushed out to 3 radii leaves nothing round it.
    assert widest_gap(0.0, 0.0, 1.5 * hexagon, r) == 360.0
    assert widest_gap(0.0, 0.0, hexagon[:1], r) == 360.0


@pytest.mark.parametrize("seed", [1, 2])
def test_hard_tier_rack_every_red_found(seed, monkeypatch):
    """Hard-tier renders (blur, noise, uneven light; ball radius 7 px) of a full snooker rack,
    on the still the pipeline detects on (median of the first frames): every ball is found
    with its colour, within 3 px of the truth (the green 5). Inside the pack the blurred seams pull the
    usual silhouette fit small and the neighbours' fits are 1-2.5 px off, so without the
    narrow refit and the all-round neighbour test (``detect_rack``) two or three inside reds
    are missed."""
    pytest.importorskip("molt_core.sim")
    from molt_core.detect import rack as detect_rack
    from molt_core.pipeline import PipelineOptions, ShotPipeline, still_image
    m = modality_preset("snooker")
    clip = sim_clip("snooker", seed, tier="hard")
    head = clip.frames[:PipelineOptions().still_frames]
    pipe = ShotPipeline(m, clip.fps, clip.frame_size)
    img = pipe._work(still_image(head))
    geom = pipe.find_geometry(head[0])
    ids = identify_balls(detect_balls(img, geom, m), m)
    assert len(ids) == len(clip.truth.balls) == 22
    for b in clip.truth.balls:
        d, err = _nearest([d for _, d in ids], *b.xy_px[0])
        # The green is drawn in the cloth's colour (only its shading outlines it): 4.1 px off on seed 2.
        assert err < (5.0 if b.colour == "green" else 3.0) and d.colour == b.colour, (b.id, err, d.colour)
    monkeypatch.setattr(detect_rack, "MAX_GAP_DEG", 0.0)
    monkeypatch.setattr(detect_rack, "NARROW", 0.3)
    old = detect_balls(img, geom, m)
    missed = [b.id for b in clip.truth.balls if _nearest(old, *b.xy_px[0])[1] > (5.0 if b.colour == "green" else 3.0)]
    assert missed and all(k.startswith("red") for k in missed), missed
