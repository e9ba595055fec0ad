"""/docs: Swagger UI served by the box itself over its own OpenAPI, in headless chromium; or,
when `make viewer` has not installed it, a page that says so (503) rather than a CDN."""
import time

import httpx
import pytest

from appliance.config import parse_config
from appliance.http import ServerThread, create_app
from appliance.http.app import VENDOR_SWAGGER
from appliance.state import EventBus, Status
from appliance.store import ShotStore
from tests.helpers.browser import Chromium, chromium_missing_reason


@pytest.fixture(scope="module")
def url(tmp_path_factory):
    store = ShotStore(tmp_path_factory.mktemp("docs"), min_free_bytes=0)
    status = Status(EventBus(), camera_connected=True, last_frame_monotonic=time.monotonic() + 3600.0)
    app = create_app(store, status, parse_config({"http": {"admin_token": "docs-admin-token-0123456789"}}, "<t>"))
    server = ServerThread(app).start()
    yield server.url
    server.stop()
    store.close()


def _installed(url):
    return httpx.get(url + "/static/vendor/swagger-ui/swagger-ui-bundle.js", timeout=30).status_code == 200


def test_docs_page_or_a_plain_word_why_not(url):
    r = httpx.get(url + "/docs", timeout=30)
    assert r.headers["content-type"].startswith("text/html")
    if (VENDOR_SWAGGER / "swagger-ui-bundle.js").is_file():
        assert r.status_code == 200 and "/static/vendor/swagger-ui/swagger-ui-bundle.js" in r.text
        assert "http" not in r.text.replace("http-equiv", "")  # nothing from outside
    else:
        assert r.status_code == 503 and "make viewer" in r.text and "/api/openapi.json" in r.text


@pytest.mark.browser
def test_swagger_ui_renders_every_operation_from_the_box(url, tmp_path):
    reason = chromium_missing_reason()
    if reason:
        pytest.skip(reason)
    if not _installed(url):
        pytest.skip(f"Swagger UI is not served from {VENDOR_SWAGGER} (run `make viewer`)")
    doc = httpx.get(url + "/api/openapi.json", timeout=30).json()
    n_ops = sum(len(ops) for ops in doc["paths"].values())
    c = Chromium()
    try:
        page = c.new_page()
        page.call("Emulation.setDeviceMetricsOverride", width=412, height=915, deviceScaleFactor=1, mobile=True)
        page.navigate(url + "/docs")
        page.wait_for("window.moltDocsReady === true", 120)
        page.wait_for(f"document.querySelectorAll('.opblock').length === {n_ops}", 60)
        # the admin routes carry the lock of their bearer security; the Authorize dialog offers it
        locked = page.evaluate("Array.from(document.querySelectorAll('.opblock')).filter(o =>"
                               " o.querySelector('.authorization__btn')).map(o =>"
                               " o.querySelector('.opblock-summary-path').getAttribute('data-path'))")
        assert sorted(locked) == sorted(p for p, ops in doc["paths"].items() if p.startswith("/api/admin/")
                                        for _ in ops)
        page.screenshot(tmp_path / "docs.png")
        outside = [u for u in page.requests if not u.startswith((url, "data:", "blob:"))]
        assert outside == [] and page.console_errors == []
        page.call("Page.close", timeout_s=10)
        page.close()
    finally:
        c.close()
