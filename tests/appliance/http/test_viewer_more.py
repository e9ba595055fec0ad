"""The viewer's newer parts in Debian's headless chromium on a phone-sized window (412 x 915),
against a real uvicorn and a store of real shots (simulated, tracked by the real pipeline, with
the pockets and ball radii the box writes): pockets and event marks on the 2D view, the smoothed
figures and the speed plot, frame step, loop, trails, fullscreen, aria-valuetext, share and the
box's QR code (decoded back from a screenshot), pin and delete with the admin token, the "shot is
gone" page, the web app manifest and its icons, and reduced motion.

Screenshots are kept in bench-results/viewer-screenshots/ (git-ignored) and the test's tmp folder.
"""
import json
import shutil
import time
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest

from appliance.config import parse_config
from appliance.http import ServerThread, create_app
from appliance.state import Controller, EventBus, Status
from appliance.store import ShotStore
from appliance.store.table_facts import add_table_facts
from molt_core.table import modality_preset
from tests.helpers.browser import Chromium, chromium_missing_reason
from tests.helpers.shotfactory import standard_shot

pytestmark = pytest.mark.browser

LOAD_S = 120.0
TOKEN = "viewer-admin-token-0123456789"
KEEP = Path(__file__).resolve().parents[3] / "bench-results" / "viewer-screenshots"


@pytest.fixture(scope="module")
def chromium():
    reason = chromium_missing_reason()
    if reason:
        pytest.skip(reason)
    c = Chromium()
    yield c
    c.close()


class Served:
    pass


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    """A store with the standard carom and snooker shots as the box saves them (pockets, radii)."""
    s = Served()
    s.store = ShotStore(tmp_path_factory.mktemp("viewer-more"), min_free_bytes=0)
    s.shots, s.ids = [], []
    for k in range(2):
        d, x, p, _ = standard_shot(k)
        d = add_table_facts(json.loads(json.dumps(d)), modality_preset(d["modality"]))
        s.shots.append(d)
        s.ids.append(s.store.save(d, x, p, created_at=1_700_000_000.0 + k))
    s.status = Status(EventBus(), camera_connected=True, last_frame_monotonic=time.monotonic() + 3600.0,
                      modality="snooker")
    app = create_app(s.store, s.status, parse_config({"http": {"admin_token": TOKEN}}, "<test>"),
                     controller=Controller(s.store, s.status), bus=s.status._bus)
    s.server = ServerThread(app).start()
    s.url = s.server.url
    # The worktree's vendor folder may be a link the static files refuse: then X_ITE is not served
    # and the page says so (these tests are about the 2D parts and the controls either way).
    s.x_ite = httpx.get(s.url + "/static/vendor/x_ite/x_ite.min.js", timeout=30).status_code == 200
    yield s
    s.server.stop()
    s.store.close()


def _errors(page, served):
    return [e for e in page.console_errors if served.x_ite or "x_ite" not in e and "404" not in e]


def _shot_png(page, tmp_path, name, show=None):
    if show:  # the part the picture is about, in view
        page.evaluate(f"document.getElementById({json.dumps(show)}).scrollIntoView({{block: 'center'}})")
        page.pump(0.3)
    path = page.screenshot(tmp_path / name)
    KEEP.mkdir(parents=True, exist_ok=True)
    shutil.copy(str(path), str(KEEP / name))
    img = cv2.imread(str(path))
    assert img is not None and img.shape[1] == 412 and img.std() > 10
    return img


def _phone(page):
    # a phone's viewport: headless chromium's window is never narrower than 500 px
    page.call("Emulation.setDeviceMetricsOverride", width=412, height=915, deviceScaleFactor=1, mobile=True)
    return page


def _tap(page, element_id):
    x, y = page.evaluate(f"(() => {{ const b = document.getElementById({json.dumps(element_id)});"
                         " b.scrollIntoView({block: 'center'}); const r = b.getBoundingClientRect();"
                         " return [r.left + r.width / 2, r.top + r.height / 2]; })()")
    for kind in ("mousePressed", "mouseReleased"):
        page.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)


def _close(page):
    # close the tab itself, not only the DevTools link: an open tab keeps its event stream, and
    # chromium allows six connections to one host in all
    try:
        page.call("Page.close", timeout_s=10)
    except (RuntimeError, TimeoutError, ConnectionError):
        pass
    page.close()


