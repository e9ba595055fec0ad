"""The shot analysis on a budget (appliance.daemon.analysis, the tracking worker's finisher side,
ShotStore.update): a shot whose analysis runs over is stored at once, raw and marked partial,
and completed in place; no shot waits behind another's analysis; a crash mid-update loses
nothing. Real tracking worker and store, a slow analysis injected."""
import json
import os
import threading
import time

import pytest

from appliance.daemon.analysis import AnalysisJob, mark_analysis
from appliance.daemon.tracking import ShotCompleted, ShotSaved, TableFound, TrackingWorker, WarmedUp
from appliance.sources import Frame
from appliance.store import ShotStore
from appliance.store.record import ShotMeta, save_shot, update_shot
from molt_core.table import modality_preset
from tests.helpers.daemon_helpers import FakePipeline, draw, wait_for

MOD = modality_preset("carom")


def _frames(first, n, x0=300.0, dx=6.0):
    return [Frame(first + k, time.monotonic(), draw([(x0 + dx * k, 200.0), (500.0, 300.0)])) for k in range(n)]


class SlowAnalysis:
    """Finds one "rest" event per shot; the k-th analysis first waits for ``gates[k]`` (a
    threading.Event the test sets: an analysis that runs as long as the test wants)."""

    def __init__(self, gates=None, fail=()):
        self.gates, self.fail, self.calls = dict(gates or {}), set(fail), 0
        self.lock = threading.Lock()

    def __call__(self, shot, modality):
        with self.lock:
            k = self.calls
            self.calls += 1
        if k in self.gates:
            assert self.gates[k].wait(30.0)
        if k in self.fail:
            raise ValueError("analysis blew up")
        out = mark_analysis(shot, "x", 0)
        out.extra = dict(shot.extra, events=[{"type": "rest", "frame": int(shot.balls[0].frames[-1]), "t_s": 1.0,
                                              "balls": [shot.balls[0].id]}], summary={"shot": {"k": k}})
        return out, None


def _worker(tmp_path, analyse, budget_s):
    store = ShotStore(tmp_path / "state", min_free_bytes=0)
    w = TrackingWorker(FakePipeline, store, ring_frames=256, lossless=True, analyse=analyse, analysis_budget_s=budget_s)
    w.start()
    w.configure(MOD, 20.0, (640, 480))
    w.request_table(_frames(0, 1, dx=0.0)[0])
    return w, store


def _results(w, n, timeout=20.0):
    out = []
    while len(out) < n:
        res = wait_for(lambda: None if w.results.empty() else w.results.get(), timeout)
        if not isinstance(res, (TableFound, WarmedUp)):
            out.append((time.monotonic(), res))
    return out


def _shoot(w, first, n=10):
    moving = _frames(first + 1, n)
    w.start_shot([Frame(first, time.monotonic(), moving[0].image)])
    for f in moving:
        w.feed(f)
    now = time.monotonic()
    w.end_shot(ShotMeta(first, first + n, time.time() - 2, time.time(), declared_monotonic=now))
    return now


def _record(store, shot_id):
    return json.loads(store.file_path(shot_id, "shot.json").read_text())


def test_an_analysis_over_budget_stores_the_shot_raw_first_and_completes_it_in_place(tmp_path):
    gate = threading.Event()
    w, store = _worker(tmp_path, SlowAnalysis({0: gate}), budget_s=0.3)
    try:
        _shoot(w, 9)
        (_, saved), = _results(w, 1)                           # while the analysis is held
        assert isinstance(saved, ShotSaved) and saved.partial and w.analysing == 1
        rec = _record(store, saved.shot_id)
        assert rec["analysis"] == {"state": "partial", "revision": 1}
        assert "events" not in rec and rec["balls"][0]["track"]          # raw tracks, no events yet
        assert store.get(saved.shot_id)["analysis"] == "partial"
        gate.set()
        (_, done), = _results(w, 1)
        assert isinstance(done, ShotCompleted) and done.shot_id == saved.shot_id and done.state == "complete"
        rec = _record(store, saved.shot_id)
        assert rec["analysis"]["state"] == "complete" and rec["analysis"]["revision"] == 2
        assert rec["analysis"]["seconds"] > 0.0
        assert [e["type"] for e in rec["events"]] == ["rest"]
        meta = store.get(saved.shot_id)
        assert meta["analysis"] == "complete" and meta["revision"] == 2 and meta["summary"] == {"shot": {"k": 0}}
        assert [m["id"] for m in store.list(10)] == [saved.shot_id]          # the same shot, not a second one
        assert sorted(os.listdir(tmp_path / "state" / "tmp")) == []
        assert w.shots_partial == 1 and w.shots_completed == 1
        assert wait_for(lambda: w.idle, 5.0)
    finally:
        w.stop()
        w.join(5.0)
        store.close()


