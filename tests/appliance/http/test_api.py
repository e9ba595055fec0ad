"""The read-only HTTP API under a real uvicorn on 127.0.0.1, over a store of real shots."""
import gzip
import json
import re
import time

import httpx
import pytest

from appliance.bench.http_load import run_load
from appliance.http.app import VENDOR_X_ITE
from tests.helpers.httpfixtures import raw_get, serve


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    s = serve(tmp_path_factory.mktemp("http-store"), n_shots=3)
    yield s
    s.server.stop()


@pytest.fixture()
def client(served):
    with httpx.Client(base_url=served.url, timeout=20) as c:
        yield c


def _is_json_error(r):
    assert r.headers["content-type"].startswith("application/json"), r.headers
    body = r.json()
    assert isinstance(body.get("error"), str) and body["error"]
    assert "Traceback" not in r.text and 'File "' not in r.text
    return body["error"]


def test_viewer_pages(client, served):
    r = client.get("/")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "<x3d-canvas" in r.text and "/static/vendor/x_ite/x_ite.min.js" in r.text
    assert "http://" not in r.text.replace('xmlns="http://www.w3.org/2000/svg"', "")  # nothing from outside
    assert "default-src 'self'" in r.headers["content-security-policy"]
    assert client.get(f"/shots/{served.ids[0]}").status_code == 200
    assert client.head("/").status_code == 200
    # a link to a shot that is no longer there (or never was) is a page saying so, not JSON
    for gone in ("/shots/20991231-235959-999", "/shots/not-an-id"):
        r = client.get(gone)
        assert r.status_code == 404 and r.headers["content-type"].startswith("text/html")
        assert "This shot is gone" in r.text and 'href="/"' in r.text


def test_list_newest_first_and_paging(client, served):
    r = client.get("/api/shots")
    assert r.status_code == 200
    listed = [m["id"] for m in r.json()["shots"]]
    assert listed == served.ids[::-1]
    p1 = client.get("/api/shots", params={"limit": 2}).json()
    assert [m["id"] for m in p1["shots"]] == served.ids[:0:-1] and p1["next_before"] == served.ids[1]
    p2 = client.get("/api/shots", params={"limit": 2, "before": p1["next_before"]}).json()
    assert [m["id"] for m in p2["shots"]] == [served.ids[0]] and p2["next_before"] is None
    m = p1["shots"][0]
    for key in ("id", "created_at", "modality", "n_balls", "n_potted", "pinned", "start_frame", "end_frame",
                "duration_s", "bytes"):
        assert key in m
    assert m["links"]["x3d"] == f"/api/shots/{m['id']}/shot.x3d"


@pytest.mark.parametrize("query,code,word", [
    ("limit=0", 422, "limit"), ("limit=501", 422, "limit"), ("limit=abc", 422, "limit"),
    ("before=../../etc", 400, "before"), ("before=20231114", 400, "before"),
])
def test_list_bad_queries(client, query, code, word):
    r = client.get("/api/shots?" + query)
    assert r.status_code == code and word in _is_json_error(r)


def test_latest_and_redirect(client, served):
    r = client.get("/api/shots/latest")
    assert r.status_code == 200 and r.json()["id"] == served.ids[-1]
    r = client.get("/shots/latest.x3d", follow_redirects=False)
    assert r.status_code == 307 and r.headers["location"] == f"/api/shots/{served.ids[-1]}/shot.x3d"
    assert client.get("/shots/latest.x3d", follow_redirects=True).headers["content-type"].startswith("model/x3d+xml")


def test_metadata(client, served):
    sid = served.ids[1]
    r = client.get(f"/api/shots/{sid}")
    assert r.status_code == 200
    assert r.json() == dict(served.store.get(sid), links=r.json()["links"])
    assert _is_json_error(client.get("/api/shots/20991231-235959-999")) and \
        client.get("/api/shots/20991231-235959-999").status_code == 404


