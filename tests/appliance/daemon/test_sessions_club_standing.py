"""The real daemon, from a file, on a club session with someone standing over the table for two
minutes of session time between two shots (molt_core.sim.club ``stand_over``: leaning in over
one ball after another, the cue feathering or an arm on the cloth, shifting from pose to pose):
no shot is stored for it, and the shots either side are stored within 3/10 frames with the right
balls. The render (about 2,800 frames) is most of this test's time: the file plays in seconds.
"""
import pytest

from molt_core.sim.club import ClubOptions
from tests.helpers.club_sessions import END_TOL, START_TOL, play, render, right_balls, truth_bounds

pytestmark = pytest.mark.slow


def test_someone_standing_over_the_table_for_two_minutes_stores_no_shot(tmp_path_factory):
    club = ClubOptions(stand_over=True, stand_over_s=120.0, lean_in=True, passer_by=False, in_view_at_start=False,
                       ball_in_hand=False, respot_by_hand=False)
    path, s = render(tmp_path_factory, "stand", "carom", 5, 2, club)
    stand = [x for x in s.disturbances if x["type"] == "stand_over"]
    assert len(stand) == 1 and stand[0]["t1_s"] - stand[0]["t0_s"] >= 120.0
    metas, recs, d = play(path, "carom")
    truth = truth_bounds(s)
    stored = [(m["start_frame"], m["end_frame"]) for m in metas]
    assert len(stored) == len(truth), f"stored {stored}, truth {truth}, someone over the table {stand[0]}"
    for (gs, ge), (ws, we) in zip(stored, truth):
        assert abs(gs - ws) <= START_TOL and abs(ge - we) <= END_TOL, (stored, truth)
    right_balls(recs[-1], s.shots[-1])
    assert d.loop.hand_moves == 0
