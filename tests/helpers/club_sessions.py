"""Club sessions played through the real daemon from a file, for the session tests: render
straight into an MJPG AVI, play it, and check what was stored against the truth."""
import json
import tempfile
from pathlib import Path

import numpy as np

from appliance.config import parse_config
from appliance.daemon import Daemon
from appliance.daemon.sdnotify import Notifier
from appliance.store import ShotStore
from molt_core.sim import simulate_session

START_TOL, END_TOL = 3, 10
BALL_TOL_PX = 5.0   # about a snooker ball's radius at 640x480


def render(tmp_path_factory, name, modality, seed, shots, club):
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


def play(path, modality, **shot):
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


def truth_bounds(s):
    return [(int(x.extra["start_frame"]), int(x.extra["end_frame"])) for x in s.shots]


def right_balls(rec, truth_shot):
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