def _open(page, url):
    page.navigate(url)
    page.wait_for("window.moltViewer && window.moltViewer.ready", LOAD_S)


def test_2d_view_figures_and_speed_plot(chromium, served, tmp_path):
    shot, sid = served.shots[1], served.ids[1]  # snooker: pockets, pots, events
    page = _phone(chromium.new_page())
    try:
        _open(page, f"{served.url}/shots/{sid}")
        # pockets from baize.pockets, under the paths, at their size
        pockets = page.evaluate("Array.from(document.querySelectorAll('#paths .pocket')).map(c =>"
                                " [+c.getAttribute('cx'), +c.getAttribute('cy'), +c.getAttribute('r')])")
        assert pockets == [[p["x_mm"], p["y_mm"], p["radius_mm"]] for p in shot["baize"]["pockets"]]
        # every event with a place gets its mark: contact points, cushion hits, pots, the strike
        want = sorted((e["type"], e["frame"]) for e in shot["events"]
                      if e["type"] in ("collision", "cushion", "pot", "strike") and e.get("x_mm") is not None)
        got = page.evaluate("Array.from(document.querySelectorAll('#paths .mark')).map(m =>"
                            " [m.getAttribute('class').split(' ')[1], +m.dataset.frame])")
        kinds = {"contact": "collision"}
        assert sorted((kinds.get(k, k), f) for k, f in got) == want and want
        radii = page.evaluate("Array.from(document.querySelectorAll('#paths circle.ball')).map(c => +c.getAttribute('r'))")
        assert set(radii) == {25.5}
        # travelled: the summary's smoothed distance; top speed: its peak
        rows = page.evaluate("Object.fromEntries(Array.from(document.querySelectorAll('#balls tbody tr')).map(tr =>"
                             " [tr.dataset.ball, Array.from(tr.cells).map(c => c.textContent)]))")
        figs = shot["summary"]["balls"]
        for bid, cells in rows.items():
            assert cells[1] == f"{figs[bid]['distance_mm'] / 1000:.2f} m", (bid, cells)
            peak = figs[bid]["peak_speed_m_s"]
            assert cells[2] == ("\u2013" if not peak else f"{peak:.2f} m/s"), (bid, cells)
        # speed over time: the cue ball's, then a picked ball's beside it
        cue = shot["summary"]["cue_ball"]
        assert page.evaluate("document.getElementById('speed-panel').hidden") is False
        assert page.evaluate("Array.from(document.querySelectorAll('#speed-plot polyline')).map(p => p.dataset.ball)") == [cue]
        n_points = page.evaluate("document.querySelector('#speed-plot polyline').getAttribute('points').split(' ').length")
        assert n_points == len(figs[cue]["speed_m_s"])
        other = next(b for b, f in figs.items() if b != cue and f.get("speed_m_s"))
        page.evaluate(f"document.querySelector('#balls tr[data-ball={json.dumps(other)}]').click()")
        assert page.evaluate("Array.from(document.querySelectorAll('#speed-plot polyline')).map(p => p.dataset.ball)") == [cue, other]
        assert page.evaluate(f"document.querySelector('#balls tr[data-ball={json.dumps(other)}]').getAttribute('aria-selected')") == "true"
        _shot_png(page, tmp_path, "more-2d-and-speed.png")
        page.evaluate("document.getElementById('speed-panel').scrollIntoView()")
        page.pump(0.3)
        _shot_png(page, tmp_path, "more-speed-plot.png")
        assert _errors(page, served) == []
    finally:
        _close(page)


