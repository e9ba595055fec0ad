"""/livez, /readyz, the added metrics (memory, shots and their latency, drops per ring, a fake
sysfs's temperatures and throttling), and the OpenAPI as the API is (models, error body, bearer
security), against a real uvicorn on 127.0.0.1."""
import time

import httpx
import pytest

from appliance.config import parse_config
from appliance.http import ServerThread, create_app
from appliance.http.health import ShotMetrics, system_metrics, thermal_zones
from appliance.state import EventBus, Status
from appliance.store import ShotStore
from tests.helpers.shotfactory import standard_shot

TOKEN = "more-admin-token-0123456789"


@pytest.fixture()
def served(tmp_path):
    store = ShotStore(tmp_path / "state", min_free_bytes=0)
    status = Status(EventBus(), camera_connected=True, last_frame_monotonic=time.monotonic() + 3600.0,
                    frames_dropped_capture=3, frames_dropped_tracking=5)
    app = create_app(store, status, parse_config({"http": {"admin_token": TOKEN}}, "<test>"))
    server = ServerThread(app).start()
    yield server.url, store, status, app
    server.stop()
    store.close()


def test_livez_and_readyz(served, tmp_path):
    url, store, status, _ = served
    with httpx.Client(base_url=url, timeout=30) as c:
        assert c.get("/livez").json()["ok"] is True
        r = c.get("/readyz")
        assert r.status_code == 200 and r.json() == {"ok": True}
        status.update(last_frame_monotonic=None)  # the camera stopped
        r = c.get("/readyz")
        assert r.status_code == 503 and r.json()["reasons"] == ["no frame from the camera in the last 2 s"]
        assert c.get("/livez").status_code == 200  # alive all the same
        store.min_free_bytes = 10 ** 18  # a disk that cannot have this much free
        reasons = c.get("/readyz").json()["reasons"]
        assert len(reasons) == 2 and "below min_free_bytes" in reasons[1]
        assert c.get("/healthz").status_code == 503


def test_metrics_count_shots_latency_and_drops(served):
    url, store, _, _ = served
    d, x, p, _ = standard_shot(0)
    now = time.time()
    for lag in (0.3, 3.0):
        store.save(dict(d, wall_end=now - lag), x, p)
    with httpx.Client(base_url=url, timeout=30) as c:
        text = c.get("/metrics").text
    lines = text.splitlines()
    assert "molt_shots_saved_total 2" in lines
    assert 'molt_shot_latency_seconds_bucket{le="+Inf"} 2' in lines and "molt_shot_latency_seconds_count 2" in lines
    total = next(float(ln.split()[1]) for ln in lines if ln.startswith("molt_shot_latency_seconds_sum "))
    assert total >= 3.3
    assert 'molt_ring_frames_dropped_total{ring="capture"} 3' in lines
    assert 'molt_ring_frames_dropped_total{ring="tracking"} 5' in lines
    rss = next(int(ln.split()[1]) for ln in lines if ln.startswith("molt_process_resident_bytes "))
    assert 10 * 2 ** 20 < rss < 64 * 2 ** 30
    for ln in lines:  # the exposition format: comments or "name{labels} value"
        assert ln.startswith("# ") or len(ln.rsplit(" ", 1)) == 2 and float(ln.rsplit(" ", 1)[1]) == float(ln.rsplit(" ", 1)[1])


def _zone(root, n, kind, temp_mc, passive_mc=None):
    z = root / "class" / "thermal" / f"thermal_zone{n}"
    z.mkdir(parents=True)
    (z / "type").write_text(kind + "\n")
    (z / "temp").write_text(f"{temp_mc}\n")
    if passive_mc is not None:
        (z / "trip_point_0_type").write_text("critical\n")
        (z / "trip_point_0_temp").write_text("101000\n")
        (z / "trip_point_1_type").write_text("passive\n")
        (z / "trip_point_1_temp").write_text(f"{passive_mc}\n")


