"""No shot is lost to the JIT: the daemon says "starting" and opens no camera until its kernels are
ready, and after ``molt warmup`` in a fresh cache a real shot compiles nothing."""
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import httpx
import pytest

from appliance.daemon import Daemon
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

ROOT = Path(__file__).resolve().parents[3]


class WatchedSource(ScriptSource):
    """A scripted source that notes the box's state when its first frame is read."""

    def __init__(self, script, status_of):
        super().__init__(script, pace_s=0.002)
        self.status_of = status_of
        self.state_at_first_read = None

    def read(self):
        if self.state_at_first_read is None:
            self.state_at_first_read = self.status_of()["state"]
        return super().read()


def _daemon(tmp_path, warm_up, notify=None):
    script, truth = session_script(shots=2)
    cfg = make_config(tmp_path)
    opened = []

    def open_source(url, realtime):
        src = WatchedSource(script, lambda: d.status.snapshot())
        opened.append(src)
        return src

    d = Daemon(cfg, notifier=Notifier(notify.path if notify else ""), open_source=open_source,
               make_pipeline=FakePipeline, exit_at_end=True, install_signals=False, http_port=0, warm_up=warm_up)
    return d, opened, truth


def test_the_box_says_starting_and_reads_no_frame_until_warm(tmp_path):
    release = threading.Event()
    calls = []

    def warm_up():
        calls.append(1)
        assert release.wait(30)

    notify = NotifySocket(tmp_path / "n.sock")
    d, opened, truth = _daemon(tmp_path, warm_up, notify)
    states = d.bus.subscribe()
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: d.http is not None and calls, 20)
        st = httpx.get(d.http_url + "/api/status", timeout=5).json()
        assert st["state"] == "starting"
        assert wait_for(lambda: any(ln.startswith("STATUS=starting") for ln in notify.lines()), 5), notify.lines()
        assert not opened and "READY=1" not in notify.lines()  # no camera opened, so no shot can start
        release.set()
        t.join(60)
    finally:
        release.set()
        notify.close()
    assert result == [0]
    assert opened and opened[0].state_at_first_read == "idle"
    seen = []
    while not states.empty():
        ev = states.get_nowait()
        if ev["kind"] == "state":
            seen.append(ev["data"]["state"])
    assert seen[0] == "idle" and "shot" in seen, seen  # warm, then the session's shots
    assert d.tracker.shots_saved == len(truth)


def test_a_long_warm_up_extends_the_start_timeout(tmp_path, monkeypatch):
    import appliance.daemon.service as daemon_mod
    monkeypatch.setattr(daemon_mod, "WARMUP_EXTEND_S", 0.4)
    monkeypatch.setattr(daemon_mod, "WARMUP_EXTEND_MAX_S", 1.0)
    notify = NotifySocket(tmp_path / "n.sock")
    try:
        d, opened, _ = _daemon(tmp_path, lambda: __import__("time").sleep(2.0), notify)
        t, result = run_in_thread(d)
        t.join(60)
        lines = notify.lines()
    finally:
        notify.close()
    assert result == [0]
    extends = [ln for ln in lines if ln.startswith("EXTEND_TIMEOUT_USEC=")]
    assert extends and set(extends) == {"EXTEND_TIMEOUT_USEC=400000"}
    assert 2 <= len(extends) <= 6  # every 0.2 s for the first 1.0 s of the 2 s, then no more
    assert lines.index(extends[-1]) < lines.index("READY=1")


def test_a_stop_while_warming_up_exits_at_once_without_opening_the_camera(tmp_path):
    release = threading.Event()
    d, opened, _ = _daemon(tmp_path, lambda: release.wait(60))
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: d.http is not None, 20)
        d.request_stop("test")
        t.join(10)
        assert not t.is_alive() and result == [0]
    finally:
        release.set()
    assert not opened and d.status.snapshot()["state"] == "starting"


def test_a_failing_warm_up_still_starts_the_box(tmp_path):
    def broken():
        raise RuntimeError("no LLVM today")

    d, opened, truth = _daemon(tmp_path, broken)
    t, result = run_in_thread(d)
    t.join(60)
    assert result == [0] and opened and opened[0].state_at_first_read == "idle"
    assert d.tracker.shots_saved == len(truth) and d.warmup_report is None


# Run by the test in a second process, with the cache the first one filled: the real daemon on a
# finite synthetic table, then every molt kernel's compilations in this process.
SESSION = r"""
import json, logging, sys, tempfile
logging.basicConfig(level=logging.WARNING)
from appliance.config import parse_config
from appliance.daemon import Daemon
from appliance.daemon.warmup import kernel_stats
out = {"sessions": []}
for modality, paper in (("snooker", False), ("carom", True)):
    cfg = parse_config({"store": {"state_dir": tempfile.mkdtemp(), "min_free_bytes": 0},
                        "game": {"modality": modality}, "tracker": {"paper_faithful": paper},
                        "shot": {"insights": not paper},  # insights are the tracker's either way: once is enough
                        "source": {"url": f"synth:{modality}?shots=1&seed=2"}}, "test")
    d = Daemon(cfg, exit_at_end=True, install_signals=False, serve_http=False)
    assert d.run() == 0
    r = d.warmup_report
    now = {k: s.cache_hits + s.cache_misses for k, s in kernel_stats().items() if not k.startswith("molt_core.sim.")}
    late = {k: n - r.loads.get(k, 0) for k, n in now.items() if n > r.loads.get(k, 0)}
    out["sessions"].append({"modality": modality, "paper": paper, "saved": d.tracker.shots_saved,
                            "warm_failures": r.failures, "warmed": d.tracker.warmed, "late": late})
out["compiled"] = {k: s.cache_misses for k, s in kernel_stats().items()
                   if s.cache_misses and not k.startswith("molt_core.sim.")}
out["loaded"] = sum(s.cache_hits for s in kernel_stats().values())
print("RESULT " + json.dumps(out))
"""


@pytest.mark.slow
def test_after_molt_warmup_in_a_fresh_cache_a_shot_compiles_nothing(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"), PYTHONPATH=str(ROOT))
    env.pop("MOLT_CONFIG", None)
    warm = subprocess.run([sys.executable, "-m", "appliance", "warmup", "--simulator", "--config", "/dev/null"],
                          capture_output=True, text=True, env=env, cwd=str(tmp_path), timeout=1500)
    assert warm.returncode == 0, warm.stdout + warm.stderr[-3000:]
    line = warm.stdout.strip().splitlines()[-1]
    compiled = int(line.split(" kernel signatures compiled")[0].rsplit(" ", 1)[1])
    assert compiled > 20, line  # a cold cache: the warm-up really compiled
    assert str(tmp_path / "numba") in line and any((tmp_path / "numba").rglob("*.nbi"))

    run = subprocess.run([sys.executable, "-c", SESSION], capture_output=True, text=True, env=env, cwd=str(tmp_path),
                         timeout=1500)
    assert run.returncode == 0, run.stderr[-3000:]
    res = json.loads(next(ln for ln in run.stdout.splitlines() if ln.startswith("RESULT "))[7:])
    for s in res["sessions"]:
        assert s["saved"] == 1 and s["warm_failures"] == [] and s["warmed"], s
        assert s["late"] == {}, s  # no kernel was first loaded (let alone compiled) after the box armed
    # The daemon's own warm-up loaded the kernels (cache hits), and neither it nor the shots
    # (shipped and paper tracker, insights, X3D) compiled a single one.
    assert res["loaded"] > 10 and res["compiled"] == {}, res
