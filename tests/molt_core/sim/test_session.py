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


CUSHION_LINE = {"top": (1, 0.0), "bottom": (1, 1.0), "left": (0, 0.0), "right": (0, 1.0)}


@pytest.fixture(scope="module")
def clean_blackball_break():
    return simulate_shot("blackball", 21, tier="clean", frame_size=(320, 240), layout="rack")


def test_events_are_consistent_with_the_tracks(clean_blackball_break):
    tr = clean_blackball_break.truth
    fps = tr.fps
    m = modality_preset("blackball")
    L, W = tr.size_mm
    speed = tr.extra["sim"]["ball_speed_mps"]
    events = tr.extra["events"]
    kinds = [e["type"] for e in events]
    assert kinds[0] == "strike" and "collision" in kinds and "cushion" in kinds and "rest" in kinds
    assert [e["t_s"] for e in events] == sorted(e["t_s"] for e in events)
    for e in events:
        assert e["frame"] == int(round(e["t_s"] * fps))
        f = e["frame"]
        lag = abs(f / fps - e["t_s"])

        def vmax(bid):
            return 1000.0 * max(speed[bid][max(f - 1, 0): f + 2])
        if e["type"] == "collision":
            a, b = (tr.ball(x) for x in e["balls"])
            d = np.hypot(*(a.xy_mm[f] - b.xy_mm[f]))
            assert abs(d - 2 * 28.5) <= (vmax(a.id) + vmax(b.id)) * lag + 1.0
        elif e["type"] == "cushion":
            b = tr.ball(e["balls"][0])
            axis, side = CUSHION_LINE[e["cushion"]]
            line = side * (L if axis == 0 else W)
            assert abs(abs(b.xy_mm[f, axis] - line) - 28.5) <= vmax(b.id) * lag + 1.0
        elif e["type"] == "rest":
            b = tr.ball(e["balls"][0])
            later = [x for x in events if x["t_s"] > e["t_s"] and b.id in x["balls"]]
            until = later[0]["frame"] if later else len(b.frames)
            seg = b.xy_mm[f + 1: until]
            assert len(seg) == 0 or np.abs(seg - seg[0]).max() == 0.0
            if until > f + 1 and f + 1 < len(b.frames):
                assert np.hypot(*(b.xy_mm[f + 1] - (e["x_mm"], e["y_mm"]))) < 0.5
        elif e["type"] == "pot":
            b = tr.ball(e["balls"][0])
            assert b.potted_frame() in (f, f + 1)
            assert 0 <= e["pocket"] < len(m.table.pockets())
    white = tr.ball("white")
    s = tr.extra["start_frame"]
    assert np.all(white.xy_mm[s - 1] == white.xy_mm[0]) and np.any(white.xy_mm[s] != white.xy_mm[0])
    assert tr.extra["sim"]["distance_mm"]["white"] > 100.0


@pytest.fixture(scope="module")
def clean_session():
    return simulate_session("snooker", 2, shots=3, tier="clean", frame_size=(320, 240))


def test_session_shots_follow_on_and_disturbances_are_marked(clean_session):
    ses = clean_session
    assert len(ses.shots) == 3
    bounds = [(s.extra["start_frame"], s.extra["end_frame"]) for s in ses.shots]
    for (s0, e0), (s1, e1) in zip(bounds, bounds[1:]):
        assert e0 < s1
        gap_s = (s1 - e0) / ses.fps
        assert 3.0 <= gap_s
    for prev, nxt in zip(ses.shots, ses.shots[1:]):
        placed = {p["ball"] for p in nxt.extra["sim"]["placed"]}
        for b in nxt.balls:
            if b.id in placed:
                continue
            pb = prev.ball(b.id)
            assert np.allclose(pb.xy_mm[-1], b.xy_mm[0]), f"{b.id} did not start where it stopped"
        potted_before = {b.id for b in prev.balls if b.potted[-1]}
        assert not (potted_before - placed) & {b.id for b in nxt.balls}
    kinds = [d["type"] for d in ses.disturbances]
    assert "lights" in kinds and "arm" in kinds
    for d in ses.disturbances:
        if d["type"] in ("lights", "arm"):
            for s0, e0 in bounds:
                assert d["frame_end"] < s0 or d["frame_start"] > e0, "a disturbance overlaps a shot"


def test_lights_switch_is_a_whole_frame_brightness_step(clean_session):
    ses = clean_session
    d = [x for x in ses.disturbances if x["type"] == "lights"][0]
    inside = np.mean([ses.frames[i].mean() for i in range(d["frame_start"] + 1, d["frame_end"] - 1)])
    before = np.mean([ses.frames[i].mean() for i in range(d["frame_start"] - 6, d["frame_start"] - 1)])
    assert inside / before == pytest.approx(d["gain"], rel=0.06)


def test_idle_arm_moves_no_ball_but_changes_the_picture(clean_session):
    ses = clean_session
    d = [x for x in ses.disturbances if x["type"] == "arm"][0]
    mid = (d["frame_start"] + d["frame_end"]) // 2
    before = ses.frames[d["frame_start"] - 2].astype(int)
    during = ses.frames[mid].astype(int)
    assert (np.abs(during - before).max(axis=2) > 40).sum() > 200
    after = ses.frames[d["frame_end"] + 2].astype(int)
    assert np.abs(after - before).max() <= 2


def test_session_truths_never_cross_a_ball_being_put_back():
    # find a session where a ball is put back on the table between shots
    for seed in range(12):
        ses = simulate_session("blackball", seed, shots=3, tier="clean", frame_size=(96, 72), fps=10.0)
        placed = [d for d in ses.disturbances if d["type"] == "ball_placed"]
        if placed:
            break
    assert placed, "no ball put back in 12 sessions"
    for tr in ses.shots:
        for b in tr.balls:
            pf = b.potted_frame()
            if pf is not None:
                assert np.all(b.potted[np.searchsorted(b.frames, pf):]), f"{b.id} un-potted inside one shot's truth"


def test_session_truths_run_past_the_stop(clean_session):
    for tr in clean_session.shots:
        assert tr.balls[0].frames[-1] >= tr.extra["end_frame"] + 5
        assert tr.balls[0].frames[0] <= tr.extra["start_frame"] - 5


def test_rendering_reports_its_progress_frame_by_frame():
    seen = []
    clip = simulate_shot("carom", 4, tier="clean", frame_size=(160, 120), progress=lambda d, n: seen.append((d, n)))
    n = len(clip.frames)
    assert seen == [(k, n) for k in range(1, n + 1)]
    seen.clear()
    ses = simulate_session("carom", 1, shots=1, tier="clean", frame_size=(160, 120),
                           progress=lambda d, n: seen.append((d, n)))
    assert [d for d, _ in seen] == list(range(1, len(ses.frames) + 1)) and {n for _, n in seen} == {len(ses.frames)}
