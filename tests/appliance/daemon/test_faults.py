"""Faults: camera missing or unplugged, wrong frame sizes, corrupt config, disk full, SIGTERM
during a shot, kill -9 during a write. The daemon keeps running or stops cleanly, and no stored
shot is lost or half-written."""
import errno
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest

from appliance.daemon import Daemon
from appliance.daemon.sdnotify import Notifier
from appliance.store import ShotStore
from tests.helpers.daemon_helpers import (
    FakePipeline,
    NotifySocket,
    ScriptSource,
    draw,
    make_config,
    run_in_thread,
    session_script,
    wait_for,
)

ROOT = Path(__file__).resolve().parents[3]


def _daemon(tmp_path, opener, notify=None, exit_at_end=True, **sections):
    cfg = make_config(tmp_path, **sections)
    return Daemon(cfg, notifier=Notifier(notify.path if notify else ""), open_source=opener,
                  make_pipeline=FakePipeline, exit_at_end=exit_at_end, install_signals=False, http_port=0)


def _check_store(root):
    """Every listed shot is whole: its files are there and parse; nothing half-written is left."""
    store = ShotStore(root, min_free_bytes=0)
    try:
        metas = store.list(limit=500)
        for m in metas:
            rec = json.loads(store.file_path(m["id"], "shot.json").read_text())
            assert rec["schema"] == "molt-shot/1"
            assert "<X3D" in store.file_path(m["id"], "shot.x3d").read_text()[:4096]
            assert store.file_path(m["id"], "thumbnail.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert not list((Path(root) / "tmp").iterdir())
        return metas
    finally:
        store.close()


def test_camera_missing_at_boot_keeps_serving(tmp_path):
    notify = NotifySocket(tmp_path / "n.sock")
    attempts = []

    def opener(url, realtime):
        attempts.append(1)
        raise OSError("/dev/video0: No such device")

    d = _daemon(tmp_path, opener, notify, exit_at_end=False, source={"url": "v4l2:/dev/video0"})
    d.capture.backoff_initial_s = 0.05
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: d.http is not None and len(attempts) >= 3, 20)
        st = httpx.get(d.http_url + "/api/status", timeout=5).json()
        assert st["camera_connected"] is False
        # READY=1 once HTTP is bound (boot does not wait on a camera), the camera in STATUS=.
        assert wait_for(lambda: notify.poll() and "READY=1" in notify.lines(), 10)
        ready = next(m for m in notify.messages if "READY=1" in m.split("\n"))
        assert "STATUS=serving http://127.0.0.1:" in ready and "waiting for the camera" in ready
    finally:
        d.request_stop("test")
        t.join(30)
        notify.close()
    assert result == [0]


def test_an_exception_on_one_frame_is_counted_and_the_shot_still_stored(tmp_path, monkeypatch):
    from appliance.daemon.frame_loop import FrameLoop
    from appliance.http.metrics import render_metrics
    script, truth = session_script(shots=2, still=40, roll=20)
    mid_shot = truth[0][0] + 8
    on_frame = FrameLoop.on_frame

    def failing_on_one_frame(self, frame):   # a bug the frame loop meets on one frame mid-shot
        if frame.index == mid_shot:
            raise IndexError("injected: index 3 is out of bounds for axis 0 with size 3")
        return on_frame(self, frame)

    monkeypatch.setattr(FrameLoop, "on_frame", failing_on_one_frame)
    d = _daemon(tmp_path, lambda url, rt: ScriptSource(script))
    t, result = run_in_thread(d)
    t.join(60)
    assert result == [0]
    assert d.frame_errors == 1 and d.status.snapshot()["frame_errors"] == 1
    metas = sorted(_check_store(d.cfg.store.state_dir), key=lambda m: m["start_frame"])
    assert len(metas) == 2, metas
    text = render_metrics(d.status.snapshot(), False, {}, {}, 0)
    assert "molt_frame_errors_total 1" in text


