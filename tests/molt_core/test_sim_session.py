"""simulate_shot / simulate_session: truth shape and consistency, determinism, argument checks."""
import numpy as np
import pytest

from molt_core.shot import shot_from_dict, shot_to_dict
from molt_core.sim import simulate_session, simulate_shot
from molt_core.table import modality_preset


@pytest.fixture(scope="module")
def clean_carom():
    return simulate_shot("carom", 5, tier="clean")


def test_truth_covers_every_ball_every_frame(clean_carom):
    clip = clean_carom
    tr = clip.truth
    assert tr.n_frames == len(clip.frames)
    assert tr.frame_size == (640, 480)
    assert {b.id for b in tr.balls} == {"white", "yellow", "red"}
    for b in tr.balls:
        assert np.array_equal(b.frames, np.arange(len(clip.frames)))
        assert np.all(np.isfinite(b.xy_px)) and np.all(np.isfinite(b.xy_mm))
    for f in clip.frames:
        assert f.shape == (480, 640, 3) and f.dtype == np.uint8
    ex = tr.extra
    assert 0 < ex["start_frame"] < ex["end_frame"] < len(clip.frames)
    # about a second of still table either side
    assert ex["start_frame"] >= 18 and len(clip.frames) - ex["end_frame"] >= 18


def test_start_and_end_frames_match_motion(clean_carom):
    tr = clean_carom.truth
    s, e = tr.extra["start_frame"], tr.extra["end_frame"]
    xy = np.stack([b.xy_mm for b in tr.balls], axis=1)          # (T, n, 2)
    step = np.hypot(*(np.diff(xy, axis=0)).transpose(2, 0, 1)).max(axis=1)  # move into frame t+1
    assert np.all(step[: s - 1] == 0.0), "a ball moved before start_frame"
    assert step[s - 1] > 0.0, "nothing moved at start_frame"
    assert np.all(step[e:] == 0.0), "a ball still moved at or after end_frame"
    assert step[e - 2] > 0.0 or step[e - 1] > 0.0


def test_round_trip_through_shot_dict(clean_carom):
    d = shot_to_dict(clean_carom.truth)
    back = shot_from_dict(d)
    assert back.extra["start_frame"] == clean_carom.truth.extra["start_frame"]
    assert [e["type"] for e in back.extra["events"]][0] == "strike"


def test_deterministic_for_a_seed():
    a = simulate_shot("carom", 11, tier="clean", frame_size=(320, 240))
    b = simulate_shot("carom", 11, tier="clean", frame_size=(320, 240))
    assert len(a.frames) == len(b.frames)
    assert all(np.array_equal(x, y) for x, y in zip(a.frames, b.frames))
    assert a.truth.extra["events"] == b.truth.extra["events"]
    c = simulate_shot("carom", 12, tier="clean", frame_size=(320, 240))
    assert c.truth.extra["events"] != a.truth.extra["events"]


@pytest.mark.parametrize("kwargs, word", [
    (dict(modality="pool"), "modality"),
    (dict(tier="ultra"), "tier"),
    (dict(fps=1.0), "fps"),
    (dict(frame_size=(10, 10)), "frame_size"),
    (dict(seed=-1), "seed"),
])
def test_bad_arguments_are_named(kwargs, word):
    args = dict(modality="carom", seed=1, tier="clean")
    args.update(kwargs)
    with pytest.raises(ValueError, match=word):
        simulate_shot(args.pop("modality"), args.pop("seed"), **args)
