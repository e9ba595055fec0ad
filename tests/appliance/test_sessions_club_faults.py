"""The real daemon, from a file, on club sessions rendered with the room's faults forced on
(molt_core.sim.club CLUB_FAULTS): the lights switched off and on, one lamp switched off for good,
the camera knocked, someone standing over the table for two minutes, and a shot longer than the
store's limit. None of them stores a shot; the table state is found again, so the next real shot
is stored with the right balls; a shot over the limit is stored cut at it and says so.
"""
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest

from appliance.config import parse_config
from appliance.daemon import Daemon
from appliance.sdnotify import Notifier
from appliance.store import ShotStore
from molt_core.sim import simulate_session
from molt_core.sim.club import ClubOptions

pytestmark = pytest.mark.slow

START_TOL, END_TOL = 3, 10
BALL_TOL_PX = 5.0   # about a snooker ball's radius at 640x480


def _render(tmp_path_factory, name, modality, seed, shots, club):
    """Render a session straight into an MJPG AVI (no frames kept: minutes of them would not fit)."""
    import cv2
    path = tmp_path_factory.mktemp(name) / "session.avi"
    writer = []

    def write(i, img):
        if not writer:
            h, w = img.shape[:2]
            writer.append(cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 20.0, (w, h)))
            writer[0].set(cv2.VIDEOWRITER_PROP_QUALITY, 85)
        writer[0].write(img)
    try:
        s = simulate_session(modality, seed, shots=shots, tier="realistic", style="club", club=club, on_frame=write)
    finally:
        if writer:
            writer[0].release()
    return path, s


def _play(path, modality, **shot):
    """Play the file through the daemon; (stored metas sorted by start, their shot.json dicts, daemon)."""
    with tempfile.TemporaryDirectory(prefix="molt-faults-") as state:
        cfg = parse_config({"game": {"modality": modality}, "source": {"url": f"file:{path}", "realtime": False},
                            "shot": dict({"insights": False}, **shot),
                            "store": {"state_dir": state, "min_free_bytes": 0}}, "test")
        d = Daemon(cfg, notifier=Notifier(""), exit_at_end=True, install_signals=False, serve_http=False)
        d.run()
        with ShotStore(Path(state), min_free_bytes=0) as store:
            metas = sorted(store.list(limit=100), key=lambda m: m["start_frame"])
            recs = [json.loads(store.file_path(m["id"], "shot.json").read_text()) for m in metas]
    return metas, recs, d


def _truth(s):
    return [(int(x.extra["start_frame"]), int(x.extra["end_frame"])) for x in s.shots]


def _right_balls(rec, truth_shot):
    """Every ball on the table at the strike is in the stored shot where the truth has it on the
    stored shot's first frame (the picture after a bump is another picture), and no ball more."""
    first = min(p["frame"] for b in rec["balls"] for p in b["track"])
    got = np.array([[p["x_px"], p["y_px"]] for b in rec["balls"] for p in b["track"] if p["frame"] == first])
    on = [b for b in truth_shot.balls if first in set(b.frames)]
    want = np.array([b.xy_px[list(b.frames).index(first)] for b in on])
    if len(got) != len(want):
        near = np.hypot(*(want[:, None, :] - got[None, :, :]).transpose(2, 0, 1)).min(axis=1)
        missing = [(b.id, b.xy_px[list(b.frames).index(first)].round(0).tolist()) for b, e in zip(on, near) if e > BALL_TOL_PX]
        raise AssertionError(f"shot from frame {rec['start_frame']}: {len(got)} balls stored, {len(want)} on the "
                             f"table; not stored: {missing}")
    d = np.hypot(*(got[:, None, :] - want[None, :, :]).transpose(2, 0, 1)).min(axis=0)
    # every ball found on its own ball (a stale table state after a bump is a ball radius off
    # and more), most of them to a fraction of a pixel (a ball under the striker's arm less so)
    assert float(d.max()) <= BALL_TOL_PX and float(np.median(d)) <= 1.0, (rec["start_frame"], d.round(1))


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    # shot 0; the lights off and on, the camera knocked; shot 1; one lamp off for good; shot 2
    club = ClubOptions(lights=True, bump=True, lamp_off=True, lean_in=True, passer_by=False)
    path, s = _render(tmp_path_factory, "room", "snooker", 7, 3, club)
    return path, s


def test_lights_a_lamp_and_a_bumped_camera_store_no_shot_and_the_table_is_found_again(room):
    path, s = room
    kinds = [d["type"] for d in s.disturbances]
    assert {"lights", "lamp_off", "bump"} <= set(kinds)   # the render did what was asked
    metas, recs, d = _play(path, "snooker")
    truth = _truth(s)
    stored = [(m["start_frame"], m["end_frame"]) for m in metas]
    assert len(stored) == len(truth), f"stored {stored}, truth {truth}, disturbances {kinds}"
    for (gs, ge), (ws, we) in zip(stored, truth):
        assert abs(gs - ws) <= START_TOL and abs(ge - we) <= END_TOL, (stored, truth)
    for rec, t in zip(recs, s.shots):
        _right_balls(rec, t)
    assert d.loop.hand_moves == 0


def test_a_shot_over_the_limit_is_stored_cut_there_and_says_so(room):
    path, s = room
    limit_s = 2.0
    metas, recs, d = _play(path, "snooker", max_shot_s=limit_s)
    truth = _truth(s)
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
        _right_balls(rec, t)
    # (a hand putting a potted colour back, or a ball crawling on after the end, may be taken as
    # a hand move: stored as nothing)


def test_someone_standing_over_the_table_for_two_minutes_stores_no_shot(tmp_path_factory):
    club = ClubOptions(stand_over=True, stand_over_s=120.0, lean_in=True, passer_by=False, in_view_at_start=False,
                       ball_in_hand=False, respot_by_hand=False)
    path, s = _render(tmp_path_factory, "stand", "carom", 5, 2, club)
    stand = [x for x in s.disturbances if x["type"] == "stand_over"]
    assert len(stand) == 1 and stand[0]["t1_s"] - stand[0]["t0_s"] >= 120.0
    metas, recs, d = _play(path, "carom")
    truth = _truth(s)
    stored = [(m["start_frame"], m["end_frame"]) for m in metas]
    assert len(stored) == len(truth), f"stored {stored}, truth {truth}, someone over the table {stand[0]}"
    for (gs, ge), (ws, we) in zip(stored, truth):
        assert abs(gs - ws) <= START_TOL and abs(ge - we) <= END_TOL, (stored, truth)
    _right_balls(recs[-1], s.shots[-1])
    assert d.loop.hand_moves == 0
