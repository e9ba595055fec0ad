"""The daemon in-process: scripted sources, a stand-in pipeline, a real uvicorn and notify socket."""
import httpx
import pytest

from appliance.daemon import Daemon, source_plan
from appliance.daemon.sdnotify import Notifier
from tests.helpers.daemon_helpers import (
    FakePipeline,
    NotifySocket,
    ScriptSource,
    make_config,
    run_in_thread,
    session_script,
    wait_for,
)


def stored(d):
    """The daemon's store, reopened (the daemon closes its own when it stops)."""
    from appliance.store import ShotStore
    return ShotStore(d.cfg.store.state_dir, min_free_bytes=0)


def _daemon(tmp_path, script, notify=None, source=None, **cfg_sections):
    cfg = make_config(tmp_path, **cfg_sections)
    src = source or (lambda url, realtime: ScriptSource(script))
    return Daemon(cfg, notifier=Notifier(notify.path if notify else ""), open_source=src, make_pipeline=FakePipeline,
                  exit_at_end=True, install_signals=False, http_port=0)


def test_source_plan():
    assert source_plan("file:/x.avi", None) == (True, False)
    assert source_plan("synth:snooker", None) == (False, True)
    assert source_plan("synth:snooker?shots=2", None) == (True, False)
    assert source_plan("v4l2:/dev/video0", None) == (False, True)
    assert source_plan("file:/x.avi", True) == (True, True)


def test_two_shots_are_stored_with_their_frames(tmp_path):
    script, truth = session_script(shots=2)
    notify = NotifySocket(tmp_path / "n.sock")
    try:
        d = _daemon(tmp_path, script, notify)
        t, result = run_in_thread(d)
        t.join(60)
        lines = notify.lines()
    finally:
        notify.close()
    assert result == [0]
    store = stored(d)
    shots = sorted(store.list(), key=lambda m: m["start_frame"])
    got = [(m["start_frame"], m["end_frame"]) for m in shots]
    assert len(got) == 2, got
    for (gs, ge), (ws, we) in zip(got, truth):
        assert abs(gs - ws) <= 1 and abs(ge - we) <= 3, (got, truth)
    rec = store.get(shots[0]["id"])
    assert rec["modality"] == "carom"
    import json
    shot = json.loads(store.file_path(shots[0]["id"], "shot.json").read_text())
    assert shot["end_reason"] == "still" and shot["quality"]["frames_dropped"] == 0
    assert shot["source"] == "file:/nonexistent/scripted.avi" and shot["started_at"].endswith("Z")
    ready = [ln for m in notify.messages for ln in m.split("\n") if ln.startswith("STATUS=camera ok")]
    assert "READY=1" in lines and ready and "http://127.0.0.1:" in ready[0]
    assert lines.index("READY=1") < lines.index("STOPPING=1")
    assert d.tracker.latencies and all(x >= 0 for x in d.tracker.latencies)
    store.close()


def test_http_and_status_while_running(tmp_path):
    script, _ = session_script(shots=1, still=200)
    d = _daemon(tmp_path, script, source=lambda url, rt: ScriptSource(script, pace_s=0.01))
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: d.ready, 20)
        st = httpx.get(d.http_url + "/api/status", timeout=5).json()
        assert st["camera_connected"] is True and st["modality"] == "carom"
        assert wait_for(lambda: d.store.list(), 20)
        listed = httpx.get(d.http_url + "/api/shots", timeout=5).json()["shots"]
        assert len(listed) == 1
    finally:
        d.request_stop("test")
        t.join(30)
    assert result == [0]


def test_watchdog_is_fed_while_frames_flow_and_not_when_the_camera_stalls(tmp_path, monkeypatch):
    import threading
    monkeypatch.setenv("WATCHDOG_USEC", "100000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    script, _ = session_script(shots=0, still=60)
    gate = threading.Event()

    class Stalling(ScriptSource):
        def read(self):
            if self.i >= 50:
                gate.wait(30)  # a camera that stops delivering without an error
                return None
            return super().read()

    notify = NotifySocket(tmp_path / "n.sock")
    d = _daemon(tmp_path, script, notify, source=lambda url, rt: Stalling(script, pace_s=0.02))
    d.exit_at_end = False
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: notify.poll() and d.watchdog_pings >= 3, 20)
        assert wait_for(lambda: notify.poll() and d.capture.frames_read >= 50, 20)
        import time
        time.sleep(1.0)  # past stall_timeout_s = 0.5
        before = d.watchdog_pings
        time.sleep(0.6)
        assert d.watchdog_pings == before
        assert d.status.snapshot()["camera_connected"] is False
        assert "WATCHDOG=1" in notify.lines()
    finally:
        d.request_stop("test")
        gate.set()
        t.join(30)
        notify.close()
    assert result == [0]


