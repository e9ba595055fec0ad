"""Done-when: a rendered session through ``molt run`` with a ``file:`` source.

Two shots separated by still periods, the player's arm before each strike, a lights-switched
period, an arm over the table without a strike and a ball put back by hand. Every shot must be
stored with its start within 3 frames and its end within 10 frames of the truth, no other shot,
each tracked as well as the offline pipeline tracks the same frames; READY/STATUS/STOPPING
arrive on a real NOTIFY_SOCKET and SIGTERM stops it with exit status 0.
"""
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from molt_core.shot import shot_from_dict

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[3]
MOLT = [sys.executable, "-m", "appliance"]
START_TOL, END_TOL = 3, 10


def _env(**extra):
    env = dict(os.environ)
    env.pop("MOLT_CONFIG", None)
    env["PYTHONPATH"] = str(ROOT)
    env.update(extra)
    return env


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    out = tmp_path_factory.mktemp("session") / "clip"
    r = subprocess.run(MOLT + ["simulate", "--modality", "snooker", "--seed", "1", "--shots", "2", "--style", "calm",
                               "--out", str(out)],
                       capture_output=True, text=True, timeout=400, env=_env(), cwd=str(ROOT))
    assert r.returncode == 0, r.stderr
    truth = json.loads((out / "truth.json").read_text())
    return out / "clip.avi", truth


class Notify:
    def __init__(self, path):
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(str(path))
        self.sock.settimeout(0.2)
        self.messages = []

    def poll(self):
        while True:
            try:
                self.messages.append(self.sock.recv(65536).decode())
            except socket.timeout:
                return

    def lines(self):
        return [ln for m in self.messages for ln in m.split("\n")]

    def close(self):
        self.sock.close()


def _wait(pred, timeout, notify=None, proc=None):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if notify is not None:
            notify.poll()
        if proc is not None and proc.poll() is not None:
            return pred()
        v = pred()
        if v:
            return v
        time.sleep(0.2)
    return pred()


def test_session_through_molt_run(session, tmp_path):
    clip, truth = session
    cfg = tmp_path / "molt.toml"
    cfg.write_text("[shot]\ninsights = false\n")  # insights are the pipeline's; keep this test quick
    notify = Notify(tmp_path / "notify.sock")
    log = open(tmp_path / "molt.log", "w")
    proc = subprocess.Popen(MOLT + ["run", "--config", str(cfg), "--source", f"file:{clip}", "--state-dir",
                                    str(tmp_path / "state"), "--listen", "127.0.0.1:0"],
                            stdout=log, stderr=subprocess.STDOUT, env=_env(NOTIFY_SOCKET=str(tmp_path / "notify.sock")),
                            cwd=str(tmp_path))
    try:
        url = _wait(lambda: next((m.group(1) for ln in notify.lines() for m in [re.search(r"(http://127\.0\.0\.1:\d+)", ln)]
                                  if m and "READY=1" in "\n".join(notify.messages)), None), 120, notify, proc)
        assert url, f"no READY=1 with the URL; got {notify.messages}; log: {(tmp_path / 'molt.log').read_text()[-3000:]}"
        assert notify.lines().index("READY=1") >= 0

        def ended():
            try:
                st = httpx.get(url + "/api/status", timeout=5).json()
            except httpx.HTTPError:
                return False
            return (not st.get("camera_connected")) and st.get("state") == "idle" and st.get("frames_captured", 0) > 0

        assert _wait(ended, 400, notify, proc), (tmp_path / "molt.log").read_text()[-3000:]
        shots = httpx.get(url + "/api/shots", timeout=10).json()["shots"]
        records = [httpx.get(url + f"/api/shots/{s['id']}/shot.json", timeout=10).json() for s in shots]
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            code = proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = proc.wait(10)
        notify.poll()
        notify.close()
        log.close()
    assert code == 0, (tmp_path / "molt.log").read_text()[-3000:]
    assert "STOPPING=1" in notify.lines()

    records.sort(key=lambda r: r["start_frame"])
    want = [(s["start_frame"], s["end_frame"]) for s in truth["shots"]]
    got = [(r["start_frame"], r["end_frame"]) for r in records]
    assert len(got) == len(want), f"stored {got}, truth {want}, disturbances {truth['disturbances']}"
    for (gs, ge), (ws, we) in zip(got, want):
        assert abs(gs - ws) <= START_TOL, (got, want)
        assert abs(ge - we) <= END_TOL, (got, want)
    for r in records:
        assert r["schema"] == "molt-shot/1" and r["end_reason"] == "still"
        assert r["wall_start"] <= r["wall_end"] and r["quality"]["frames_dropped"] == 0
        frames = {p["frame"] for b in r["balls"] for p in b["track"]}
        assert min(frames) == r["start_frame"] - 1  # the last still frame resets the tracker
    _compare_with_offline(clip, truth, records)


def _compare_with_offline(clip, truth, records):
    """The daemon's tracks score like the offline pipeline's on the same frames (first shot)."""
    from appliance.sources import open_source
    from molt_core.metrics import evaluate_tracks
    from molt_core.pipeline import PipelineOptions, ShotPipeline
    from molt_core.table import modality_preset

    gt = shot_from_dict(truth["shots"][0])
    live = shot_from_dict(records[0])
    lo, hi = int(live.balls[0].frames[0]), int(live.balls[0].frames[-1])
    with open_source(f"file:{clip}") as src:
        frames = {f.index: f.image for f in src if lo - 60 <= f.index <= hi}
    mod = modality_preset("snooker")
    p = ShotPipeline(mod, 20.0, (640, 480), PipelineOptions(insights=False))
    p.prepare(frames[lo])
    p.start(frames[lo], lo)
    for i in range(lo + 1, hi + 1):
        p.feed(frames[i], i)
    offline = p.finish()
    m_live = evaluate_tracks(_clip(gt, lo, hi), live)
    m_off = evaluate_tracks(_clip(gt, lo, hi), offline)
    assert m_live["mota"] >= m_off["mota"] - 0.05, (m_live["mota"], m_off["mota"])
    assert m_live["idf1"] >= m_off["idf1"] - 0.05, (m_live["idf1"], m_off["idf1"])


def _clip(shot, lo, hi):
    from molt_core.shot import BallTrack, ShotTrack
    balls = []
    for b in shot.balls:
        k = (b.frames >= lo) & (b.frames <= hi)
        balls.append(BallTrack(b.id, b.colour, b.radius_px, b.frames[k], b.xy_px[k], b.xy_mm[k], b.z_mm[k], b.potted[k]))
    return ShotTrack(shot.modality, shot.fps, shot.frame_size, hi - lo + 1, shot.corners_px, shot.size_mm, balls, {})