def test_frame_step_loop_trails_fullscreen_and_valuetext(chromium, served, tmp_path):
    shot, sid = served.shots[1], served.ids[1]
    fps = shot["fps"]
    page = _phone(chromium.new_page())
    try:
        _open(page, f"{served.url}/shots/{sid}")
        page.evaluate("document.getElementById('frame-fwd').click(); document.getElementById('frame-fwd').click()")
        assert page.evaluate("moltViewer.time") == pytest.approx(2 / fps)
        first = min(b["track"][0]["frame"] for b in shot["balls"])
        text = page.evaluate("document.getElementById('scrub').getAttribute('aria-valuetext')")
        assert text.startswith(f"{2 / fps:.1f} of ") and text.endswith(f"frame {first + 2}")
        page.evaluate("document.getElementById('frame-back').click()")
        assert page.evaluate("moltViewer.time") == pytest.approx(1 / fps)
        # the keyboard: '.' forward, ',' back
        page.call("Input.dispatchKeyEvent", type="keyDown", key=".", text=".")
        page.call("Input.dispatchKeyEvent", type="keyUp", key=".")
        assert page.evaluate("moltViewer.time") == pytest.approx(2 / fps)
        # trails: the last second of each moving ball behind it
        page.evaluate("document.getElementById('trails').click(); moltViewer.seek(moltViewer.duration / 3)")
        assert page.evaluate("document.getElementById('trails').getAttribute('aria-pressed')") == "true"
        assert page.evaluate("document.querySelectorAll('#paths g.trails polyline').length") >= 1
        _shot_png(page, tmp_path, "more-trails.png", show="paths")
        page.evaluate("document.getElementById('trails').click()")
        assert page.evaluate("document.querySelectorAll('#paths g.trails').length") == 0
        # loop: past the end the replay starts again instead of stopping
        page.evaluate("document.getElementById('loop').click(); document.getElementById('speed').value = '2';"
                      " document.getElementById('speed').dispatchEvent(new Event('change'));"
                      " moltViewer.seek(moltViewer.duration - 0.1); moltViewer.setPlaying(true)")
        loops = page.evaluate("moltViewer.loops || 0")
        page.wait_for(f"(moltViewer.loops || 0) > {loops}", 60)
        page.pump(0.5)
        assert page.evaluate("moltViewer.playing") is True
        page.evaluate("moltViewer.setPlaying(false)")
        # fullscreen for the 3D stage, where the browser allows it
        if page.evaluate("document.fullscreenEnabled"):
            _tap(page, "fullscreen")  # a real tap: fullscreen needs a user gesture
            page.wait_for("document.fullscreenElement && document.fullscreenElement.id === 'stage'", 10)
            page.evaluate("document.exitFullscreen()")
            page.wait_for("!document.fullscreenElement", 10)
        else:
            assert page.evaluate("document.getElementById('fullscreen').hidden") is True
        assert _errors(page, served) == []
    finally:
        _close(page)


def test_share_copies_the_link_and_the_qr_code_reads_back(chromium, served, tmp_path):
    sid = served.ids[1]
    page = _phone(chromium.new_page())
    try:
        _open(page, f"{served.url}/shots/{sid}")
        page.evaluate("document.getElementById('share').click()")
        page.wait_for("document.getElementById('share-status').textContent.length > 0", 10)
        url = f"{served.url}/shots/{sid}"
        assert page.evaluate("moltViewer.lastShared") == url
        assert url in page.evaluate("document.getElementById('share-status').textContent")
        page.evaluate("document.getElementById('qr-toggle').click()")
        page.wait_for("document.getElementById('qr-img').complete && document.getElementById('qr-img').naturalWidth > 0", 20)
        page.evaluate("document.getElementById('qr').scrollIntoView({block: 'center'})")
        page.pump(0.3)
        img = _shot_png(page, tmp_path, "more-share-qr.png")
        box = page.evaluate("(() => { const r = document.getElementById('qr-img').getBoundingClientRect();"
                            " return [r.left, r.top, r.right, r.bottom].map(Math.round); })()")
        x0, y0, x1, y1 = box
        crop = img[max(0, y0 - 10):y1 + 10, max(0, x0 - 10):x1 + 10]
        assert crop.shape[0] > 150 and crop.shape[1] > 150, box
        decoded, _, _ = cv2.QRCodeDetector().detectAndDecode(crop)
        assert decoded == url
        hrefs = page.evaluate("['dl-csv', 'dl-png', 'dl-svg', 'dl-json'].map(i => document.getElementById(i).getAttribute('href'))")
        assert hrefs == [f"/api/shots/{sid}/{n}" for n in ("tracks.csv", "trajectory.png", "trajectory.svg", "shot.json")]
        for h in hrefs:
            assert httpx.get(served.url + h, timeout=30).status_code == 200
        assert _errors(page, served) == []
    finally:
        _close(page)


