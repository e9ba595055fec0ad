"""The real daemon on sessions from the independent renderer (../shared/synthdata): every shot
stored, none merged or invented, start within 3 frames and end within 10 of the truth.

These sessions are what a club looks like: the player leans in to aim half a second after the
recording starts (the box never sees an empty still table before the first shot) and again
within a second of the balls stopping, so a shot ends only when the balls stop, not the picture.
"""
import json
import tempfile
from pathlib import Path

import pytest

from appliance.config import parse_config
from appliance.daemon import Daemon
from appliance.daemon.sdnotify import Notifier
from appliance.store import ShotStore

pytestmark = pytest.mark.slow

RENDERS = Path(__file__).resolve().parents[4] / "shared" / "synthdata" / "independent-renders"
START_TOL, END_TOL = 3, 10


def run_session(clip: Path):
    """(stored (start, end) frames, truth (start, end) frames) of one session clip."""
    modality = clip.name.split("_")[0]
    with tempfile.TemporaryDirectory(prefix="molt-session-") as state:
        cfg = parse_config({"game": {"modality": modality},
                            "source": {"url": f"file:{clip / 'video.avi'}", "realtime": False},
                            "shot": {"insights": False},
                            "store": {"state_dir": state, "min_free_bytes": 0}}, "test")
        d = Daemon(cfg, notifier=Notifier(""), exit_at_end=True, install_signals=False, serve_http=False)
        d.run()
        with ShotStore(Path(state), min_free_bytes=0) as store:  # the daemon closed its own
            stored = sorted((s["start_frame"], s["end_frame"]) for s in store.list(limit=100))
    truth = [(s["start_frame"], s["end_frame"]) for s in json.loads((clip / "gt_shots.json").read_text())["shots"]]
    return stored, truth


@pytest.mark.parametrize("name", ["blackball_hard_session02_s1", "carom_realistic_session01_s1",
                                  "snooker_realistic_session01_s1"])
def test_every_shot_of_a_club_session_is_stored_once(name):
    clip = RENDERS / name
    if not (clip / "video.avi").is_file():
        pytest.skip(f"{clip} is absent (the independent renders live in ../shared/synthdata)")
    stored, truth = run_session(clip)
    assert len(stored) == len(truth), f"stored {stored}, truth {truth}"
    for (gs, ge), (ws, we) in zip(stored, truth):
        assert abs(gs - ws) <= START_TOL and abs(ge - we) <= END_TOL, (stored, truth)
