"""The safety net's matching (molt_core.tracker.net) and the events it leaves marked (pipeline)."""
import numpy as np

from molt_core.pipeline import mark_uncertain_events
from molt_core.tracker.net import EXPLAIN, colour_ok, match_lost

R = 7.0


def _det(colour, x, y, votes=None):
    return (colour, float(x), float(y), tuple(votes) if votes else ((colour, 0.9),))


def test_colour_ok_takes_the_winner_or_a_strong_second_vote():
    d = _det("red", 0, 0, [("red", 0.8), ("pink", 0.5), ("brown", 0.1)])
    assert colour_ok(d, "red") and colour_ok(d, "pink") and not colour_ok(d, "brown") and not colour_ok(d, "black")


def test_lost_balls_go_to_unexplained_detections_of_their_colour_nearest_first():
    colours = ["white", "red", "red", "yellow"]
    last = np.array([[100.0, 100.0], [200.0, 100.0], [300.0, 100.0], [400.0, 100.0]])
    lost = np.array([False, True, True, True])
    seen_xy = np.array([[150.0, 150.0], [0, 0], [0, 0], [0, 0]])
    seen = np.array([True, False, False, False])
    radii = np.full(4, R)
    dets = [_det("white", 151, 150),                  # the white, seen: explained
            _det("red", 151 + EXPLAIN * R - 1, 150),  # beside the white: explained too
            _det("red", 310, 140),                    # nearer red 2's last sighting
            _det("red", 210, 160),                    # nearer red 1's
            _det("green", 400, 100)]                  # no lost green; not the yellow's colour
    usable = np.ones(len(dets), bool)
    pairs = sorted(match_lost(colours, last, lost, seen_xy, seen, radii, dets, usable))
    assert pairs == [(1, 3), (2, 2)]
    # a detection on a cloth marking (not usable) is nobody's
    usable[3] = False
    assert match_lost(colours, last, lost, seen_xy, seen, radii, dets, usable) == [(2, 2)]
    assert match_lost(colours, last, np.zeros(4, bool), seen_xy, seen, radii, dets, usable) == []
    assert match_lost(colours, last, lost, seen_xy, seen, radii, [], np.zeros(0, bool)) == []


def test_one_detection_serves_one_lost_ball():
    colours = ["red", "red"]
    last = np.array([[100.0, 100.0], [130.0, 100.0]])
    pairs = match_lost(colours, last, np.array([True, True]), np.zeros((2, 2)), np.array([False, False]), np.full(2, R),
                       [_det("red", 146, 104)], np.ones(1, bool))
    assert pairs == [(1, 0)]
    # where a lost ball was last seen, a detection is that ball resting there: nothing to place
    assert match_lost(["red"], last[1:], np.array([True]), np.zeros((1, 2)), np.array([False]), np.full(1, R),
                      [_det("red", 128, 104)], np.ones(1, bool)) == []


def test_events_near_an_unseen_frame_of_their_balls_are_marked():
    events = [{"type": "collision", "frame": 10, "balls": ["white", "red_1"]},
              {"type": "cushion", "frame": 20, "balls": ["white"]},
              {"type": "pot", "frame": 30, "balls": ["red_1"]},
              {"type": "strike", "frame": 2, "balls": ["white"]}]
    mark_uncertain_events(events, {"red_1": [12, 13, 40], "white": [], "yellow": [20]})
    assert [e["uncertain"] for e in events] == [True, False, False, False]
    mark_uncertain_events(events, {"red_1": [33]})
    assert [e["uncertain"] for e in events] == [False, False, False, False]
    mark_uncertain_events(events, {"red_1": [32]})
    assert events[2]["uncertain"] is True


def test_a_ball_taken_for_potted_may_be_placed_where_it_was_last_seen():
    last = np.array([[100.0, 100.0]])
    args = (["white"], last, np.array([True]), np.zeros((1, 2)), np.array([False]), np.full(1, R),
            [_det("white", 104, 101)], np.ones(1, bool))
    assert match_lost(*args) == []
    assert match_lost(*args, anywhere=np.array([True])) == [(0, 0)]


def test_a_ball_potted_lately_may_come_back_whatever_its_colour():
    from types import SimpleNamespace

    from molt_core.tracker import layout as ml
    from molt_core.tracker.net import UNPOT_FRAMES, potted_recent, potted_unique
    colours = ["white", "red", "red", "black"]
    bi = np.zeros((4, ml.NI), np.int64)
    bi[:, ml.I_STATE] = (ml.POTTED, ml.POTTED, ml.ON_TABLE, ml.SINKING)

    def rows(potted):
        r = np.zeros((4, 6))
        r[:, 3] = potted
        return r
    lately = [rows([0, 0, 0, 0])] + [rows([1, 1, 0, 1])] * 5
    core = SimpleNamespace(ball_i=bi, colours=colours, _outs=lately)
    assert potted_unique(core).tolist() == [True, False, False, True]   # a red is one of several
    assert potted_recent(core).tolist() == [True, True, False, True]    # ... and may come back too
    core._outs = [rows([0, 0, 0, 0])] + [rows([1, 1, 0, 1])] * UNPOT_FRAMES
    assert potted_unique(core).tolist() == [False, False, False, False]  # potted too long ago
    assert potted_recent(core).tolist() == [False, False, False, False]


def test_a_potted_ball_comes_back_on_two_sightings_and_a_shared_colour_only_near_its_pot():
    """Blackball hard shot02: a yellow bouncing off the cushion in front of a middle pocket was taken
    for potted and lost for 100 frames; a red seen far from where it was potted may be an arm."""
    from molt_core.tracker.net import UNPOT_NEAR, UNPOT_REACH, take_back
    back = np.array([True, True, False])       # the white and a red potted lately; a red lost
    unique = np.array([True, False, False])
    last = np.array([[100.0, 100.0], [300.0, 100.0], [500.0, 100.0]])
    radii = np.full(3, R)
    near = 300.0 + 0.5 * UNPOT_NEAR * R
    dxy = np.array([[400.0, 300.0], [near, 100.0], [520.0, 100.0], [300.0 + 2.0 * UNPOT_NEAR * R, 100.0]])
    pairs = [(0, 0), (1, 1), (2, 2)]
    kept, pending = take_back(pairs, back, unique, dxy, last, radii, {})
    assert kept == [(2, 2)] and sorted(pending) == [0, 1]    # the lost red is placed; the potted wait
    moved = dxy + [[0.5 * UNPOT_REACH * R, 0.0], [0.5 * UNPOT_REACH * R, 0.0], [0.0, 0.0], [0.0, 0.0]]
    kept, _ = take_back(pairs, back, unique, moved, last, radii, pending)
    assert kept == [(0, 0), (1, 1), (2, 2)]                  # seen again near the first sighting
    far = dxy + [[2.0 * UNPOT_REACH * R, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]
    assert take_back(pairs, back, unique, far, last, radii, pending)[0] == [(1, 1), (2, 2)]
    # the red first seen far from its pot never starts pending; the white does, anywhere
    kept, pending = take_back([(0, 0), (1, 3)], back, unique, dxy, last, radii, {})
    assert kept == [] and sorted(pending) == [0]