def test_camera_unplugged_mid_shot(tmp_path):
    script, truth = session_script(shots=2, still=40, roll=20)
    cut = truth[0][0] + 8
    opened = []

    def opener(url, realtime):
        opened.append(time.monotonic())
        if len(opened) == 1:
            return ScriptSource(script, faults={cut: "raise"})
        if len(opened) < 4:
            raise OSError("no such device")  # a while without a camera
        return ScriptSource(script, start_index=cut + 25)  # back, later in the session

    d = _daemon(tmp_path, opener)
    d.capture.backoff_initial_s = 0.3
    t, result = run_in_thread(d)
    t.join(60)
    assert result == [0]
    metas = sorted(_check_store(d.cfg.store.state_dir), key=lambda m: m["start_frame"])
    assert len(metas) == 2, metas
    first = json.loads((Path(d.cfg.store.state_dir) / "shots" / metas[0]["id"] / "shot.json").read_text())
    assert first["end_reason"] == "camera_lost" and first["quality"]["complete"] is False
    assert abs(metas[1]["start_frame"] - truth[1][0]) <= 1
    assert d.capture.reopens >= 1


def test_frames_of_the_wrong_size_are_dropped(tmp_path):
    script, truth = session_script(shots=2)
    odd = {i: draw(script[i], size=(320, 240)) for i in (10, 45, 50, 120)}
    d = _daemon(tmp_path, lambda url, rt: ScriptSource(script, faults=dict(odd)))
    t, result = run_in_thread(d)
    t.join(60)
    assert result == [0]
    assert d.wrong_size_frames == 4
    metas = sorted(_check_store(d.cfg.store.state_dir), key=lambda m: m["start_frame"])
    assert [abs(m["start_frame"] - s) <= 1 for m, (s, _) in zip(metas, truth)] == [True, True]


def test_a_camera_that_changes_resolution_is_set_up_again(tmp_path):
    script, truth = session_script(shots=2, still=60)
    big = {i: draw(script[i], size=(320, 240)) for i in range(100, len(script))}
    d = _daemon(tmp_path, lambda url, rt: ScriptSource(script, faults=big, pace_s=0.03))
    d.cfg  # the new size persists past RESIZE_ACCEPT_S
    t, result = run_in_thread(d)
    t.join(90)
    assert result == [0]
    assert d.loop is not None and d.loop.frame_size == (320, 240)


@pytest.mark.parametrize("text,needle", [
    ("[shot]\nstill_time_s = 99\n", "shot.still_time_s"),
    ("[shot]\nstil_time_s = 1\n", "unknown key 'shot.stil_time_s'"),
    ("[shot\nstill_time_s = 1\n", "not valid TOML"),
])
def test_a_corrupt_config_is_a_one_line_error(tmp_path, text, needle):
    cfg = tmp_path / "molt.toml"
    cfg.write_text(text)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    r = subprocess.run([sys.executable, "-m", "appliance", "run", "--config", str(cfg), "--state-dir",
                        str(tmp_path / "s")], capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 2
    assert needle in r.stderr and str(cfg) in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_disk_full_loses_that_shot_only(tmp_path, monkeypatch):
    import appliance.store.shots as store_mod  # save() looks write_file_durably up there
    real = store_mod.write_file_durably
    calls = []

    def full_once(path, data):
        calls.append(path)
        if len(calls) == 2:  # the first shot's second file
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, data)

    monkeypatch.setattr(store_mod, "write_file_durably", full_once)
    script, truth = session_script(shots=2)
    d = _daemon(tmp_path, lambda url, rt: ScriptSource(script))
    errors = d.bus.subscribe()
    t, result = run_in_thread(d)
    t.join(60)
    assert result == [0]
    metas = _check_store(d.cfg.store.state_dir)
    assert len(metas) == 1 and abs(metas[0]["start_frame"] - truth[1][0]) <= 1
    events = []
    while not errors.empty():
        events.append(errors.get_nowait())
    assert any(e["kind"] == "error" and e["data"].get("disk_full") for e in events)


