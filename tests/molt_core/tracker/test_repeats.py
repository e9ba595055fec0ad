"""Repeated frames (molt_core.repeats): telling a repeated picture from a new one, filling its
track in, and the pipeline on a render whose camera took half the frames its file carries."""
import numpy as np
import pytest

from molt_core.repeats import REPEAT_MEAN_GREY, fill_repeats, frame_repeats, picture_sample

sim = pytest.importorskip("molt_core.sim")

from molt_core.metrics import evaluate_tracks  # noqa: E402
from molt_core.pipeline import PipelineOptions, track_frames  # noqa: E402
from molt_core.table import modality_preset  # noqa: E402


def _cloth(seed, noise=1.5, size=(160, 120)):
    rng = np.random.default_rng(seed)
    base = np.full((size[1], size[0], 3), (40, 120, 30), np.float64)
    return np.clip(base + rng.normal(0.0, noise, base.shape), 0, 255).astype(np.uint8)


def _ball(img, x, y, r=6.0):
    out = img.copy()
    yy, xx = np.mgrid[:img.shape[0], :img.shape[1]]
    out[(xx - x) ** 2 + (yy - y) ** 2 <= r * r] = (230, 230, 230)
    return out


def test_a_decoded_repeat_is_a_repeat_and_new_noise_is_not():
    a = _cloth(0)
    # a decoder's repeat: a handful of pixels off by a grey level or two
    b = a.copy()
    b[::37, ::41] = np.clip(b[::37, ::41].astype(int) + 2, 0, 255).astype(np.uint8)
    assert frame_repeats(b, a)
    assert frame_repeats(a, a)
    # the same still table taken again: its noise is new
    assert not frame_repeats(_cloth(1), a)


def test_a_ball_moving_a_pixel_is_not_a_repeat():
    """On a noise-free 640 x 480 table the mean difference of a one-pixel step is far under the
    mean threshold: the block test catches it."""
    a = _ball(_cloth(0, noise=0.0, size=(640, 480)), 50.0, 60.0)
    b = _ball(_cloth(0, noise=0.0, size=(640, 480)), 51.0, 60.0)
    assert float(np.abs(a.astype(int) - b.astype(int)).mean()) < REPEAT_MEAN_GREY
    assert not frame_repeats(b, a)
    # the pipeline's half of the rows sees it too, and a repeat still repeats there
    assert not frame_repeats(b[::2], picture_sample(a), row_step=2)
    assert frame_repeats(picture_sample(a), picture_sample(a.copy()), row_step=2)


def test_frame_repeats_rejects_mismatched_frames():
    with pytest.raises(ValueError, match="one size"):
        frame_repeats(_cloth(0), _cloth(0)[:60])
    with pytest.raises(ValueError, match="uint8"):
        frame_repeats(_cloth(0).astype(np.float32), _cloth(0).astype(np.float32))
    with pytest.raises(ValueError, match="row_step=0"):
        frame_repeats(_cloth(0), _cloth(0), row_step=0)


def _flat(n):
    return np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)


def test_fill_of_a_steady_roll_is_the_straight_line():
    frames = np.array([0, 2, 4, 6])
    xy = np.column_stack([3.0 * frames, 10.0 - frames])
    z, p, u = _flat(4)
    f, out, _, _, _ = fill_repeats(frames, xy, z, p, u, [1, 3, 5])
    assert f.tolist() == [0, 1, 2, 3, 4, 5, 6]
    np.testing.assert_allclose(out, np.column_stack([3.0 * f, 10.0 - f]), atol=1e-12)


def test_fill_sets_a_ball_off_when_its_later_speed_says():
    """At rest until a collision between pictures 2 and 4, then 5.5 px a frame: at picture 4 it
    has gone 7 px, so it set off at 2.727 and at the repeat 3 it has gone 1.5 px, not half of 7."""
    frames = np.array([0, 2, 4, 6])
    xy = np.array([[0.0, 0.0], [0.0, 0.0], [7.0, 0.0], [18.0, 0.0]])
    z, p, u = _flat(4)
    _, out, _, _, _ = fill_repeats(frames, xy, z, p, u, [1, 3, 5])
    np.testing.assert_allclose(out[[1, 3, 5], 0], [0.0, 1.5, 12.5], atol=1e-9)


def test_fill_stops_a_ball_when_its_earlier_speed_says():
    """The mirror: 5 px a frame into a dead stop between pictures 2 and 4 (stopped at 3.2)."""
    frames = np.array([0, 2, 4, 6])
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [16.0, 0.0], [16.0, 0.0]])
    z, p, u = _flat(4)
    _, out, _, _, _ = fill_repeats(frames, xy, z, p, u, [3])
    np.testing.assert_allclose(out[2, 0], 15.0, atol=1e-9)


