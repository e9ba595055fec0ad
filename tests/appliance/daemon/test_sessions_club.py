"""The real daemon on club sessions rendered for it (molt_core.sim club style), from a file:
every shot stored once (start within 3 frames, end within 10), and a ball moved by hand (the
cue ball in hand, a colour re-spotted) stored as nothing. The sessions force what clubs do and
the calm sessions never did (see SESSIONS).
"""
import tempfile
from pathlib import Path

import pytest

from appliance.bench.system import write_session_video
from appliance.config import parse_config
from appliance.daemon import Daemon
from appliance.daemon.sdnotify import Notifier
from appliance.store import ShotStore
from molt_core.sim import simulate_session
from molt_core.sim.club import ClubOptions

pytestmark = pytest.mark.slow

START_TOL, END_TOL = 3, 10


SESSIONS = {
    # someone at the table from the first frame, the next player leaning in soon after the stop, a
    # strike under 2 s after it, a follow-through arm over the rolling balls, the cue ball in hand
    "carom": (5, ClubOptions(lean_in=True, in_view_at_start=True, quick_follow_up=True, follow_through=True,
                             ball_in_hand=True, respot_by_hand=False, passer_by=False), "ball_in_hand"),
    # a colour carried back onto its spot by hand, someone walking past along the rail
    "snooker": (6, ClubOptions(respot_by_hand=True, passer_by=True, lean_in=True), "respot"),
}


@pytest.fixture(scope="module", params=sorted(SESSIONS))
def club_session(request, tmp_path_factory):
    seed, club, hand = SESSIONS[request.param]
    s = simulate_session(request.param, seed, shots=3, tier="realistic", style="club", club=club)
    path = tmp_path_factory.mktemp("club") / "session.avi"
    write_session_video(s.frames, s.fps, path)
    truth = [(int(x.extra["start_frame"]), int(x.extra["end_frame"])) for x in s.shots]
    return request.param, path, truth, s.disturbances, hand


def test_a_club_session_is_stored_shot_by_shot_and_hand_moves_are_not_shots(club_session):
    modality, path, truth, disturbances, hand = club_session
    assert any(d["type"] == hand for d in disturbances)   # the render did what was asked
    with tempfile.TemporaryDirectory(prefix="molt-club-") as state:
        cfg = parse_config({"game": {"modality": modality}, "source": {"url": f"file:{path}", "realtime": False},
                            "shot": {"insights": False}, "store": {"state_dir": state, "min_free_bytes": 0}}, "test")
        d = Daemon(cfg, notifier=Notifier(""), exit_at_end=True, install_signals=False, serve_http=False)
        d.run()
        with ShotStore(Path(state), min_free_bytes=0) as store:
            stored = sorted((m["start_frame"], m["end_frame"]) for m in store.list(limit=100))
    assert len(stored) == len(truth), f"stored {stored}, truth {truth}, disturbances {disturbances}"
    for (gs, ge), (ws, we) in zip(stored, truth):
        assert abs(gs - ws) <= START_TOL and abs(ge - we) <= END_TOL, (stored, truth)
