"""The motion meter on synthetic frames: a baize, balls as discs, arms as polygons."""
import cv2
import numpy as np
import pytest

from appliance.daemon.differencing import MotionMeter, MotionParams, SettledBall
from molt_core.geometry import BaizeGeometry

W, H = 640, 480
GEOM = BaizeGeometry(((40.0, 60.0), (600.0, 60.0), (600.0, 420.0), (40.0, 420.0)), (1854.0, 935.0))
BAIZE = (51, 115, 13)       # BGR
R = 8.0
BALLS = [(200.0, 200.0, (235, 235, 235), True), (400.0, 300.0, (30, 30, 200), False),
         (300.0, 150.0, (20, 20, 20), False), (500.0, 380.0, (40, 200, 230), False)]


def frame(balls=BALLS, gain=1.0, noise=0.0, seed=0, arm=None):
    img = np.full((H, W, 3), (60, 60, 90), np.uint8)
    cv2.fillConvexPoly(img, np.round(GEOM.corners()).astype(np.int32), BAIZE)
    for x, y, colour, _ in balls:
        cv2.circle(img, (int(round(x * 16)), int(round(y * 16))), int(R * 16), colour, -1, cv2.LINE_AA, 4)
    if arm is not None:
        cv2.fillConvexPoly(img, np.asarray(arm, np.int32), (120, 150, 200))
    out = img.astype(np.float64) * gain
    if noise:
        out += np.random.default_rng(seed).normal(0, noise, out.shape)
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def settled(balls=BALLS):
    return [SettledBall(x, y, R, cue) for x, y, _, cue in balls]


def meter(**kw):
    m = MotionMeter((W, H), GEOM, MotionParams(**kw))
    n = m.set_reference(frame(), settled())
    return m, n


def test_still_frames_measure_nothing_even_with_noise():
    m, n = meter()
    assert n == 4
    for i in range(5):
        s = m.measure(frame(noise=3.0, seed=i))
        assert s.motion < 1e-4
        assert s.ball_moved is not None and s.ball_moved < 0.05
        assert s.brightness_change < 0.01
        assert s.n_balls == 4


def test_a_ball_rolling_away_is_seen():
    m, _ = meter()
    m.measure(frame())
    moved = [(230.0, 200.0, BALLS[0][2], True)] + BALLS[1:]
    s = m.measure(frame(moved))
    assert s.ball_moved > 0.9
    assert s.balls_moved_share == pytest.approx(0.25)
    assert s.motion > 0.0005
    assert s.cue_motion > 0.001


def test_a_slow_red_ball_is_seen_by_the_lagged_difference():
    m, _ = meter(lag_frames=3)
    for step in range(6):  # 1 px per frame: 3 px against the frame three back
        b = list(BALLS)
        b[1] = (400.0 + step, 300.0, BALLS[1][2], False)
        s = m.measure(frame(b, noise=2.0, seed=step))
    assert s.motion > 0.0004
    # and a still table right after stops registering once the lag has passed
    for step in range(4):
        s = m.measure(frame(b, noise=2.0, seed=10 + step))
    assert s.motion < 1e-4


def test_an_arm_over_a_ball_is_not_a_ball_moving():
    m, _ = meter()
    m.measure(frame())
    arm = [(0, 150), (230, 180), (230, 230), (0, 260)]  # covers the white ball and its surroundings
    s = m.measure(frame(arm=arm))
    assert s.ball_moved < 0.1
    assert s.motion > 0.01
    assert s.cue_motion > 0.05


def test_lights_switched_changes_brightness_not_balls():
    m, _ = meter()
    m.measure(frame())
    s = m.measure(frame(gain=0.6))
    assert s.brightness_change == pytest.approx(0.4, abs=0.03)
    assert s.motion < 0.001
    assert s.ball_moved < 0.1


def test_a_green_ball_on_green_baize_does_not_take_part():
    balls = BALLS + [(450.0, 120.0, (60, 125, 20), False)]
    m = MotionMeter((W, H), GEOM)
    assert m.set_reference(frame(balls), settled(balls)) == 4


def test_clear_reference():
    m, _ = meter()
    m.clear_reference()
    assert not m.has_reference
    assert m.measure(frame()).ball_moved is None


def test_bad_frames_and_params_are_named():
    m, _ = meter()
    with pytest.raises(ValueError, match=r"\(480, 640, 3\) uint8"):
        m.measure(np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(ValueError, match="pixel_threshold"):
        MotionParams(pixel_threshold=0)
    with pytest.raises(ValueError, match="cover no pixel"):
        MotionMeter((W, H), BaizeGeometry(((1000.0, 1000.0), (1100.0, 1000.0), (1100.0, 1050.0), (1000.0, 1050.0)),
                                          (1854.0, 935.0)))


def test_a_rolling_ball_is_a_ball_shaped_region_an_arm_or_a_cue_tip_is_not():
    m, _ = meter()
    m.measure(frame())
    moved = [(230.0, 200.0, BALLS[0][2], True)] + BALLS[1:]
    assert m.measure(frame(moved)).ball_blob >= 0.5
    # an arm reaching in over the cushion: one region touching the baize edge
    m, _ = meter()
    m.measure(frame())
    assert m.measure(frame(arm=[(0, 150), (230, 180), (230, 230), (0, 260)])).ball_blob == 0.0
    # a cue sliding to and fro by the cue ball: its tip is a thin region
    m, _ = meter()
    cue = lambda x: [(0, 236), (x, 238), (x, 242), (0, 244)]
    m.measure(frame(arm=cue(170)))
    assert m.measure(frame(arm=cue(185))).ball_blob == 0.0