def test_stored_files_types_etag_and_gzip(client, served):
    sid = served.ids[0]
    d, x3d, png, _ = served.shots[0]
    r = client.get(f"/api/shots/{sid}/shot.json")
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/json")
    assert r.json() == json.loads(json.dumps(d))
    r = client.get(f"/api/shots/{sid}/shot.x3d", headers={"Accept-Encoding": "gzip"})
    assert r.headers["content-type"].startswith("model/x3d+xml")
    assert r.headers["content-encoding"] == "gzip" and r.text == x3d
    assert "immutable" in r.headers["cache-control"] and r.headers["vary"] == "Accept-Encoding"
    etag = r.headers["etag"]
    again = client.get(f"/api/shots/{sid}/shot.x3d", headers={"Accept-Encoding": "gzip", "If-None-Match": etag})
    assert again.status_code == 304 and again.content == b"" and again.headers["etag"] == etag
    plain = client.get(f"/api/shots/{sid}/shot.x3d", headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in plain.headers and plain.content == x3d.encode()
    assert client.get(f"/api/shots/{sid}/shot.x3d", headers={"Accept-Encoding": "identity",
                                                            "If-None-Match": f'W/{plain.headers["etag"]}, "x"'}
                      ).status_code == 304
    r = client.get(f"/api/shots/{sid}/thumbnail.png")
    assert r.headers["content-type"] == "image/png" and r.content == png and "etag" in r.headers
    assert client.head(f"/api/shots/{sid}/shot.json").status_code == 200
    r = client.get(f"/api/shots/{sid}/meta.json")
    assert r.status_code == 404 and "shot.x3d" in _is_json_error(r)
    # What travels on the wire really is gzip.
    with httpx.Client(base_url=served.url, headers={"Accept-Encoding": "gzip"}) as raw_client:
        with raw_client.stream("GET", f"/api/shots/{sid}/shot.x3d") as s:
            wire = b"".join(s.iter_raw())
    assert gzip.decompress(wire) == x3d.encode() and len(wire) < len(x3d) / 2


def test_static_gzip_and_caching(client):
    r = client.get("/static/viewer.js", headers={"Accept-Encoding": "gzip"})
    assert r.status_code == 200 and r.headers["content-encoding"] == "gzip"
    assert r.headers["cache-control"] == "no-cache"
    assert client.get("/static/viewer.js", headers={"If-None-Match": r.headers["etag"]}).status_code == 304
    assert client.get("/favicon.ico", follow_redirects=True).headers["content-type"].startswith("image/svg")
    if not (VENDOR_X_ITE / "x_ite.min.js").is_file():
        pytest.skip("X_ITE not installed into appliance/static/vendor (run `make viewer`)")
    r = client.get("/static/vendor/x_ite/x_ite.min.js", headers={"Accept-Encoding": "gzip"})
    assert r.status_code == 200 and r.headers["content-encoding"] == "gzip"
    assert "max-age=604800" in r.headers["cache-control"]


def test_status(client, served):
    st = client.get("/api/status").json()
    for key in ("state", "camera_connected", "capture_fps", "tracking_fps", "frames_dropped", "modality",
                "last_shot_id", "last_shot_time", "disk", "version", "frames_fresh"):
        assert key in st, key
    assert st["latest_shot_id"] == served.ids[-1] and st["disk"]["shots"] == 3
    assert st["admin_enabled"] is True and st["modality"] == "snooker"


def test_healthz_follows_frames(client, served):
    served.status.update(last_frame_monotonic=time.monotonic())
    assert client.get("/healthz").status_code == 200
    served.status.update(last_frame_monotonic=time.monotonic() - 60)
    r = client.get("/healthz")
    assert r.status_code == 503 and "camera" in _is_json_error(r)
    served.status.update(last_frame_monotonic=None)
    assert client.get("/healthz").status_code == 503
    served.status.update(last_frame_monotonic=time.monotonic())
    assert client.get("/healthz").status_code == 200


_SAMPLE = re.compile(r'^[a-zA-Z_:][a-zA-Z0-9_:]*(\{([a-zA-Z_][a-zA-Z0-9_]*="(?:[^"\\]|\\.)*",?)*\})? '
                     r'[-+]?([0-9]*\.?[0-9]+([eE][-+]?[0-9]+)?|NaN|[-+]Inf)$')


def test_metrics_prometheus_text(client, served):
    served.status.update(frames_captured=1234, frames_dropped=7, state="idle")
    r = client.get("/metrics")
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/plain; version=0.0.4")
    lines = r.text.strip().split("\n")
    typed = set()
    for line in lines:
        if line.startswith("# TYPE "):
            name, kind = line.split()[2:4]
            assert kind in ("counter", "gauge", "histogram") and name not in typed
            typed.add(name)
        elif not line.startswith("# HELP "):
            assert _SAMPLE.match(line), line
            sample = line.split("{")[0].split(" ")[0]
            # a histogram's samples are <name>_bucket, _sum and _count
            assert sample in typed or re.sub(r"_(bucket|sum|count)$", "", sample) in typed, line
    assert "molt_frames_captured_total 1234" in lines and "molt_frames_dropped_total 7" in lines
    assert 'molt_state{state="idle"} 1' in lines and "molt_shots_stored 3" in lines
    assert any(l.startswith('molt_http_responses_total{code="200"} ') for l in lines)


def test_no_cors(client, served):
    r = client.get("/api/shots/latest", headers={"Origin": "http://evil.example"})
    assert r.status_code == 200 and not any(h.startswith("access-control-") for h in r.headers)
    r = client.options("/api/shots/latest", headers={"Origin": "http://evil.example",
                                                     "Access-Control-Request-Method": "GET"})
    assert r.status_code == 405 and not any(h.startswith("access-control-") for h in r.headers)
    _is_json_error(r)


@pytest.mark.parametrize("target", [
    "/api/shots/../../../../etc/passwd",
    "/api/shots/..%2F..%2F..%2F..%2Fetc%2Fpasswd",
    "/api/shots/..%2F..%2F..%2F..%2Fetc%2Fpasswd/shot.json",
    "/api/shots/%2Fetc%2Fpasswd/shot.json",
    "/api/shots/%2e%2e/shot.json",
    "/api/shots/20231114-221322-000%2F..%2F..%2Fmeta/shot.json",
    "/api/shots/20231114-221322-000/..%2Fmeta.json",
    "/api/shots/20231114-221322-000/%2Fetc%2Fpasswd",
    "/static/../../../../etc/passwd",
    "/static/..%2F..%2F..%2F..%2Fetc%2Fpasswd",
    "/static/%2Fetc%2Fpasswd",
    "/shots/..%2F..%2Fetc%2Fpasswd",
])
def test_path_traversal_refused(served, target):
    code, body = raw_get(served.url, target)
    assert code in (400, 404), (target, code)
    assert b"root:" not in body and b'"schema"' not in body and b"<X3D" not in body
    assert json.loads(body.decode())["error"]


def test_unknown_routes_and_methods_are_json(client):
    r = client.get("/nope")
    assert r.status_code == 404 and "no such page" in _is_json_error(r)
    r = client.post("/api/shots")
    assert r.status_code == 405 and "not allowed" in _is_json_error(r)
    # the interactive docs are the box's own Swagger UI (503 saying `make viewer` when absent)
    docs = client.get("/docs")
    assert docs.status_code in (200, 503) and docs.headers["content-type"].startswith("text/html")


def test_internal_error_is_json_without_trace(tmp_path):
    s = serve(tmp_path, n_shots=1)
    try:
        def broken(*a, **k):
            raise RuntimeError("disk controller on fire at /secret/path")
        s.store.list = broken
        r = httpx.get(s.url + "/api/shots", timeout=20)
        assert r.status_code == 500
        msg = _is_json_error(r)
        assert "on fire" not in r.text and "/secret" not in r.text and "internal" in msg
    finally:
        s.server.stop()


def test_empty_store(tmp_path):
    s = serve(tmp_path, n_shots=0)
    try:
        with httpx.Client(base_url=s.url, timeout=20) as c:
            r = c.get("/api/shots/latest")
            assert r.status_code == 404 and "no shot has been played yet" in _is_json_error(r)
            assert c.get("/shots/latest.x3d", follow_redirects=False).status_code == 404
            assert c.get("/api/shots").json() == {"shots": [], "next_before": None}
            assert c.get("/api/status").json()["latest_shot_id"] is None
    finally:
        s.server.stop()


def test_load_function_bounded_on_loopback(served):
    res = run_load(served.url, clients=4, duration_s=1.0, max_requests=200, interval_s=0.0)
    assert res["errors"] == 0, res["error_samples"]
    assert 0 < res["ok"] <= 200 and res["latest"]["ok"] > 0 and res["x3d"]["ok"] > 0
    assert res["p50_ms"] <= res["p99_ms"] <= res["max_ms"]
    # Polling once every 10 s for 1 s: each client polls exactly once (latest, then x3d).
    res = run_load(served.url, clients=3, duration_s=1.0, interval_s=10.0)
    assert res["latest"]["ok"] == 3 and res["x3d"]["ok"] == 3 and res["errors"] == 0
    for bad in ("http://10.0.0.1:8080", "http://192.168.1.2:80", "http://example.com", "ftp://127.0.0.1"):
        with pytest.raises(ValueError, match="loopback|http://"):
            run_load(bad, clients=1, duration_s=0.1)
    with pytest.raises(ValueError, match="clients"):
        run_load(served.url, clients=1000)
    with pytest.raises(ValueError, match="duration_s"):
        run_load(served.url, duration_s=1000)
    with pytest.raises(ValueError, match="interval_s"):
        run_load(served.url, interval_s=-1)


def test_polled_routes_follow_every_store_change(tmp_path):
    # /api/shots/latest and the stored files are answered from memory between store changes;
    # a save, a pin and a delete must each show at once.
    from tests.helpers.shotfactory import standard_shot
    s = serve(tmp_path / "store", n_shots=2)
    try:
        with httpx.Client(base_url=s.url, timeout=20) as c:
            first = c.get("/api/shots/latest")
            assert first.status_code == 200 and first.json()["id"] == s.ids[-1]
            etag = first.headers["etag"]
            assert c.get("/api/shots/latest", headers={"If-None-Match": etag}).status_code == 304
            x3d = c.get(f"/api/shots/{s.ids[-1]}/shot.x3d")
            assert x3d.status_code == 200 and c.get(f"/api/shots/{s.ids[-1]}/shot.x3d").content == x3d.content
            d, x, p, _ = standard_shot(5)
            new = s.store.save(d, x, p, created_at=1_700_000_100.0)
            now = c.get("/api/shots/latest", headers={"If-None-Match": etag})
            assert now.status_code == 200 and now.json()["id"] == new and now.headers["etag"] != etag
            s.store.pin(new, True)
            assert c.get("/api/shots/latest").json()["pinned"] is True
            s.store.delete(s.ids[-1])
            gone = c.get(f"/api/shots/{s.ids[-1]}/shot.x3d")
            assert gone.status_code == 404 and _is_json_error(gone)
            s.store.delete(new)
            assert c.get("/api/shots/latest").json()["id"] == s.ids[0]
    finally:
        s.server.stop()