def test_sigterm_during_a_shot_stores_it_and_exits_0(tmp_path):
    script, truth = session_script(shots=1, still=40, roll=120, speed_px=3.0)
    notify = NotifySocket(tmp_path / "n.sock")
    cfg = make_config(tmp_path)
    d = Daemon(cfg, notifier=Notifier(notify.path), open_source=lambda url, rt: ScriptSource(script, pace_s=0.01),
               make_pipeline=FakePipeline, install_signals=True, http_port=0)

    def killer():
        wait_for(lambda: d.loop is not None and d.loop.in_shot, 30)
        time.sleep(0.2)
        os.kill(os.getpid(), signal.SIGTERM)

    k = threading.Thread(target=killer, daemon=True)
    k.start()
    try:
        code = d.run()  # on the main thread: the real signal handler
        lines = notify.lines()
    finally:
        notify.close()
    k.join(5)
    assert code == 0 and d.stop_reason == "SIGTERM"
    assert "STOPPING=1" in lines
    metas = _check_store(cfg.store.state_dir)
    assert len(metas) == 1
    rec = json.loads((Path(cfg.store.state_dir) / "shots" / metas[0]["id"] / "shot.json").read_text())
    assert rec["end_reason"] == "stopped" and abs(rec["start_frame"] - truth[0][0]) <= 1
    assert signal.getsignal(signal.SIGTERM) is not None


WRITER = r"""
import sys, time
from tests.helpers.daemon_helpers import FakePipeline, draw, session_script
from appliance.store.record import ShotMeta, save_shot
from appliance.store import ShotStore
from molt_core.table import modality_preset
store = ShotStore(sys.argv[1], min_free_bytes=0)
script, truth = session_script(shots=1)
mod = modality_preset("carom")
p = FakePipeline(mod, 20.0, (640, 480))
p.prepare(draw(script[0]))
p.start(draw(script[39]), 39)
for i in range(40, 60):
    p.feed(draw(script[i]), i)
shot = p.finish()
print("ready", flush=True)
n = 0
while True:
    save_shot(store, shot, mod, ShotMeta(40, 60, time.time(), time.time()))
    n += 1
"""


def test_kill_9_during_writes_leaves_whole_shots_only(tmp_path):
    root = tmp_path / "state"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(root)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        wait_for(lambda: len(list((root / "shots").iterdir())) >= 3, 30)
        time.sleep(0.137)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        proc.stdout.close()
        proc.stderr.close()
    metas = _check_store(root)  # opening the store clears what the kill left in tmp/
    assert len(metas) >= 3
    assert len(metas) == len(list((root / "shots").iterdir()))


def test_a_bumped_camera_is_not_a_shot_and_the_baize_is_found_again(tmp_path):
    script, truth = session_script(shots=1, still=100)
    shift = (14.0, 10.0)
    bumped_from = 25  # after the first table state, well before the shot
    faults = {i: draw(script[i], offset=shift) for i in range(bumped_from, len(script))}
    d = _daemon(tmp_path, lambda url, rt: ScriptSource(script, faults=faults))
    events = d.bus.subscribe()
    t, result = run_in_thread(d)
    t.join(60)
    assert result == [0]
    kinds = []
    while not events.empty():
        kinds.append(events.get_nowait()["kind"])
    assert "bumped" in kinds and "baize_moved" in kinds
    metas = _check_store(d.cfg.store.state_dir)
    assert [abs(m["start_frame"] - truth[0][0]) <= 1 for m in metas] == [True], metas
    assert abs(d.loop.geom.corners()[0][0] - (40.0 + shift[0])) < 3


def test_a_busy_http_port_is_exit_1_so_systemd_retries(tmp_path):
    import socket as _socket

    from appliance.daemon import ListenError
    s = _socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    try:
        port = s.getsockname()[1]
        cfg = make_config(tmp_path, http={"port": port})
        d = Daemon(cfg, notifier=Notifier(""), open_source=lambda url, rt: ScriptSource([]),
                   make_pipeline=FakePipeline, install_signals=False)
        with pytest.raises(ListenError, match=f"127.0.0.1:{port}") as exc:
            d.run()
        assert exc.value.exit_code == 1
    finally:
        s.close()
