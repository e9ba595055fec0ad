"""Balls told by their lit cap (molt_core.detect.cap): a green ball on a green cloth, whose
silhouette hardly differs from the cloth, is found; a cloth line is no cap."""
import cv2
import numpy as np

from molt_core.detect import DetectionParams, detect_balls, identify_balls
from molt_core.detect.cap import CAP_MIN, cap_candidates, cap_strength
from molt_core.geometry import BaizeGeometry, apply_homography
from molt_core.table import modality_preset
from tests.helpers.drawn_table import draw_table, table_homography

PPM = 0.2833
CLOTH = (31, 73, 20)   # a dark green baize (BGR)


def _ball(frame, cx, cy, r, bgr, cap=110.0, limb=0.35):
    """A shaded ball: limb darkening towards its edge and a lamp's highlight at its top."""
    out = frame.astype(np.float32)
    yy, xx = np.mgrid[0:frame.shape[0], 0:frame.shape[1]].astype(np.float32)
    d = np.hypot(xx - cx, yy - cy) / r
    inside = np.clip((1.0 - d) * r + 0.5, 0.0, 1.0)[..., None]        # anti-aliased edge
    shade = (1.0 - limb * (1.0 - np.sqrt(np.clip(1.0 - d * d, 0.0, 1.0))))[..., None]
    spot = cap * np.exp(-0.5 * (np.hypot(xx - cx, yy - cy) / (0.2 * r)) ** 2)[..., None]
    ball = np.array(bgr, np.float32) * shade + spot
    return np.clip(out * (1.0 - inside) + ball * inside, 0, 255).astype(np.uint8)


def _scene():
    frame, nose, _ = draw_table(baize_bgr=CLOTH, cushion_bgr=(25, 60, 15), px_per_mm=PPM, noise=1.5, seed=3)
    hm = table_homography((640, 480), (1854.0, 935.0), PPM, 1.5, 0.01)
    geom = BaizeGeometry(tuple(map(tuple, nose.tolist())), (1854.0, 935.0), 1.0)
    r = 25.5 * geom.px_per_mm()
    where = {"green": (1300.0, 300.0), "red": (600.0, 500.0), "white": (900.0, 700.0)}
    px = {k: apply_homography(hm, np.array([v]))[0] for k, v in where.items()}
    # a white line of the cloth (the baulk line), bright like a cap but long
    a, b = apply_homography(hm, np.array([[400.0, 50.0], [400.0, 885.0]]))
    cv2.line(frame, tuple(np.round(a).astype(int)), tuple(np.round(b).astype(int)), (150, 170, 150), 1, cv2.LINE_AA)
    frame = _ball(frame, *px["green"], r, (40, 95, 28))      # just lighter than the cloth
    frame = _ball(frame, *px["red"], r, (30, 30, 170))
    frame = _ball(frame, *px["white"], r, (200, 205, 200), cap=40.0)
    return frame, geom, r, px, (a, b)


def test_a_cap_is_measured_on_the_ball_and_not_on_a_line():
    frame, geom, r, px, (a, b) = _scene()
    on_ball = cap_strength(frame, np.array([px["green"][0] + 1.0]), np.array([px["green"][1]]), r)
    mid = (a + b) / 2.0
    on_line = cap_strength(frame, np.array([mid[0]]), np.array([mid[1]]), r)
    on_cloth = cap_strength(frame, np.array([px["green"][0] + 40.0]), np.array([px["green"][1]]), r)
    assert on_ball[0] >= CAP_MIN and on_line[0] == 0.0 and on_cloth[0] == 0.0
    xs, ys, s = cap_candidates(frame, r, np.ones(frame.shape[:2], bool))
    near = np.hypot(xs - px["green"][0], ys - px["green"][1]) < 1.5
    assert near.any() and np.all(np.diff(s) <= 0)
    assert not np.any(np.hypot(xs - mid[0], ys - mid[1]) < 3 * r)


def test_a_green_ball_on_green_cloth_is_found_by_its_cap_only():
    frame, geom, r, px, _ = _scene()
    snooker = modality_preset("snooker")
    gx, gy = px["green"]

    def greens(params):
        return [d for d in detect_balls(frame, geom, snooker, params) if d.colour == "green"
                and np.hypot(d.x_px - gx, d.y_px - gy) < 1.5]

    assert greens(DetectionParams(caps=False)) == []
    found = greens(DetectionParams())
    assert len(found) == 1
    ids = dict(identify_balls(detect_balls(frame, geom, snooker), snooker))
    assert np.hypot(ids["green"].x_px - gx, ids["green"].y_px - gy) < 1.5
    assert np.hypot(ids["red_1"].x_px - px["red"][0], ids["red_1"].y_px - px["red"][1]) < 1.0


def test_the_caps_of_touching_balls_are_each_found():
    """A rack: touching reds have their caps two radii apart (less the fits' noise); every one is a
    candidate (they were suppressed within two radii of a stronger one: 3 of the 15 reds of the
    independent renders' snooker hard break were never detected)."""
    frame, geom, r, px, _ = _scene()
    x0, y0 = px["red"][0] + 80.0, px["red"][1] - 30.0
    centres = [(x0 + row * np.sqrt(3.0) * r, y0 + (k - row / 2.0) * 2.0 * r) for row in range(4) for k in range(row + 1)]
    for cx, cy in centres:
        frame = _ball(frame, cx, cy, r, (30, 30, 170))
    xs, ys, _ = cap_candidates(frame, r, np.ones(frame.shape[:2], bool))
    for cx, cy in centres:
        assert np.min(np.hypot(xs - cx, ys - cy)) < 1.0, (cx, cy)


def test_a_circle_in_the_seam_between_capped_balls_is_no_ball():
    from molt_core.detect.cap import CAP_REACH, SEAM_REACH, between_caps
    r = 7.0
    caps = np.array([[100.0, 100.0], [114.0, 100.0], [200.0, 100.0]])
    dets = np.array([[100.2, 100.1],            # a ball on its own cap
                     [107.0, 104.0],            # between the first two caps: a seam
                     [300.0, 100.0],            # a capless ball far from any cap (a white, a shadowed ball)
                     [200.0 + 1.2 * r, 100.0]])  # capless, one free cap near: not a seam
    capped = np.array([True, False, False, False])
    seams = between_caps(dets, capped, caps, r)
    # the first cap is owned by the first ball: the seam sees one free cap only
    assert seams.tolist() == [False, False, False, False]
    caps2 = np.vstack([caps, [[107.0, 100.0 + 1.7 * r]]])   # a third ball below the seam
    assert between_caps(dets, capped, caps2, r).tolist() == [False, True, False, False]
    assert between_caps(dets[1:2], np.array([True]), caps2, r).tolist() == [False]   # it has a cap: a ball
    assert CAP_REACH < SEAM_REACH