def test_no_shot_waits_behind_another_shots_analysis(tmp_path):
    gate = threading.Event()
    w, store = _worker(tmp_path, SlowAnalysis({0: gate}), budget_s=0.5)
    try:
        _shoot(w, 9)
        w.request_table(_frames(30, 1, dx=0.0)[0])
        _shoot(w, 40)
        got = _results(w, 2)
        gate.set()                                            # the first analysis ends only now
        got += _results(w, 1)
        kinds = [(type(r).__name__, getattr(r, "partial", None)) for _, r in got]
        # the first is stored partial; the second, analysed within its budget meanwhile, is
        # stored complete before the first's analysis ends; then the first is completed
        assert kinds == [("ShotSaved", True), ("ShotSaved", False), ("ShotCompleted", None)]
        first, second, done = (r for _, r in got)
        assert _record(store, second.shot_id)["analysis"]["state"] == "complete"
        assert done.shot_id == first.shot_id != second.shot_id
        assert _record(store, first.shot_id)["summary"] == {"shot": {"k": 0}}
        assert _record(store, second.shot_id)["summary"] == {"shot": {"k": 1}}
    finally:
        w.stop()
        w.join(5.0)
        store.close()


def test_a_failed_analysis_leaves_the_shot_stored_raw_and_marked(tmp_path):
    w, store = _worker(tmp_path, SlowAnalysis(fail={0}), budget_s=30.0)
    try:
        _shoot(w, 9)
        (_, saved), = _results(w, 1)
        assert isinstance(saved, ShotSaved) and not saved.partial
        rec = _record(store, saved.shot_id)
        assert rec["analysis"]["state"] == "failed" and "analysis blew up" in rec["analysis"]["error"]
        assert rec["balls"][0]["track"] and "events" not in rec
    finally:
        w.stop()
        w.join(5.0)
        store.close()


def test_budget_is_checked():
    with pytest.raises(ValueError, match="analysis_budget_s=-1"):
        TrackingWorker(FakePipeline, None, analyse=SlowAnalysis(), analysis_budget_s=-1)


def _stored(tmp_path):
    """A store holding one partial shot, and the (shot, meta) of its completed version."""
    from tests.helpers.daemon_helpers import FakePipeline as P
    store = ShotStore(tmp_path / "state", min_free_bytes=0)
    p = P(MOD, 20.0, (640, 480))
    frames = _frames(0, 6)
    p.prepare(frames[0].image)
    p.start(frames[0].image, 0)
    for f in frames[1:]:
        p.feed(f.image, f.index)
    raw = p.finish()
    meta = ShotMeta(0, 5, time.time() - 1, time.time())
    shot_id = save_shot(store, mark_analysis(raw, "partial", 1), MOD, meta)
    job = AnalysisJob(SlowAnalysis(), raw, MOD)
    assert job.wait(5.0)
    return store, shot_id, mark_analysis(job.result[0], "complete", 2), meta


def test_update_replaces_the_shot_in_place_and_keeps_its_pin(tmp_path):
    store, shot_id, done, meta = _stored(tmp_path)
    heard = []
    store.on_saved = heard.append
    store.pin(shot_id)
    version = store.version
    new = update_shot(store, shot_id, done, MOD, meta)
    assert new["analysis"] == "complete" and new["pinned"] is True and new["id"] == shot_id
    assert store.version != version and heard and heard[-1]["revision"] == 2
    assert _record(store, shot_id)["analysis"]["state"] == "complete"
    with pytest.raises(KeyError):
        update_shot(store, "20200101-000000-000", done, MOD, meta)
    with pytest.raises(ValueError, match="ShotStore.update"):
        store.update(shot_id, {"schema": "nope"}, "<X3D/>", b"\x89PNG\r\n\x1a\n")
    assert _record(store, shot_id)["analysis"]["state"] == "complete"
    store.close()


@pytest.mark.parametrize("crash_at", [1, 2])
def test_a_crash_in_the_middle_of_an_update_loses_nothing(tmp_path, monkeypatch, crash_at):
    """Power cut after the first rename (old version moved away, new one not yet in place) or
    before it (new version written, old in place): reopening the store shows one whole version,
    the new one when it was written whole, and no leftovers."""
    store, shot_id, done, meta = _stored(tmp_path)
    real = os.rename
    calls = []

    class PowerCut(BaseException):
        pass

    def cut(a, b):
        calls.append((a, b))
        if len(calls) == crash_at:
            raise PowerCut()
        real(a, b)

    monkeypatch.setattr(os, "rename", cut)
    with pytest.raises(PowerCut):
        update_shot(store, shot_id, done, MOD, meta)
    monkeypatch.setattr(os, "rename", real)
    store._index.close()
    if crash_at == 2:
        assert not (tmp_path / "state" / "shots" / shot_id).exists()   # the gap a power cut can hit
    again = ShotStore(tmp_path / "state", min_free_bytes=0)
    rec = _record(again, shot_id)
    assert rec["analysis"]["state"] == ("complete" if crash_at == 2 else "partial")
    assert again.get(shot_id)["analysis"] == rec["analysis"]["state"]
    assert [m["id"] for m in again.list(10)] == [shot_id]
    assert os.listdir(tmp_path / "state" / "tmp") == []
    again.close()