def test_pin_and_delete_with_the_admin_token(chromium, served, tmp_path):
    d, x, p, _ = standard_shot(0)
    sid = served.store.save(d, x, p, created_at=1_700_000_100.0)
    page = _phone(chromium.new_page())
    try:
        _open(page, f"{served.url}/shots/{sid}")
        assert page.evaluate("document.getElementById('admin').hidden") is False
        assert page.evaluate("document.getElementById('admin-actions').hidden") is True
        page.evaluate("document.getElementById('admin-token').value = 'wrong-token-but-long-enough';"
                      " document.getElementById('admin-form').requestSubmit()")
        page.evaluate("document.getElementById('pin').click()")
        page.wait_for("document.getElementById('admin-status').textContent.includes('refused')", 20)
        assert page.evaluate("document.getElementById('admin-form').hidden") is False  # asked again
        assert served.store.get(sid)["pinned"] is False
        page.evaluate(f"document.getElementById('admin-token').value = {json.dumps(TOKEN)};"
                      " document.getElementById('admin-form').requestSubmit()")
        page.evaluate("document.getElementById('pin').click()")
        page.wait_for("document.getElementById('admin-status').textContent.startsWith('Pinned')", 20)
        assert served.store.get(sid)["pinned"] is True
        assert page.evaluate("document.getElementById('shot-info').textContent").endswith("\u2605 pinned")
        _shot_png(page, tmp_path, "more-admin.png", show="share-panel")
        page.evaluate("document.getElementById('pin').click()")
        page.wait_for("document.getElementById('admin-status').textContent.startsWith('Unpinned')", 20)
        assert served.store.get(sid)["pinned"] is False
        page.evaluate("document.getElementById('delete').click()")
        assert page.evaluate("document.getElementById('delete').textContent") == "Really delete?"
        assert sid in {m["id"] for m in served.store.list(limit=50)}
        page.evaluate("document.getElementById('delete').click()")
        page.wait_for("location.pathname === '/'", 20)
        with pytest.raises(KeyError):
            served.store.get(sid)
    finally:
        _close(page)


def test_gone_page_manifest_icons_and_carom_block(chromium, served, tmp_path):
    page = _phone(chromium.new_page())
    try:
        page.navigate(f"{served.url}/shots/20991231-235959-999")
        page.wait_for("document.readyState === 'complete'", 30)
        assert page.evaluate("document.querySelector('h1').textContent") == "This shot is gone"
        assert page.evaluate("document.querySelector('a.button').getAttribute('href')") == "/"
        _shot_png(page, tmp_path, "more-gone.png")
        _open(page, f"{served.url}/shots/{served.ids[0]}")
        manifest = page.call("Page.getAppManifest")
        assert manifest.get("errors") == [], manifest.get("errors")
        data = json.loads(manifest["data"])
        assert data["start_url"] == "/" and data["display"] == "standalone"
        for icon in data["icons"]:
            r = httpx.get(served.url + icon["src"], timeout=30)
            assert r.status_code == 200 and r.headers["content-type"] == icon["type"], icon
            if icon["type"] == "image/png":
                w, h = (int(v) for v in icon["sizes"].split("x"))
                assert cv2.imdecode(np.frombuffer(r.content, np.uint8), cv2.IMREAD_COLOR).shape[:2] == (h, w)
        carom = served.shots[0]["summary"].get("carom")
        assert carom is not None, "the standard carom shot has a carom reading"
        assert page.evaluate("document.getElementById('carom').hidden") is False
        facts = page.evaluate("Object.fromEntries(Array.from(document.querySelectorAll('#carom-facts dt')).map(dt =>"
                              " [dt.textContent, dt.nextElementSibling.textContent]))")
        assert facts["Point"] == ("made" if carom["point_made"] else "not made")
        assert facts["Cue ball cushions"] == str(carom["cue_cushions"])
        _shot_png(page, tmp_path, "more-carom.png", show="carom")
    finally:
        _close(page)


def test_reduced_motion_does_not_autoplay_a_new_shot(chromium, served):
    page = _phone(chromium.new_page())
    try:
        page.call("Emulation.setEmulatedMedia", features=[{"name": "prefers-reduced-motion", "value": "reduce"}])
        _open(page, served.url + "/")
        assert page.evaluate("moltViewer.reducedMotion") is True
        d, x, p, _ = standard_shot(0)
        new_id = served.store.save(d, x, p)
        page.wait_for(f"moltViewer.shotId === {json.dumps(new_id)} && moltViewer.ready", LOAD_S)
        page.pump(1.0)
        assert page.evaluate("moltViewer.playing") is False and page.evaluate("moltViewer.time") == 0
    finally:
        _close(page)
