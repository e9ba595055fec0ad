"""The phone viewer in Debian's headless chromium against a real uvicorn and a store of real shots.

Software WebGL (SwiftShader) is slow: the page gets real time to load X_ITE and the scene.
"""
import json
import os
import shutil
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from appliance.http.app import VENDOR_X_ITE
from tests.helpers.browser import Chromium, chromium_missing_reason
from tests.helpers.httpfixtures import serve

pytestmark = pytest.mark.browser

LOAD_S = 120.0
SCREENSHOT_DIR = os.environ.get("MOLT_SCREENSHOT_DIR")


def _skip_reason():
    reason = chromium_missing_reason()
    if reason is None and not (VENDOR_X_ITE / "x_ite.min.js").is_file():
        reason = f"X_ITE is not installed in {VENDOR_X_ITE} (run `make viewer`)"
    return reason


@pytest.fixture(scope="module")
def chromium():
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    c = Chromium()
    yield c
    c.close()


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    s = serve(tmp_path_factory.mktemp("viewer-store"), n_shots=3)
    s.store.pin(s.ids[0])
    yield s
    s.server.stop()


def _keep_fresh(served):
    # The camera is delivering frames (healthz and the banner read this).
    served.status.update(camera_connected=True, last_frame_monotonic=time.monotonic() + 3600.0)


def _positions_via_x_ite(page, ids):
    js = ("(() => { const s = X3D.getBrowser('#scene').currentScene; const out = {};"
          f" for (const id of {json.dumps(ids)}) {{"
          "   let n = null; try { n = s.getNamedNode('ball_' + id.replace(/[^A-Za-z0-9_]/g, '_')); } catch (e) {}"
          "   if (n) { const t = n.translation; out[id] = [t.x, t.y, t.z]; } }"
          " return out; })()")
    return page.evaluate(js)


def _save_screenshot(page, tmp_path, name, full_page=False):
    path = page.screenshot(tmp_path / name, full_page=full_page)
    if SCREENSHOT_DIR:
        Path(SCREENSHOT_DIR).mkdir(parents=True, exist_ok=True)
        shutil.copy(str(path), str(Path(SCREENSHOT_DIR) / name))
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] > 300 and img.std() > 10  # a real picture, not a blank page
    return img


def test_viewer_loads_scene_and_balls_move(chromium, served, tmp_path):
    _keep_fresh(served)
    sid = served.ids[1]  # the snooker shot: many balls, pots, events and a summary
    shot = served.shots[1][0]
    ids = [b["id"] for b in shot["balls"]]
    page = chromium.new_page()
    try:
        page.navigate(f"{served.url}/shots/{sid}")
        page.wait_for("window.moltViewer && window.moltViewer.ready", LOAD_S)
        assert page.evaluate("moltViewer.shotId") == sid
        assert page.evaluate("moltViewer.errors") == []
        # Every ball of shot.json is in the X3D scene, read back through X_ITE's scripting API.
        start = _positions_via_x_ite(page, ids)
        assert sorted(start) == sorted(ids)
        # Played: positions at two times differ (and the viewer's own read-back agrees).
        page.evaluate("document.getElementById('play').click()")
        page.wait_for("moltViewer.playing && moltViewer.time > 0.8", 60)
        page.evaluate("document.getElementById('play').click()")  # pause
        later = _positions_via_x_ite(page, ids)
        moved = [i for i in ids if np.hypot(later[i][0] - start[i][0], later[i][2] - start[i][2]) > 0.005]
        assert moved, (start, later)
        assert page.evaluate("moltViewer.playing") is False
        # Scrubbing to the end puts the balls where shot.json ends them (metres, X3D x = table x).
        page.evaluate("(() => { const s = document.getElementById('scrub'); s.value = '1000';"
                      " s.dispatchEvent(new Event('input')); })()")
        page.pump(1.0)
        end = _positions_via_x_ite(page, ids)
        for b in shot["balls"]:
            last = b["track"][-1]
            if last["state"] == "on_table":
                assert abs(end[b["id"]][0] - last["x_mm"] / 1000) < 0.03, b["id"]
                assert abs(end[b["id"]][2] - last["y_mm"] / 1000) < 0.03, b["id"]
        # Speed and views.
        page.evaluate("(() => { const s = document.getElementById('speed'); s.value = '0.25';"
                      " s.dispatchEvent(new Event('change')); })()")
        assert page.evaluate("moltViewer.speed") == 0.25
        page.evaluate("document.getElementById('view-player').click()")
        page.wait_for("X3D.getBrowser('#scene').currentScene.getNamedNode('view_player').isBound", 30)
        page.evaluate("document.getElementById('view-top').click()")
        page.wait_for("X3D.getBrowser('#scene').currentScene.getNamedNode('view_top').isBound", 30)
        # The 2D panels: a path per moving ball, a row per ball, potted ones, events, history.
        assert page.evaluate("document.querySelectorAll('#paths polyline').length") >= 1
        assert page.evaluate("document.querySelectorAll('#balls tbody tr').length") == len(ids)
        n_potted = sum(1 for b in shot["balls"] if any(p["state"] == "potted" for p in b["track"]))
        assert page.evaluate("document.querySelectorAll('#balls td.potted').length") == n_potted
        if shot.get("events"):
            assert page.evaluate("document.getElementById('events-panel').hidden") is False
            assert page.evaluate("document.querySelectorAll('#events li').length") == len(shot["events"])
        if isinstance(shot.get("summary"), dict) and shot["summary"].get("cue_ball"):
            labels = page.evaluate("Array.from(document.querySelectorAll('#summary dt')).map(d => d.textContent)")
            assert "Cue ball" in labels
        assert page.evaluate("document.querySelectorAll('#history li').length") == 3
        pinned = page.evaluate("Array.from(document.querySelectorAll('#history li')).filter("
                               "li => li.querySelector('.pin')).map(li => li.dataset.id)")
        assert pinned == [served.ids[0]]
        page.evaluate("document.getElementById('view-player').click()")
        page.pump(1.5)
        _save_screenshot(page, tmp_path, "viewer-shot.png")
        _save_screenshot(page, tmp_path, "viewer-shot-full.png", full_page=True)
        page.pump(0.5)
        assert page.console_errors == []
        outside = [u for u in page.requests if not u.startswith((served.url, "data:", "blob:"))]
        assert outside == []
    finally:
        page.close()


