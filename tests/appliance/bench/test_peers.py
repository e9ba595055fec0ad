"""The bench's peers: OpenCV trackers and per-frame circle detection with Hungarian association."""
import itertools
from types import SimpleNamespace

import numpy as np
import pytest

from appliance.bench import peers
from molt_core.detect import detect_balls
from molt_core.metrics import evaluate_tracks
from molt_core.shot import BallTrack, ShotTrack
from molt_core.table import modality_preset
from molt_core.tracker.bench import disc_clip


@pytest.fixture(scope="module")
def carom_clip():
    """A tiny rendered clip: three carom balls, two moving 4-7 px per frame, 10 frames."""
    m = modality_preset("carom")
    return m, disc_clip(m, n_frames=10, seed=4, n_moving=2, speed_px=(4.0, 7.0))


def truth_of(clip, modality) -> ShotTrack:
    balls = []
    n = len(clip.frames)
    for bid, colour, _x, _y, r in clip.balls:
        xy = clip.truth[bid]
        balls.append(BallTrack(bid, colour, r, np.arange(n), xy, clip.geom.px_to_mm(xy), np.zeros(n), np.zeros(n, bool)))
    return ShotTrack(modality.name, 20.0, (640, 480), n, clip.geom.corners(), clip.geom.size_mm, balls, {})


def test_hungarian_is_minimal_against_brute_force():
    rng = np.random.default_rng(3)
    for shape in [(3, 3), (3, 5), (5, 3), (4, 4)]:
        cost = rng.uniform(0, 10, shape)
        rows, cols = peers.hungarian(cost)
        # brute force over injective maps of the smaller side
        n, m = shape
        if n <= m:
            best = min(sum(cost[i, p[i]] for i in range(n)) for p in itertools.permutations(range(m), n))
        else:
            best = min(sum(cost[p[j], j] for j in range(m)) for p in itertools.permutations(range(n), m))
        assert len(rows) == min(shape)
        assert cost[rows, cols].sum() == pytest.approx(best)


def test_circle_hungarian_follows_the_rendered_balls(carom_clip):
    m, clip = carom_clip
    truth = truth_of(clip, m)
    pred = peers.run_circle_hungarian(clip.frames, 0, clip.balls, clip.geom, m, truth, detect_balls)
    assert [b.id for b in pred.balls] == [b[0] for b in clip.balls]
    assert pred.extra["method"] == "circle-hungarian"
    r = evaluate_tracks(truth, pred)
    assert r["idf1"] > 0.95 and r["id_switches"] == 0
    assert r["motp_px"] < 1.5


def _det(x, y, colour):
    return SimpleNamespace(x_px=float(x), y_px=float(y), colour=colour)


def _template(n_frames):
    return ShotTrack("carom", 20.0, (640, 480), n_frames, np.array([[0, 0], [639, 0], [639, 479], [0, 479]], float),
                     (2840.0, 1420.0), [], {})


def test_circle_hungarian_association_rules():
    """Colours never mix, the cheaper pairing wins, a missed frame leaves a gap, and the gate
    widens while a ball is missing so a far jump is picked up again."""
    geom = SimpleNamespace(px_to_mm=lambda xy: np.asarray(xy, float) * 2.0)
    balls = [("white", "white", 100.0, 100.0, 5.0), ("yellow", "yellow", 110.0, 100.0, 5.0),
             ("red", "red", 300.0, 300.0, 5.0)]
    per_frame = [
        [],
        # white and yellow close together; a red detection right on top of the white is ignored
        [_det(112, 100, "yellow"), _det(101, 100, "white"), _det(101, 101, "red"), _det(301, 300, "red")],
        # frame 2: red missing
        [_det(102, 100, "white"), _det(114, 100, "yellow")],
        # frame 3: red jumped 70 px (14 radii > gate 8 radii, < 16 radii after one missed frame)
        [_det(103, 100, "white"), _det(116, 100, "yellow"), _det(371, 300, "red")],
    ]
    frames = [np.zeros((4, 4, 3), np.uint8)] * len(per_frame)
    calls = iter(per_frame[1:])
    shot = peers.run_circle_hungarian(frames, 0, balls, geom, None, _template(4), lambda f, g, m: next(calls))
    w, y, r = shot.balls
    assert w.xy_px.tolist() == [[100, 100], [101, 100], [102, 100], [103, 100]]
    assert y.xy_px.tolist() == [[110, 100], [112, 100], [114, 100], [116, 100]]
    assert r.frames.tolist() == [0, 1, 3]
    assert r.xy_px[-1].tolist() == [371, 300]
    assert np.allclose(r.xy_mm, r.xy_px * 2.0)


def test_circle_hungarian_gate_without_misses_rejects_far_jumps():
    geom = SimpleNamespace(px_to_mm=lambda xy: np.asarray(xy, float))
    balls = [("red", "red", 300.0, 300.0, 5.0)]
    dets = iter([[_det(370, 300, "red")]])
    shot = peers.run_circle_hungarian([np.zeros((4, 4, 3), np.uint8)] * 2, 0, balls, geom, None, _template(2),
                                      lambda f, g, m: next(dets))
    assert shot.balls[0].frames.tolist() == [0]