def test_watchdog_stops_when_the_http_thread_dies(tmp_path, monkeypatch):
    import time
    monkeypatch.setenv("WATCHDOG_USEC", "100000")
    monkeypatch.delenv("WATCHDOG_PID", raising=False)
    script, _ = session_script(shots=0, still=4000)
    notify = NotifySocket(tmp_path / "n.sock")
    d = _daemon(tmp_path, script, notify, source=lambda url, rt: ScriptSource(script, pace_s=0.02))
    d.exit_at_end = False
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: notify.poll() and d.watchdog_pings >= 3, 20)
        assert d.http.answering()
        d.http.server.should_exit = True          # uvicorn's thread ends; frames keep flowing
        assert wait_for(lambda: not d.http._thread.is_alive(), 20)
        assert not d.http.answering()
        time.sleep(0.3)
        before = d.watchdog_pings
        time.sleep(0.6)                            # 12 watchdog intervals
        assert d.watchdog_pings == before and d.capture.frames_read > 0 and d.ready
    finally:
        d.request_stop("test")
        t.join(30)
        notify.close()
    assert result == [0]


def test_controller_switches_the_game_between_shots(tmp_path):
    script, _ = session_script(shots=0, still=200)
    d = _daemon(tmp_path, script, source=lambda url, rt: ScriptSource(script, pace_s=0.005))
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: d.ready, 20)
        with pytest.raises(ValueError, match="unknown modality"):
            d.controller.set_modality("bowls")
        d.controller.set_modality("snooker")
        assert wait_for(lambda: d.status.snapshot()["modality"] == "snooker", 10)
        assert d.loop.modality.name == "snooker"
        prepared = sum(p.prepared for p in FakePipeline.instances)
        d.controller.refind_baize()
        assert wait_for(lambda: sum(p.prepared for p in FakePipeline.instances) > prepared, 10)
    finally:
        d.request_stop("test")
        t.join(30)
    assert result == [0]


def test_a_slow_tracker_drops_and_counts_frames_from_a_live_source(tmp_path):
    import time

    class Slow(FakePipeline):
        def feed(self, image, index):
            time.sleep(0.03)
            super().feed(image, index)

    script, _ = session_script(shots=1, still=40, roll=30, speed_px=5.0)
    cfg = make_config(tmp_path, source={"realtime": True}, shot={"tracking_ring_frames": 2})
    d = Daemon(cfg, notifier=Notifier(""), open_source=lambda url, rt: ScriptSource(script, pace_s=0.01),
               make_pipeline=Slow, exit_at_end=True, install_signals=False, http_port=0)
    assert not d.lossless
    t, result = run_in_thread(d)
    t.join(60)
    assert result == [0]
    store = stored(d)
    shots = store.list()
    import json
    recs = [json.loads(store.file_path(m["id"], "shot.json").read_text()) for m in shots]
    store.close()
    # the frame loop waits for each shot frame's tracking, so a slow tracker makes the capture
    # ring drop frames (a live camera is never blocked); what must hold is that the shot is
    # stored and the frames it lacks are counted in it
    assert shots and sum(r["quality"]["frames_dropped"] for r in recs) > 0
    assert d.status.snapshot()["frames_dropped"] >= 0


def test_a_slow_table_detection_loses_no_shot_from_a_live_source(tmp_path):
    # A loaded box: each table detection takes 1.2 s, longer than the still table lasts before
    # the next strike once the detector may ask for it. Frames wait for the detection, so every
    # shot is still found at its first frame (without the wait both strikes came before the
    # settled state was known: shots lost or started late).
    import json
    import time

    class SlowTable(FakePipeline):
        def prepare(self, image, geom=None):
            time.sleep(1.2)
            return super().prepare(image, geom)

    script, truth = session_script(shots=2, still=40, roll=20)
    cfg = make_config(tmp_path, source={"realtime": True})
    d = Daemon(cfg, notifier=Notifier(""), open_source=lambda url, rt: ScriptSource(script, pace_s=0.05),
               make_pipeline=SlowTable, exit_at_end=True, install_signals=False, http_port=0)
    t, result = run_in_thread(d)
    t.join(90)
    assert result == [0]
    store = stored(d)
    shots = sorted(store.list(), key=lambda m: m["start_frame"])
    recs = [json.loads(store.file_path(m["id"], "shot.json").read_text()) for m in shots]
    store.close()
    got = [(m["start_frame"], m["end_frame"]) for m in shots]
    assert len(got) == 2, (got, truth)
    for (gs, ge), (ws, we) in zip(got, truth):
        assert abs(gs - ws) <= 1 and abs(ge - we) <= 3, (got, truth)
    assert all(r["quality"]["frames_dropped"] == 0 for r in recs)


def test_the_serial_panel_is_started_and_stopped(tmp_path):
    script, _ = session_script(shots=0, still=150)
    cfg = make_config(tmp_path, panel={"port": "loop://"})
    d = Daemon(cfg, notifier=Notifier(""), open_source=lambda url, rt: ScriptSource(script, pace_s=0.01),
               make_pipeline=FakePipeline, exit_at_end=True, install_signals=False, http_port=0)
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: d.panel is not None and d.ready, 20)
        thread = d.panel._thread
        assert thread is not None and thread.is_alive()
    finally:
        t.join(60)
    assert result == [0]
    assert not thread.is_alive()