def test_new_shot_appears_without_reload(chromium, served, tmp_path):
    _keep_fresh(served)
    page = chromium.new_page()
    try:
        page.navigate(served.url + "/")
        page.wait_for("window.moltViewer && window.moltViewer.ready", LOAD_S)
        newest = served.store.latest()["id"]
        assert page.evaluate("moltViewer.shotId") == newest
        page.evaluate("window.__sameDocument = 'yes'; moltViewer.loads")
        loads = page.evaluate("moltViewer.loads")
        d, x, p, _ = served.shots[0]
        new_id = served.store.save(d, x, p)
        page.wait_for(f"moltViewer.shotId === {json.dumps(new_id)} && moltViewer.ready", LOAD_S)
        assert page.evaluate("window.__sameDocument") == "yes"  # no reload happened
        assert page.evaluate("moltViewer.loads") == loads + 1
        page.wait_for(f"document.querySelector('#history li').dataset.id === {json.dumps(new_id)}", 30)
        assert page.evaluate("document.querySelectorAll('#history li').length") == 4
        assert page.evaluate("moltViewer.playing || moltViewer.time > 0")  # it plays by itself
        _save_screenshot(page, tmp_path, "viewer-new-shot.png")
        assert page.console_errors == []
    finally:
        page.close()


def test_says_no_shot_yet_and_camera_off(chromium, tmp_path):
    s = serve(tmp_path, n_shots=0)
    try:
        s.status.update(camera_connected=True, last_frame_monotonic=time.monotonic() + 3600.0)
        page = chromium.new_page()
        try:
            page.navigate(s.url + "/")
            page.wait_for("document.getElementById('banner-text').textContent.includes('No shot has been played yet')",
                          LOAD_S)
            assert page.evaluate("document.getElementById('stage-message').hidden") is False
            s.status.update(camera_connected=False, last_frame_monotonic=None)
            page.navigate(s.url + "/")
            page.wait_for("document.getElementById('banner-text').textContent.includes('camera is off')", LOAD_S)
            assert page.evaluate("document.getElementById('banner').className").endswith("bad")
            _save_screenshot(page, tmp_path, "viewer-camera-off.png")
            assert page.console_errors == []
        finally:
            page.close()
    finally:
        s.server.stop()