def test_opencv_tracker_tracks_a_still_and_a_moving_ball(carom_clip):
    m, clip = carom_clip
    name = "MIL"  # in the box's OpenCV and in contrib
    if peers.opencv_tracker_factory(name) is None:
        pytest.skip("this OpenCV has no TrackerMIL")
    truth = truth_of(clip, m)
    pred = peers.run_opencv_tracker(name, clip.frames, 0, clip.balls, clip.geom, truth)
    assert pred.extra["method"] == name
    assert [b.id for b in pred.balls] == [b[0] for b in clip.balls]
    for b in pred.balls:
        assert b.frames[0] == 0 and np.all(np.diff(b.frames) > 0)
        assert b.xy_px.shape == (len(b.frames), 2)
    still = [k for k, b in enumerate(clip.balls) if np.ptp(clip.truth[b[0]], axis=0).max() < 0.5]
    assert still, "the clip should have a ball at rest"
    k = still[0]
    err = np.linalg.norm(pred.balls[k].xy_px - clip.truth[clip.balls[k][0]][pred.balls[k].frames], axis=1)
    assert err[0] == pytest.approx(0.0, abs=1e-9)  # initialised on the ball molt gets
    assert np.median(err) < clip.balls[k][4]       # MIL drifts on a plain ball, but stays on it


def test_every_available_opencv_tracker_runs(carom_clip):
    m, clip = carom_clip
    truth = truth_of(clip, m)
    names = peers.available_opencv_trackers()
    assert "MIL" in names or not names
    for name in names:
        pred = peers.run_opencv_tracker(name, clip.frames[:3], 0, clip.balls[:1], clip.geom, truth)
        assert len(pred.balls) == 1 and pred.balls[0].frames[0] == 0


def test_unknown_and_unavailable_trackers_are_named(monkeypatch, carom_clip):
    m, clip = carom_clip
    with pytest.raises(ValueError, match="unknown OpenCV tracker 'Nope'.*CSRT"):
        peers.opencv_tracker_factory("Nope")
    monkeypatch.setitem(peers.OPENCV_TRACKERS, "Ghost", ("legacy", "TrackerGhost_create"))
    assert "Ghost" not in peers.available_opencv_trackers()
    assert "make bench" in peers.unavailable_reason("Ghost")
    with pytest.raises(RuntimeError, match="no cv2.legacy.TrackerGhost_create in OpenCV"):
        peers.run_opencv_tracker("Ghost", clip.frames, 0, clip.balls, clip.geom, truth_of(clip, m))


def test_init_context_sets_the_initial_square(carom_clip):
    """Each tracker starts on a square of INIT_CONTEXT diameters around the ball: the recorded
    init box (through a fake tracker) is centred on the ball with that side."""
    m, clip = carom_clip
    seen = []

    class Fake:
        def init(self, img, box):
            seen.append(box)

        def update(self, img):
            x, y, w, h = seen[0]
            return True, (x, y, w, h)

    bid, colour, x, y, r = clip.balls[0]
    import appliance.bench.peers as p
    orig = p.opencv_tracker_factory
    p.opencv_tracker_factory = lambda name: Fake
    try:
        shot = p.run_opencv_tracker("MOSSE", clip.frames[:2], 0, [clip.balls[0]], clip.geom, truth_of(clip, m))
        with pytest.raises(ValueError, match="context=0.1"):
            p.run_opencv_tracker("MOSSE", clip.frames[:2], 0, [clip.balls[0]], clip.geom, truth_of(clip, m), context=0.1)
    finally:
        p.opencv_tracker_factory = orig
    bx, by, side, side2 = seen[0]
    assert side == side2 == int(round(2 * r * peers.INIT_CONTEXT["MOSSE"] + 2))
    # the reported centre of the init box is the ball's centre to within the pixel rounding
    assert abs(shot.balls[0].xy_px[1, 0] - x) <= 0.5 + 1e-9 and abs(shot.balls[0].xy_px[1, 1] - y) <= 0.5 + 1e-9


def test_bad_inputs_are_refused(carom_clip):
    m, clip = carom_clip
    t = truth_of(clip, m)
    with pytest.raises(ValueError, match="no balls"):
        peers.run_circle_hungarian(clip.frames, 0, [], clip.geom, m, t, detect_balls)
    with pytest.raises(ValueError, match="first_frame=10"):
        peers.run_circle_hungarian(clip.frames, 10, clip.balls, clip.geom, m, t, detect_balls)
    with pytest.raises(ValueError, match="radius_px > 0"):
        peers.run_circle_hungarian(clip.frames, 0, [("w", "white", 1.0, 1.0, 0.0)], clip.geom, m, t, detect_balls)
    with pytest.raises(ValueError, match="gate_factor"):
        peers.run_circle_hungarian(clip.frames, 0, clip.balls, clip.geom, m, t, detect_balls, gate_factor=0)
