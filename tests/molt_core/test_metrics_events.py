"""The events scorer: true contacts merged as the truth's README says, matches by class, balls
(under the identity map) and frame within the tolerance, one-to-one."""
import pytest

from molt_core.metrics_events import score_events, true_events

IDENTITY = {"0": "white", "1": "red_1", "2": "red_2", "3": None}


def _c(frame, kind, *agents):
    return {"frame": frame, "t_s": frame / 20.0, "type": kind, "agents": list(agents)}


def test_contacts_of_one_kind_and_balls_within_two_frames_are_one_event():
    log = [_c(10, "ball_ball", 0, 1), _c(10, "ball_ball", 1, 0), _c(12, "ball_ball", 0, 1), _c(15, "ball_ball", 0, 1),
           _c(11, "ball_linear_cushion", 1, "15"), _c(12, "ball_circular_cushion", 1, "17t"),
           _c(11, "ball_ball", 1, 2), _c(40, "ball_pocket", 2, "lb"), _c(3, "stick_ball", "cue", 0)]
    ev = true_events(log)
    got = sorted((e["class"], e["frame"], tuple(e["balls"]), e["contacts"]) for e in ev)
    # 10, 10 and 12 chain into one collision; 15 is 3 frames after 12: a second one
    assert got == [("collision", 10, ("0", "1"), 3), ("collision", 11, ("1", "2"), 1),
                   ("collision", 15, ("0", "1"), 1), ("cushion", 11, ("1",), 2), ("pot", 40, ("2",), 1)]


def test_matches_need_class_mapped_balls_and_frames_within_tolerance():
    log = [_c(10, "ball_ball", 0, 1), _c(20, "ball_linear_cushion", 1, "3"), _c(30, "ball_pocket", 2, "lb"),
           _c(50, "ball_ball", 0, 3)]
    pred = [{"type": "strike", "frame": 5, "balls": ["white"]},
            {"type": "collision", "frame": 12, "balls": ["red_1", "white"]},      # 2 frames late: matched
            {"type": "cushion", "frame": 23, "balls": ["red_1"]},                 # 3 frames late: not
            {"type": "cushion", "frame": 30, "balls": ["red_2"]},                 # wrong class for the pot
            {"type": "pot", "frame": 31, "balls": ["red_2"], "uncertain": True},  # matched, uncertain
            {"type": "rest", "frame": 60, "balls": ["white"]}]
    s = score_events(log, pred, IDENTITY)
    assert (s["true"], s["predicted"], s["matched"]) == (4, 4, 2)
    assert s["precision"] == pytest.approx(0.5) and s["recall"] == pytest.approx(0.5)
    assert sorted(s["offsets"]) == [1, 2]
    assert s["uncertain_predicted"] == 1 and s["uncertain_matched"] == 1
    assert s["by_class"]["cushion"] == {"true": 1, "predicted": 2, "matched": 0}
    # ball 3 was never tracked: its collision cannot be matched by any prediction
    assert {tuple(m["balls"]) for m in s["missed"]} == {("1",), ("0", "3")}
    wider = score_events(log, pred, IDENTITY, tol_frames=3)
    assert wider["matched"] == 3


def test_one_prediction_matches_one_true_event_nearest_first():
    log = [_c(10, "ball_ball", 0, 1), _c(14, "ball_ball", 0, 1)]
    pred = [{"type": "collision", "frame": 13, "balls": ["white", "red_1"]}]
    s = score_events(log, pred, IDENTITY, tol_frames=4)
    assert s["matched"] == 1 and s["offsets"] == [-1]
    assert s["recall"] == pytest.approx(0.5) and s["precision"] == pytest.approx(1.0)


def test_frame_window_and_empty_sides():
    log = [_c(10, "ball_ball", 0, 1), _c(80, "ball_ball", 0, 1)]
    pred = [{"type": "collision", "frame": 80, "balls": ["white", "red_1"]}]
    s = score_events(log, pred, IDENTITY, frames=(50, 100))
    assert (s["true"], s["predicted"], s["matched"]) == (1, 1, 1)
    none = score_events([], [], IDENTITY)
    assert none["precision"] is None and none["recall"] is None


def test_bad_input_is_named():
    with pytest.raises(ValueError, match=r"events\[0\].*agents"):
        true_events([{"frame": 3, "type": "ball_ball", "agents": [1]}])
    with pytest.raises(ValueError, match="tol_frames"):
        score_events([], [], {}, tol_frames=-1)


def test_predicted_events_are_counted_as_the_true_ones_are():
    """A ball into a corner: the truth logs one cushion event (two contacts a frame apart, merged),
    molt a cushion on each line. Counted the same way, the two predictions are one event, matched,
    and uncertain when either is; one 3 frames later is another."""
    log = [_c(20, "ball_linear_cushion", 1, "3"), _c(21, "ball_linear_cushion", 1, "9")]
    pred = [{"type": "cushion", "frame": 21, "balls": ["red_1"], "cushion": "top"},
            {"type": "cushion", "frame": 20, "balls": ["red_1"], "cushion": "right", "uncertain": True}]
    s = score_events(log, pred, IDENTITY)
    assert (s["true"], s["predicted"], s["matched"]) == (1, 1, 1)
    assert s["offsets"] == [0] and s["uncertain_predicted"] == 1
    later = score_events(log, pred + [{"type": "cushion", "frame": 24, "balls": ["red_1"]}], IDENTITY)
    assert (later["true"], later["predicted"], later["matched"]) == (1, 2, 1)