def test_temperatures_and_throttling_from_sysfs(tmp_path):
    _zone(tmp_path, 0, "CPU-therm", 51500, passive_mc=97000)
    _zone(tmp_path, 1, "GPU-therm", 98500, passive_mc=97000)
    _zone(tmp_path, 2, "thermal-fan-est", 40000)
    for cpu, cur in ((0, 1479000), (1, 921600)):
        f = tmp_path / "devices" / "system" / "cpu" / f"cpu{cpu}" / "cpufreq"
        f.mkdir(parents=True)
        (f / "scaling_cur_freq").write_text(f"{cur}\n")
        (f / "cpuinfo_max_freq").write_text("1479000\n")
    assert thermal_zones(tmp_path) == [("CPU-therm", 51.5, False), ("GPU-therm", 98.5, True),
                                       ("thermal-fan-est", 40.0, False)]
    lines = system_metrics({}, sysfs=tmp_path, proc=tmp_path / "absent")
    assert 'molt_thermal_celsius{zone="GPU-therm"} 98.5' in lines
    assert 'molt_thermal_throttled{zone="GPU-therm"} 1' in lines and 'molt_thermal_throttled{zone="CPU-therm"} 0' in lines
    assert "molt_cpu_clock_ratio 0.6231" in lines
    assert not any(ln.startswith("molt_process_") for ln in lines)
    assert system_metrics({}, sysfs=tmp_path / "none", proc=tmp_path / "absent")[-1].startswith("molt_ring")


def test_shot_metrics_chain_the_existing_callback():
    seen = []

    class Store:
        on_saved = staticmethod(lambda meta: seen.append(meta["id"]))

    s, m = Store(), ShotMetrics()
    m.attach(s)
    s.on_saved({"id": "a", "wall_end": time.time() - 1.0})
    assert seen == ["a"] and m.saved == 1 and m.latency_n == 1
    # the buckets, with the clock given: 0.3 s and 3 s after the end, and a shot without wall_end
    h = ShotMetrics()
    for meta, now in (({"wall_end": 100.0}, 100.3), ({"wall_end": 100.0}, 103.0), ({}, 200.0),
                      ({"wall_end": 100.0, "revision": 2}, 150.0)):  # the last: a shot completed in place
        h.observe(meta, now=now)
    lines = h.render()
    assert "molt_shots_saved_total 3" in lines and "molt_shot_latency_seconds_count 2" in lines
    assert 'molt_shot_latency_seconds_bucket{le="0.25"} 0' in lines and 'molt_shot_latency_seconds_bucket{le="0.5"} 1' in lines
    assert 'molt_shot_latency_seconds_bucket{le="2.0"} 1' in lines and 'molt_shot_latency_seconds_bucket{le="4.0"} 2' in lines


def test_openapi_documents_models_the_error_body_and_bearer(served):
    url, _, _, _ = served
    with httpx.Client(base_url=url, timeout=30) as c:
        doc = c.get("/api/openapi.json").json()
        listing = c.get("/api/shots").json()
        err = c.get("/api/shots/nope").json()
        admin = c.post("/api/admin/refind-baize")
    schemas = doc["components"]["schemas"]
    assert "HTTPValidationError" not in schemas and schemas["ErrorBody"]["required"] == ["error"]
    assert set(err) == {"error"} and admin.status_code == 401 and set(admin.json()) == {"error"}
    paths = doc["paths"]
    assert paths["/api/shots"]["get"]["responses"]["200"]["content"]["application/json"]["schema"] == \
        {"$ref": "#/components/schemas/ShotList"}
    assert set(listing) == set(schemas["ShotList"]["properties"])
    for path, ops in paths.items():
        for method, op in ops.items():
            for code, resp in op["responses"].items():
                if code[0] in "45":
                    assert resp["content"]["application/json"]["schema"] == {"$ref": "#/components/schemas/ErrorBody"}, (path, code)
            if path.startswith("/api/admin/"):
                assert op["security"] == [{"admin_token": []}] and "401" in op["responses"], path
            else:
                assert "security" not in op, path
    assert doc["components"]["securitySchemes"]["admin_token"] == {
        "type": "http", "scheme": "bearer", "description": "the box's http.admin_token"}
    assert "/livez" in paths and "/readyz" in paths and "/api/shots/{shot_id}/tracks.csv" in paths
    ids = [op["operationId"] for ops in paths.values() for op in ops.values()]
    assert len(ids) == len(set(ids))
