"""The real daemon, from a file, on club sessions rendered with the room's faults forced on
(molt_core.sim.club CLUB_FAULTS): the lights switched off and on, one lamp switched off for good,
the camera knocked, someone standing over the table for two minutes, and a shot longer than the
store's limit. None of them stores a shot; the table state is found again, so the next real shot
is stored with the right balls; a shot over the limit is stored cut at it and says so. (Someone
standing over the table for minutes: test_sessions_club_standing.py, a file of its own so that
its long render runs beside these.)
"""
import pytest

from molt_core.sim.club import ClubOptions
from tests.helpers.club_sessions import END_TOL, START_TOL, play, render, right_balls, truth_bounds

pytestmark = pytest.mark.slow

@pytest.fixture(scope="module")
def room(tmp_path_factory):
    # shot 0; the lights off and on, the camera knocked; shot 1; one lamp off for good; shot 2
    club = ClubOptions(lights=True, bump=True, lamp_off=True, lean_in=True, passer_by=False)
    path, s = render(tmp_path_factory, "room", "snooker", 7, 3, club)
    return path, s


def test_lights_a_lamp_and_a_bumped_camera_store_no_shot_and_the_table_is_found_again(room):
    path, s = room
    kinds = [d["type"] for d in s.disturbances]
    assert {"lights", "lamp_off", "bump"} <= set(kinds)   # the render did what was asked
    metas, recs, d = play(path, "snooker")
    truth = truth_bounds(s)
    stored = [(m["start_frame"], m["end_frame"]) for m in metas]
    assert len(stored) == len(truth), f"stored {stored}, truth {truth}, disturbances {kinds}"
    for (gs, ge), (ws, we) in zip(stored, truth):
        assert abs(gs - ws) <= START_TOL and abs(ge - we) <= END_TOL, (stored, truth)
    for rec, t in zip(recs, s.shots):
        right_balls(rec, t)
    assert d.loop.hand_moves == 0


def test_a_shot_over_the_limit_is_stored_cut_there_and_says_so(room):
    path, s = room
    limit_s = 2.0
    metas, recs, d = play(path, "snooker", max_shot_s=limit_s)
    truth = truth_bounds(s)
    assert all(we - ws > limit_s * 20 + 10 for ws, we in truth)   # every shot is longer than the limit
    # one stored shot a shot: what rolls on after the cut is followed to where the balls stop
    # (the next table state), never stored as a shot of its own
    assert len(metas) == len(truth), [(m["start_frame"], m["end_frame"]) for m in metas]
    for m, rec, (ws, we) in zip(metas, recs, truth):
        assert abs(m["start_frame"] - ws) <= START_TOL
        assert rec["end_reason"] == "max_duration" and rec["quality"]["complete"] is False
        assert rec["cut"]["limit_s"] == limit_s and rec["cut"]["at_frame"] == rec["end_frame"]
        assert abs((rec["end_frame"] - rec["start_frame"]) / 20.0 - limit_s) <= 0.15
        assert max(p["frame"] for b in rec["balls"] for p in b["track"]) <= rec["end_frame"]
        assert m["end_reason"] == "max_duration" and m["cut_at_s"] == limit_s   # the listing says so
    for rec, t in zip(recs, s.shots):
        right_balls(rec, t)
    # (a hand putting a potted colour back, or a ball crawling on after the end, may be taken as
    # a hand move: stored as nothing)
