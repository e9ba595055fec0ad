"""The offline pipeline on rendered clips: shapes, geometry, the lens path, the streaming API,
and bad input. Tracking accuracy proper is gated by tests/appliance/bench/test_pipeline_accuracy.py."""
import numpy as np
import pytest

pytest.importorskip("molt_core.detect")
pytest.importorskip("molt_core.tracker")
sim = pytest.importorskip("molt_core.sim")

import cv2  # noqa: E402

from molt_core.geometry import LensModel, order_corners  # noqa: E402
from molt_core.metrics import evaluate_tracks  # noqa: E402
from molt_core.pipeline import PipelineOptions, ShotPipeline, still_image, track_frames  # noqa: E402
from molt_core.shot import shot_from_dict, shot_to_dict  # noqa: E402
from molt_core.table import modality_preset  # noqa: E402

N_FRAMES = 70      # enough for the strike and the first collisions, short enough to be quick


@pytest.fixture(scope="module")
def carom():
    m = modality_preset("carom")
    clip = sim.simulate_shot(m, 1, tier="clean")
    return m, clip


@pytest.fixture(scope="module")
def carom_shot(carom):
    m, clip = carom
    return track_frames(clip.frames, m, clip.fps)


def test_shot_shape_and_geometry(carom, carom_shot):
    m, clip = carom
    shot = carom_shot
    assert shot.modality == "carom" and shot.fps == clip.fps and shot.frame_size == clip.frame_size
    assert shot.n_frames == len(clip.frames)
    assert sorted(b.id for b in shot.balls) == sorted(b.id for b in m.balls)
    for b in shot.balls:
        assert np.array_equal(b.frames, np.arange(len(clip.frames)))
        assert b.xy_px.shape == (len(clip.frames), 2) and np.all(np.isfinite(b.xy_px))
        assert b.radius_px == pytest.approx(clip.truth.ball(b.id).radius_px, rel=0.15)
    # The baize found matches the rendered one, corners in the same order.
    assert np.abs(np.asarray(shot.corners_px) - order_corners(clip.truth.corners_px)).max() < 8.0
    assert tuple(shot.size_mm) == (m.table.length_mm, m.table.width_mm)
    q = shot.extra["quality"]
    assert q["baize_source"] == "found" and q["balls_detected"] == 3 and q["mm_approximate"] is True
    # Round trip through the file format.
    again = shot_from_dict(shot_to_dict(shot))
    assert again.ball("white").xy_px == pytest.approx(shot.ball("white").xy_px, abs=1e-3)


def test_balls_at_rest_are_where_the_truth_says(carom, carom_shot):
    """At frame 0 every ball is still: its centre within 1 px of the truth."""
    _, clip = carom
    for b in carom_shot.balls:
        t = clip.truth.ball(b.id)
        assert np.linalg.norm(b.xy_px[0] - t.xy_px[0]) < 1.0, b.id


def _true_corners(clip, lens=None):
    c = np.asarray(clip.truth.corners_px, dtype=np.float64)
    if lens is not None:
        c = lens.distort_points(c)
    return tuple(map(tuple, c.tolist()))


def test_contact_point_mm_removes_the_parallax_of_the_ball_centre(carom):
    """With the true baize, table mm are the ball's contact point within 3 mm (the plain
    homography of the centre, radius_mm above the baize, is several mm outward)."""
    m, clip = carom
    shot = track_frames(clip.frames[:6], m, clip.fps, PipelineOptions(corners_px=_true_corners(clip), insights=False))
    from molt_core.geometry import BaizeGeometry
    plain = BaizeGeometry(_true_corners(clip), shot.size_mm)
    worst_plain = 0.0
    for b in shot.balls:
        t = clip.truth.ball(b.id)
        assert np.linalg.norm(b.xy_mm[0] - t.xy_mm[0]) < 3.0, b.id
        worst_plain = max(worst_plain, float(np.linalg.norm(plain.px_to_mm(t.xy_px[:1])[0] - t.xy_mm[0])))
    assert worst_plain > 4.0       # the correction matters on this layout