def test_a_shot_stored_partial_shows_at_once_and_its_completed_version_after(chromium, served, tmp_path):
    """A shot stored before its analysis ended (no events, analysis partial) is shown at once,
    marked as being analysed; completed in place (ShotStore.update, same id), the page shows
    the analysed version without a reload."""
    _keep_fresh(served)
    d, x, p, _ = served.shots[1]                  # the snooker shot: events and a summary
    assert d.get("events")
    partial = {k: v for k, v in d.items() if k not in ("events", "summary")}
    partial["analysis"] = {"state": "partial", "revision": 1}
    page = chromium.new_page()
    try:
        page.navigate(served.url + "/")
        page.wait_for("window.moltViewer && window.moltViewer.ready", LOAD_S)
        page.evaluate("window.__sameDocument = 'yes'")
        sid = served.store.save(partial, x, p)
        page.wait_for(f"moltViewer.shotId === {json.dumps(sid)} && moltViewer.ready", LOAD_S)
        assert page.evaluate("moltViewer.revision") == 1
        assert "analysing" in page.evaluate("document.getElementById('shot-info').textContent")
        assert page.evaluate("document.getElementById('events-panel').hidden") is True
        served.store.update(sid, dict(d, analysis={"state": "complete", "revision": 2}), x, p)
        page.wait_for("moltViewer.revision === 2 && moltViewer.ready", LOAD_S)
        assert page.evaluate("window.__sameDocument") == "yes"
        assert page.evaluate("moltViewer.shotId") == sid
        assert "analysing" not in page.evaluate("document.getElementById('shot-info').textContent")
        assert page.evaluate("document.getElementById('events-panel').hidden") is False
        assert page.evaluate("document.getElementById('events').children.length") == len(d["events"])
        _save_screenshot(page, tmp_path, "viewer-completed-shot.png")
        assert page.console_errors == []
    finally:
        page.close()


def test_reconnects_after_a_refused_stream_and_catches_up(chromium, tmp_path):
    """A stream refused with 503 is closed for good by EventSource: the viewer reopens it with
    backoff and, once back, shows the shot it missed."""
    import httpx
    s = serve(tmp_path, n_shots=2, http_extra={"max_event_streams_per_client": 1})
    try:
        _keep_fresh(s)
        with httpx.Client(timeout=30) as c, c.stream("GET", s.url + "/api/events") as held:
            lines = held.iter_lines()          # holds 127.0.0.1's one slot: the page's stream is refused
            assert next(lines) == "retry: 3000"
            page = chromium.new_page()
            try:
                page.navigate(s.url + "/")
                page.wait_for("window.moltViewer && window.moltViewer.ready", LOAD_S)
                page.wait_for("moltViewer.eventsReconnects >= 1", 60)
                d, x, p, _ = s.shots[0]
                missed = s.store.save(d, x, p)
                held.close()
                page.wait_for("moltViewer.events.readyState === EventSource.OPEN", 90)
                page.wait_for(f"moltViewer.shotId === {json.dumps(missed)} && moltViewer.ready", LOAD_S)
                assert not page.evaluate("document.getElementById('banner').className").endswith("bad")
            finally:
                page.close()
    finally:
        s.server.stop()


def test_says_starting_until_the_box_is_warm(chromium, tmp_path):
    s = serve(tmp_path, n_shots=0)
    try:
        s.status.update(state="starting", camera_connected=False, last_frame_monotonic=None)
        page = chromium.new_page()
        try:
            page.navigate(s.url + "/")
            page.wait_for("document.getElementById('banner-text').textContent.includes('The box is starting up')",
                          LOAD_S)
            assert page.evaluate("document.getElementById('banner').className").endswith("info")
            # Warm: the daemon says idle and the camera delivers; the page follows without a reload.
            s.status.update(state="idle", camera_connected=True, last_frame_monotonic=time.monotonic() + 3600.0)
            page.wait_for("document.getElementById('banner-text').textContent.includes('No shot has been played yet')",
                          LOAD_S)
            assert page.console_errors == []
        finally:
            page.close()
    finally:
        s.server.stop()


def test_a_shot_cut_at_the_limit_says_so_in_the_viewer_and_the_history(chromium, served, tmp_path):
    """A shot stored cut at ``[shot] max_shot_s`` (end_reason max_duration, a ``cut`` block in
    shot.json): the shot's line under the title and its history entry say it was cut there."""
    _keep_fresh(served)
    d, x, p, _ = served.shots[0]
    cut = dict(d, end_reason="max_duration", cut={"limit_s": 60.0, "at_frame": d.get("end_frame", 0), "reason": "x"})
    page = chromium.new_page()
    try:
        page.navigate(served.url + "/")
        page.wait_for("window.moltViewer && window.moltViewer.ready", LOAD_S)
        sid = served.store.save(cut, x, p)
        page.wait_for(f"moltViewer.shotId === {json.dumps(sid)} && moltViewer.ready", LOAD_S)
        assert "cut at the 60 s limit" in page.evaluate("document.getElementById('shot-info').textContent")
        item = f"document.querySelector('#history li[data-id={json.dumps(sid)}]')"
        page.wait_for(f"{item} !== null", LOAD_S)
        assert "cut at the 60 s limit" in page.evaluate(f"{item}.textContent")
        others = page.evaluate("Array.from(document.querySelectorAll('#history li')).map(l => l.textContent)")
        assert sum("cut at" in t for t in others) == 1   # only the cut shot says so
        assert page.console_errors == []
    finally:
        page.close()