def test_the_daemon_lists_a_slow_shot_at_once_and_its_analysed_version_after(tmp_path):
    """The real daemon (scripted file source, stand-in pipeline, real uvicorn): the shot whose
    analysis is held is listed in the HTTP API as partial, with its raw shot file, and the same
    id turns complete with its events once the analysis is let go; the daemon, at the end of its
    file, waits for that analysis before it exits."""
    import httpx

    from appliance.daemon import Daemon
    from appliance.daemon.sdnotify import Notifier
    from tests.helpers.daemon_helpers import ScriptSource, make_config, run_in_thread, session_script

    script, _ = session_script(shots=1, still=120)
    gate = threading.Event()
    cfg = make_config(tmp_path, shot={"analysis_budget_s": 0.2})
    d = Daemon(cfg, notifier=Notifier(""), open_source=lambda url, rt: ScriptSource(script, pace_s=0.01),
               make_pipeline=FakePipeline, exit_at_end=True, install_signals=False, http_port=0,
               analyse=SlowAnalysis({0: gate}))
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: d.ready, 20)
        listed = wait_for(lambda: httpx.get(d.http_url + "/api/shots", timeout=5).json()["shots"], 30)
        sid = listed[0]["id"]
        assert listed[0]["analysis"] == "partial" and listed[0]["revision"] == 1
        raw = httpx.get(f"{d.http_url}/api/shots/{sid}/shot.json?rev=1", timeout=5).json()
        assert raw["analysis"]["state"] == "partial" and "events" not in raw
        gate.set()
        assert wait_for(lambda: httpx.get(f"{d.http_url}/api/shots/{sid}", timeout=5).json().get("analysis")
                        == "complete", 20)
        done = httpx.get(f"{d.http_url}/api/shots/{sid}/shot.json?rev=2", timeout=5).json()
        assert done["analysis"]["revision"] == 2 and [e["type"] for e in done["events"]] == ["rest"]
        assert [m["id"] for m in httpx.get(d.http_url + "/api/shots", timeout=5).json()["shots"]] == [sid]
    finally:
        gate.set()
        t.join(60)
    assert result == [0]


def test_shots_left_partial_by_a_crash_are_completed_when_the_worker_starts(tmp_path):
    store, shot_id, _, meta = _stored(tmp_path)
    store.pin(shot_id)
    store.close()
    again = ShotStore(tmp_path / "state", min_free_bytes=0)
    w = TrackingWorker(FakePipeline, again, ring_frames=16, lossless=True, analyse=SlowAnalysis())
    w.start()
    try:
        assert wait_for(lambda: w.shots_resumed == 1 and w.idle, 30.0)
        rec = _record(again, shot_id)
        assert rec["analysis"]["state"] == "complete" and rec["analysis"]["revision"] == 2
        assert [e["type"] for e in rec["events"]] == ["rest"]
        assert rec["start_frame"] == 0 and rec["end_frame"] == 5 and rec["quality"]["frames_tracked"] == 0
        got = again.get(shot_id)
        assert got["analysis"] == "complete" and got["pinned"] is True
    finally:
        w.stop()
        w.join(5.0)
        again.close()


def test_an_unfinished_analysis_gives_the_events_of_the_balls_analysed_so_far():
    """The real analysis (molt_core.insights through shot_analysis.analyse) held after its first
    ball: the job's events so far are that ball's (the strike), the finished job has them all."""
    from appliance.daemon.analysis import analyse
    from tests.helpers.insights_synth import aim, make_shot
    mod = modality_preset("blackball")
    placed = {"white": (500.0, 400.0), "red_1": (1300.0, 300.0), "yellow_1": (900.0, 800.0)}
    d = aim(placed["white"], placed["red_1"], (1854.0, 0.0), 28.5)
    shot, _ = make_shot(mod, placed, "white", tuple(d * 2500.0), roll_ratio=0.3, noise_px=0.4, seed=1)
    gate, first_done = threading.Event(), threading.Event()

    def held(s, m, progress):
        def report(bid, motion, info):
            progress(bid, motion, info)
            if bid == "white":
                first_done.set()
                assert gate.wait(30.0)
        return analyse(s, m, progress=report)

    held.reports_progress = True
    job = AnalysisJob(held, shot, mod)
    try:
        assert first_done.wait(30.0) and not job.done
        early = job.events_so_far()
        assert [e["type"] for e in early][:1] == ["strike"] and all(set(e["balls"]) <= {"white"} for e in early)
        partial = mark_analysis(shot, "partial", 1, events=early)
        assert partial.extra["events"] == early and "events" not in shot.extra
    finally:
        gate.set()
    assert job.wait(30.0) and job.error is None
    final = job.result[0].extra["events"]
    assert {e["type"] for e in final} >= {"strike", "collision"}