def test_cue_ball_is_followed(carom, carom_shot):
    _, clip = carom
    m = evaluate_tracks(clip.truth, carom_shot)
    white = m["per_ball"]["white"]
    assert white["pred_id"] == "white" and white["moving"]
    assert white["matched_frames"] >= 0.95 * white["frames"]


def test_streaming_api_matches_track_frames(carom):
    m, clip = carom
    frames = clip.frames[:N_FRAMES]
    shot_a = track_frames(frames, m, clip.fps, PipelineOptions(seed=3))
    p = ShotPipeline(m, clip.fps, clip.frame_size, PipelineOptions(seed=3))
    still = still_image(frames[:5])
    state = p.prepare(still)
    assert len(state.balls) == 3 and state.baize_source == "found"
    p.start(still, 0, median=True)
    for i in range(1, N_FRAMES):
        p.feed(frames[i], i)
    shot_b = p.finish()
    for a, b in zip(shot_a.balls, shot_b.balls):
        assert a.id == b.id and np.array_equal(a.xy_px, b.xy_px) and np.array_equal(a.potted, b.potted)


def test_manual_corners_override_segmentation(carom):
    m, clip = carom
    truth = np.asarray(clip.truth.corners_px)
    shuffled = tuple(map(tuple, truth[[2, 0, 3, 1]].tolist()))    # any order is accepted
    shot = track_frames(clip.frames[:10], m, clip.fps, PipelineOptions(corners_px=shuffled))
    assert shot.extra["quality"]["baize_source"] == "manual"
    assert np.asarray(shot.corners_px) == pytest.approx(order_corners(truth), abs=1e-6)