def test_fill_holds_after_the_last_picture_and_copies_the_flags_before():
    frames = np.array([0, 2])
    xy = np.array([[0.0, 0.0], [4.0, 0.0]])
    z = np.array([0.0, -5.0])
    potted = np.array([False, True])
    unc = np.array([True, False])
    f, out, oz, op, ou = fill_repeats(frames, xy, z, potted, unc, [1, 3, 4])
    assert f.tolist() == [0, 1, 2, 3, 4]
    np.testing.assert_allclose(out[:, 0], [0.0, 2.0, 4.0, 4.0, 4.0])
    np.testing.assert_allclose(oz, [0.0, -2.5, -5.0, -5.0, -5.0])
    assert op.tolist() == [False, False, True, True, True]
    assert ou.tolist() == [True, True, False, False, False]


def test_fill_rejects_repeats_it_cannot_place():
    z, p, u = _flat(2)
    with pytest.raises(ValueError, match="not after the first tracked frame"):
        fill_repeats(np.array([3, 5]), np.zeros((2, 2)), z, p, u, [2])
    with pytest.raises(ValueError, match="distinct and not tracked"):
        fill_repeats(np.array([3, 5]), np.zeros((2, 2)), z, p, u, [5])


def test_the_halfrate_tier_shows_every_picture_twice():
    """``molt simulate --tier halfrate``: the realistic camera at half the file's rate, the
    truth at every frame's own time."""
    m = modality_preset("carom")
    half = sim.simulate_shot(m, 1, tier="halfrate")
    full = sim.simulate_shot(m, 1, tier="realistic")
    assert len(half.frames) == len(full.frames)
    for i in range(0, 40, 2):
        assert np.array_equal(half.frames[i], full.frames[i])
        assert np.array_equal(half.frames[i + 1], half.frames[i])
    for a, b in zip(half.truth.balls, full.truth.balls):
        np.testing.assert_array_equal(a.xy_px, b.xy_px)


def test_a_half_rate_camera_in_a_full_rate_file_is_tracked_at_its_frame_times():
    """Halfrate carom (seed 1: realistic, every picture shown twice). Tracking each copy as a
    new instant scored IDF1 0.89, MOTA 0.79, MOTP 0.88 px, Jaccard 0.77; skipping the copies
    and filling them in between the pictures: 0.999, 0.997, 0.20 px, 0.946."""
    m = modality_preset("carom")
    clip = sim.simulate_shot(m, 1, tier="halfrate")
    frames = clip.frames
    shot = track_frames(frames, m, clip.fps, PipelineOptions(insights=False))
    # frame 1 is tracked whatever it shows: the tracker learns there whether the source is noisy
    assert shot.extra["quality"]["repeated_frames"] == list(range(3, len(frames), 2))
    for b in shot.balls:
        assert b.frames.tolist() == list(range(len(frames)))
    r = evaluate_tracks(clip.truth, shot)
    assert r["idf1"] >= 0.99 and r["mota"] >= 0.99 and r["motp_px"] <= 0.3 and r["jaccard"] >= 0.92, r


def test_noise_free_and_paper_faithful_tracking_see_no_repeats():
    """A clean render's still table repeats exactly, but that is a still table, not a repeat:
    nothing is skipped. The paper-faithful tracker tracks every frame as written."""
    m = modality_preset("carom")
    clip = sim.simulate_shot(m, 1, tier="clean")
    shot = track_frames(clip.frames[:40], m, clip.fps, PipelineOptions(insights=False))
    assert shot.extra["quality"]["repeated_frames"] == []
    noisy = sim.simulate_shot(m, 1, tier="halfrate")
    paper = track_frames(noisy.frames[:40], m, noisy.fps, PipelineOptions(paper_faithful=True, insights=False))
    assert paper.extra["quality"]["repeated_frames"] == []


def test_a_strike_across_a_repeated_frame_is_found():
    """Halfrate snooker seed 3: the white struck between two pictures is two frames' travel
    further on at the next picture; the strike search reaches that far (it reached one frame's:
    the white was missed, and red_6 after it: IDF1 0.963, MOTA 0.924, Jaccard 0.48; now 0.993,
    0.986, 0.68)."""
    m = modality_preset("snooker")
    clip = sim.simulate_shot(m, 3, tier="halfrate")
    shot = track_frames(clip.frames, m, clip.fps, PipelineOptions(insights=False))
    r = evaluate_tracks(clip.truth, shot)
    assert r["idf1"] >= 0.985 and r["mota"] >= 0.975, r
