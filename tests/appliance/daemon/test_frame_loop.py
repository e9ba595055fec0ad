"""The frame loop under load, offline: a rendered session played frame by frame with table
detections that answer late and frames the loop never sees (tests/helpers/frameloop_harness).

The session is the bench's (snooker, seed 0, three shots; the lights switched and back on just
before the second strike, an idle arm before the third). A busy box must find the same shots
as an idle one: late table detections and dropped frames may not invent or lose a shot.
"""
import pytest

from appliance.daemon.frame_loop import START_MARGIN
from tests.helpers.frameloop_harness import play

pytestmark = pytest.mark.slow

START_TOL, END_TOL = 3, 10


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    from appliance.bench.system import write_session_video
    from molt_core.sim import simulate_session
    s = simulate_session("snooker", 0, shots=3, tier="realistic")
    path = tmp_path_factory.mktemp("frameloop") / "session.avi"
    write_session_video(s.frames, s.fps, path)
    truth = [(int(x.extra["start_frame"]), int(x.extra["end_frame"])) for x in s.shots]
    return str(path), truth, len(s.frames)


def _matches(got, truth):
    assert len(got) == len(truth), f"found {got}, truth {truth}"
    for (gs, ge), (ws, we) in zip(got, truth):
        assert abs(gs - ws) <= START_TOL and abs(ge - we) <= END_TOL, (got, truth)


@pytest.mark.parametrize("delay", [0, 40])
def test_late_table_detections_change_no_shot(session, delay):
    path, truth, _ = session
    r = play(path, delay_frames=delay)
    _matches(r["shots"], truth)
    # the shots were seen from START_MARGIN frames before the last still frame on (the tracker
    # then tells when the first ball moved), whatever the detection's delay
    for shot, (start, _) in zip(r["played"], r["shots"]):
        assert shot.first_fed == start - 1 - START_MARGIN
        assert shot.fed == list(range(shot.first_fed, shot.fed[-1] + 1))


@pytest.mark.parametrize("name", ["every_other", "bursts"])
def test_dropped_frames_change_no_shot(session, name):
    path, truth, n = session
    drop = {"every_other": {i for i in range(n) if i % 2}, "bursts": {i for i in range(n) if i % 40 < 8}}[name]
    r = play(path, delay_frames=10, drop=drop)
    _matches(r["shots"], truth)
    for shot in r["played"]:
        assert not set(shot.fed) & drop


def test_a_detection_slower_than_the_hold_invents_nothing(session):
    # 5 s per table detection: frames stop waiting after 3 s; a result that comes back after the
    # table moved is thrown away, never compared with the moved balls (which would be a shot).
    path, truth, _ = session
    r = play(path, delay_frames=100)
    assert r["loop"].holds_abandoned >= 1
    for gs, ge in r["shots"]:
        assert any(abs(gs - ws) <= START_TOL and abs(ge - we) <= END_TOL for ws, we in truth), (r["shots"], truth)