def _distort_frames(frames, lens):
    """Render what a camera with this lens would have seen: each distorted pixel samples the
    ideal frame at its undistorted position."""
    h, w = frames[0].shape[:2]
    grid = np.stack(np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)), axis=-1).reshape(-1, 2)
    und = lens.undistort_points(grid).reshape(h, w, 2).astype(np.float32)
    return [cv2.remap(f, und[..., 0], und[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) for f in frames]


def test_lens_path_keeps_source_pixels(carom):
    m, clip = carom
    lens = LensModel(((525.0, 0.0, 320.0), (0.0, 525.0, 240.0), (0.0, 0.0, 1.0)), (-0.12, 0.03, 0.0, 0.0, 0.0), (640, 480))
    frames = _distort_frames(clip.frames[:6], lens)
    # Segmentation on the undistorted frame; positions come back in source (distorted) pixels.
    shot = track_frames(frames, m, clip.fps, PipelineOptions(lens=lens, insights=False))
    assert shot.extra["quality"]["lens"] is True and shot.extra["quality"]["mm_approximate"] is False
    for b in shot.balls:
        want_px = lens.distort_points(clip.truth.ball(b.id).xy_px[:1])[0]
        assert np.linalg.norm(b.xy_px[0] - want_px) < 1.5, b.id
    want_corners = lens.distort_points(order_corners(clip.truth.corners_px))
    assert np.abs(np.asarray(shot.corners_px) - want_corners).max() < 8.0
    # Manual corners are given in source pixels too; millimetres come from the undistorted geometry.
    shot = track_frames(frames, m, clip.fps, PipelineOptions(lens=lens, corners_px=_true_corners(clip, lens), insights=False))
    assert np.asarray(shot.corners_px) == pytest.approx(want_corners, abs=0.05)
    for b in shot.balls:
        assert np.linalg.norm(b.xy_mm[0] - clip.truth.ball(b.id).xy_mm[0]) < 3.0, b.id


def test_bad_input(carom):
    m, clip = carom
    from molt_core.baize import BaizeNotFound
    blank = [np.full((480, 640, 3), 90, np.uint8)] * 3
    with pytest.raises(BaizeNotFound):
        track_frames(blank, m, 20.0)
    with pytest.raises(ValueError, match="no frames"):
        track_frames([], m, 20.0)
    p = ShotPipeline(m, 20.0, (640, 480))
    with pytest.raises(RuntimeError, match="prepare"):
        p.start(clip.frames[0], 0)
    with pytest.raises(ValueError, match="320x240"):
        p.prepare(np.zeros((240, 320, 3), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        p.prepare(np.zeros((480, 640, 3), np.float32))
    with pytest.raises(ValueError, match="fps"):
        ShotPipeline(m, 0.0, (640, 480))
    with pytest.raises(ValueError, match="corners_px"):
        PipelineOptions(corners_px=((0, 0), (1, 1)))
    p.prepare(clip.frames[0])
    p.start(clip.frames[0], 0)
    with pytest.raises(ValueError, match="greater than the last"):
        p.feed(clip.frames[1], 0)
    bad = ShotPipeline(m, 20.0, (640, 480), PipelineOptions(tracker=(("no_such_field", 1),)))
    bad.prepare(clip.frames[0])
    with pytest.raises(ValueError, match="no_such_field"):
        bad.tracker_params()


def test_baize_hidden_on_the_first_frames_is_found_further_on(carom):
    """A camera still settling (black first frames): the baize and the balls are found on the
    first usable frame, and the track starts there, in source frame indices."""
    m, clip = carom
    frames = [np.zeros_like(clip.frames[0])] * 7 + list(clip.frames[7:40])
    shot = track_frames(frames, m, clip.fps, PipelineOptions(insights=False))
    starts = {int(b.frames[0]) for b in shot.balls}
    assert len(starts) == 1
    k = starts.pop()
    assert 7 <= k <= 12
    assert shot.n_frames == 40 - k and all(int(b.frames[-1]) == 39 for b in shot.balls)
    for b in shot.balls:
        assert np.linalg.norm(b.xy_px[0] - clip.truth.ball(b.id).xy_px[k]) < 1.0, b.id
    # Nowhere to be found: the error of the first attempt.
    from molt_core.baize import BaizeNotFound
    with pytest.raises(BaizeNotFound):
        track_frames([np.zeros_like(clip.frames[0])] * 60, m, clip.fps)


def _cut_in(seed, after_strike, tier="realistic"):
    """Carom seed ``seed`` (``tier``) cut in ``after_strike`` frames after the strike, 40 frames:
    (the truth over them, from frame 0, and the first 5 frames of it; the tracked shot)."""
    import dataclasses

    from molt_core.shot import BallTrack
    m = modality_preset("carom")
    clip = sim.simulate_shot(m, seed, tier=tier)
    k = int(clip.truth.extra["start_frame"]) + after_strike
    frames = clip.frames[k:k + 40]

    def truth(n):
        balls = [BallTrack(b.id, b.colour, b.radius_px, b.frames[sel] - k, b.xy_px[sel], b.xy_mm[sel], b.z_mm[sel],
                           b.potted[sel])
                 for b in clip.truth.balls for sel in [(b.frames >= k) & (b.frames < k + n)]]
        return dataclasses.replace(clip.truth, balls=balls, n_frames=n)
    return truth(len(frames)), truth(5), track_frames(frames, m, clip.fps, PipelineOptions(insights=False))


def _first(shot, n):
    import dataclasses
    return dataclasses.replace(shot, n_frames=n, balls=[dataclasses.replace(
        b, frames=b.frames[:n], xy_px=b.xy_px[:n], xy_mm=b.xy_mm[:n], z_mm=b.z_mm[:n], potted=b.potted[:n])
        for b in shot.balls])


@pytest.mark.parametrize("after_strike", [3, 7, 14])
def test_a_recording_cut_in_mid_shot_is_tracked_from_its_first_frame(after_strike):
    """A recording that starts after the strike (a broadcast cut in mid-shot): the cue ball rolls
    through the first frames, so their median loses it (carom then sees two balls of three).
    Detection falls back to the first frame, and every ball is followed from there."""
    truth, _, shot = _cut_in(0, after_strike)
    assert sorted(b.colour for b in shot.balls) == ["red", "white", "yellow"]
    moving = [b.id for b in truth.balls if np.linalg.norm(b.xy_px[1] - b.xy_px[0]) > 1.0]
    assert moving, "the cut must start with a ball rolling"
    r = evaluate_tracks(truth, shot)
    assert r["idf1"] == 1.0 and r["mota"] == 1.0 and r["motp_px"] < 0.5, r


@pytest.mark.parametrize("seed,after_strike", [(1, 6), (2, 6), (1, 30)])
def test_an_object_ball_rolling_at_the_cut_is_followed_from_its_first_frames(seed, after_strike):
    """Cut in after the white hit the red: the red rolls at the cut (4.5, 4.2 and 2.4 radii a
    frame). Told it rolls, the tracker sees it on every one of the first frames (taken for still
    it was lost there: MOTA 0.6 over the first 5 frames, 0.95 over the 40, 24-57 px off)."""
    truth, truth5, shot = _cut_in(seed, after_strike)
    assert np.linalg.norm(truth.ball("red").xy_px[1] - truth.ball("red").xy_px[0]) > 2.0 * truth.ball("red").radius_px
    r5 = evaluate_tracks(truth5, _first(shot, 5))
    assert r5["idf1"] == 1.0 and r5["mota"] == 1.0, r5
    r = evaluate_tracks(truth, shot)
    assert r["idf1"] == 1.0 and r["mota"] == 1.0 and r["motp_px"] < 0.5, r

def test_a_half_rate_recording_cut_in_mid_shot_finds_its_rolling_balls_on_the_next_picture():
    """The same cut from a camera at half the file's rate (tier halfrate) starting on a picture:
    the second frame shows the first picture again, so the speeds come from the third (two
    frames on), and the red rolling at the cut is still seen on every one of the first frames
    (MOTP 0.39 px over them)."""
    m = modality_preset("carom")
    clip = sim.simulate_shot(m, 1, tier="halfrate")
    start = int(clip.truth.extra["start_frame"])
    after = 12 + (start + 12) % 2        # a picture, not a repeat; the red rolls ~20 px a frame
    truth, truth5, shot = _cut_in(1, after, tier="halfrate")
    # frame 1 repeats the first picture, which the track starts on: it is not tracked either
    assert shot.extra["quality"]["repeated_frames"][:3] == [1, 3, 5]
    r5 = evaluate_tracks(truth5, _first(shot, 5))
    assert r5["idf1"] == 1.0 and r5["mota"] == 1.0 and r5["motp_px"] < 0.6, r5
    k = start + after
    pipe = ShotPipeline(m, clip.fps, clip.frame_size, PipelineOptions(insights=False))
    pipe.prepare(clip.frames[k], geom=pipe.find_geometry(clip.frames[k]))
    assert pipe.rolling(clip.frames[k + 1]) == {}      # the same picture again
    moving = pipe.rolling(clip.frames[k + 2], 2)
    t = clip.truth.ball("red")
    want = (t.xy_px[k + 2] - t.xy_px[k]) / 2.0
    assert "red" in moving and np.linalg.norm(np.asarray(moving["red"]) - want) < 0.5, (moving, want)
    with pytest.raises(ValueError, match="frames_apart=0"):
        pipe.rolling(clip.frames[k + 2], 0)


def test_the_balls_rolling_at_a_cut_and_their_speeds_are_told_apart_from_those_at_rest():
    """A cut in after the white hit the red: both roll (the red about 1.2 radii a frame, the
    white half a radius), the yellow rests. ``rolling`` finds the two and their velocities
    (px/frame) from the detections on the first and second frames; the yellow is left out."""
    m = modality_preset("carom")
    clip = sim.simulate_shot(m, 0, tier="realistic")
    k = int(clip.truth.extra["start_frame"]) + 20
    frames = clip.frames[k:k + 5]
    pipe = ShotPipeline(m, clip.fps, clip.frame_size, PipelineOptions(insights=False))
    pipe.prepare(frames[0], geom=pipe.find_geometry(still_image(frames)))
    moving = pipe.rolling(frames[1])
    assert sorted(moving) == ["red", "white"]
    for bid, v in moving.items():
        t = clip.truth.ball(bid)
        want = t.xy_px[k + 1] - t.xy_px[k]
        assert np.linalg.norm(np.asarray(v) - want) < 0.5, (bid, v, want)
    # nothing rolls from one frame to the same again
    assert pipe.rolling(frames[0]) == {}
    with pytest.raises(RuntimeError, match="prepare"):
        ShotPipeline(m, clip.fps, clip.frame_size).rolling(frames[1])


@pytest.fixture(scope="module")
def carom_realistic_streamed():
    """A realistic carom shot streamed through the pipeline from a still frame before the strike
    to well after the balls stop, as the daemon does."""
    m = modality_preset("carom")
    clip = sim.simulate_shot(m, 2, tier="realistic")
    p = ShotPipeline(m, clip.fps, clip.frame_size, PipelineOptions(insights=False))
    p.prepare(clip.frames[0])
    p.start(clip.frames[0], 0)
    motions = [None]
    for i in range(1, len(clip.frames)):
        p.feed(clip.frames[i], i)
        motions.append(p.ball_motion(3))
    return m, clip, p, motions


def test_the_tracked_motion_tells_when_a_shot_starts_and_ends(carom_realistic_streamed):
    _, clip, p, motions = carom_realistic_streamed
    start, end = int(clip.truth.extra["start_frame"]), int(clip.truth.extra["end_frame"])
    assert abs(p.motion_onset() - start) <= 2
    assert p.rolled_freely()
    rolling = [m for i, m in enumerate(motions) if start + 3 <= i < end - 10 and m is not None]
    after = [m for i, m in enumerate(motions) if i >= end + 3]
    assert min(rolling) > 0.04 and after and max(after) < 0.04      # ShotParams.ball_still_radii
    speed, xy, radius, lost = p.ball_motions(3)
    assert speed.shape == radius.shape == lost.shape == (3,) and xy.shape == (3, 2) and not lost.any()


def test_the_table_now_is_where_the_balls_stopped(carom_realistic_streamed):
    _, clip, p, _ = carom_realistic_streamed
    now = {b[0]: b for b in p.table_now().balls}
    for ball in clip.truth.balls:
        assert np.hypot(*(np.array(now[ball.id][2:4]) - ball.xy_px[-1])) < 1.5, ball.id


def test_finish_cuts_the_shot_to_its_frames(carom_realistic_streamed):
    _, clip, p, _ = carom_realistic_streamed
    start, end = int(clip.truth.extra["start_frame"]), int(clip.truth.extra["end_frame"])
    shot = p.finish(last_frame=end, first_frame=start - 1)
    assert shot.n_frames == end - start + 2
    for b in shot.balls:
        assert b.frames[0] == start - 1 and b.frames[-1] == end
    whole = p.finish()
    assert whole.n_frames == len(clip.frames)
    for a, b in zip(shot.balls, whole.balls):
        k = int(np.flatnonzero(b.frames == start - 1)[0])
        assert np.array_equal(a.xy_px, b.xy_px[k:k + len(a.frames)])


def test_no_ball_rolling_is_no_shot(carom):
    m, clip = carom
    p = ShotPipeline(m, clip.fps, clip.frame_size, PipelineOptions(insights=False))
    p.prepare(clip.frames[0])
    p.start(clip.frames[0], 0)
    for i in range(1, 6):                        # the still frames before the strike
        p.feed(clip.frames[0], i)
    assert not p.rolled_freely() and p.motion_onset() is None and p.ball_motion(3) == 0.0
