"""Admin routes and their token rules, request body limits, under a real uvicorn."""
import socket

import httpx
import pytest

import appliance.http.admin as admin_mod
from tests.helpers.httpfixtures import TOKEN, serve

AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture()
def served(tmp_path):
    s = serve(tmp_path, n_shots=3)
    yield s
    s.server.stop()


@pytest.fixture()
def client(served):
    with httpx.Client(base_url=served.url, timeout=20) as c:
        yield c


def _routes(sid):
    return [("POST", f"/api/admin/shots/{sid}/pin", None), ("POST", f"/api/admin/shots/{sid}/unpin", None),
            ("DELETE", f"/api/admin/shots/{sid}", None), ("POST", "/api/admin/modality", {"modality": "carom"}),
            ("POST", "/api/admin/refind-baize", None)]


@pytest.mark.parametrize("headers", [
    {}, {"Authorization": "Bearer"}, {"Authorization": "Bearer wrong-token-wrong-token"},
    {"Authorization": f"Bearer {TOKEN}x"}, {"Authorization": f"Bearer {TOKEN[:-1]}"},
    {"Authorization": f"Basic {TOKEN}"}, {"Authorization": TOKEN}, {"X-Admin-Token": TOKEN},
])
def test_every_admin_route_needs_the_token(client, served, headers):
    sid = served.ids[0]
    for method, path, body in _routes(sid):
        r = client.request(method, path, json=body, headers=headers)
        assert r.status_code == 401, (method, path, r.status_code)
        assert "Bearer" in r.headers["www-authenticate"] and "Authorization" in r.json()["error"]
    assert served.store.get(sid)["pinned"] is False and len(served.store.list()) == 3
    assert served.status.snapshot()["modality"] == "snooker" and served.controller.refinds == 0


def test_token_is_compared_in_constant_time(client, monkeypatch):
    calls = []
    real = admin_mod.hmac.compare_digest

    def spy(a, b):
        calls.append((a, b))
        return real(a, b)

    monkeypatch.setattr(admin_mod.hmac, "compare_digest", spy)
    assert client.post("/api/admin/refind-baize", headers={"Authorization": "Bearer nope"}).status_code == 401
    assert client.post("/api/admin/refind-baize", headers=AUTH).status_code == 202
    assert [c[1] for c in calls] == [TOKEN.encode(), TOKEN.encode()]


def test_admin_off_without_a_token(tmp_path):
    s = serve(tmp_path, n_shots=1, token=None)
    try:
        with httpx.Client(base_url=s.url, timeout=20) as c:
            for method, path, body in _routes(s.ids[0]):
                r = c.request(method, path, json=body, headers={"Authorization": "Bearer anything-at-all-here"})
                assert r.status_code == 401 and "admin API is off" in r.json()["error"]
            assert c.get("/api/status").json()["admin_enabled"] is False
        assert s.store.get(s.ids[0])["pinned"] is False
    finally:
        s.server.stop()


def test_pin_unpin_delete(client, served):
    sid = served.ids[0]
    q = served.bus.subscribe()
    r = client.post(f"/api/admin/shots/{sid}/pin", headers=AUTH)
    assert r.status_code == 200 and r.json()["pinned"] is True
    assert served.store.get(sid)["pinned"] is True
    assert client.get(f"/api/shots/{sid}").json()["pinned"] is True
    assert client.post(f"/api/admin/shots/{sid}/unpin", headers=AUTH).json()["pinned"] is False
    assert served.store.get(sid)["pinned"] is False
    r = client.delete(f"/api/admin/shots/{sid}", headers=AUTH)
    assert r.status_code == 200 and r.json() == {"deleted": sid}
    assert client.get(f"/api/shots/{sid}").status_code == 404
    assert client.get(f"/api/shots/{sid}/shot.x3d").status_code == 404
    assert [m["id"] for m in client.get("/api/shots").json()["shots"]] == served.ids[:0:-1]
    kinds = [q.get_nowait()["kind"] for _ in range(q.qsize())]
    assert kinds == ["pinned", "pinned", "deleted"]
    # Unknown and malformed ids, with a valid token.
    assert client.delete(f"/api/admin/shots/{sid}", headers=AUTH).status_code == 404
    assert client.post("/api/admin/shots/20991231-235959-999/pin", headers=AUTH).status_code == 404
    r = client.post("/api/admin/shots/..%2F..%2Fetc/pin", headers=AUTH)
    assert r.status_code == 404
    r = client.post("/api/admin/shots/not-an-id/pin", headers=AUTH)
    assert r.status_code == 400 and "invalid shot id" in r.json()["error"]


def test_switch_modality_and_refind(client, served):
    r = client.post("/api/admin/modality", json={"modality": "carom"}, headers=AUTH)
    assert r.status_code == 200 and served.status.snapshot()["modality"] == "carom"
    assert client.get("/api/status").json()["modality"] == "carom"
    r = client.post("/api/admin/modality", json={"modality": "bowls"}, headers=AUTH)
    assert r.status_code == 400 and "unknown modality 'bowls'" in r.json()["error"]
    r = client.post("/api/admin/modality", json={"modality": "carom", "extra": 1}, headers=AUTH)
    assert r.status_code == 422 and "extra" in r.json()["error"]
    r = client.post("/api/admin/modality", content=b"{not json", headers=dict(AUTH, **{"Content-Type": "application/json"}))
    assert r.status_code == 422 and "Traceback" not in r.text
    r = client.post("/api/admin/modality", json={}, headers=AUTH)
    assert r.status_code == 422 and "modality" in r.json()["error"]
    r = client.post("/api/admin/refind-baize", headers=AUTH)
    assert r.status_code == 202 and served.controller.refinds == 1


def test_body_size_limit(client, served):
    big = {"modality": "carom", "pad": "x" * 2000}  # the fixture's limit is 1024 bytes
    r = client.post("/api/admin/modality", json=big, headers=AUTH)
    assert r.status_code == 413 and "1024" in r.json()["error"]
    # Without Content-Length (chunked), the limit holds while reading.
    def chunks():
        for _ in range(40):
            yield b"x" * 100

    r = client.post("/api/admin/modality", content=chunks(), headers=dict(AUTH, **{"Content-Type": "application/json"}))
    assert r.status_code == 413
    # Refused before any route runs, token or not.
    r = client.post("/api/admin/refind-baize", content=b"y" * 5000)
    assert r.status_code == 413 and served.controller.refinds == 0
    host, port = served.url[len("http://"):].split(":")
    with socket.create_connection((host, int(port)), timeout=10) as s:
        s.sendall(b"POST /api/admin/refind-baize HTTP/1.1\r\nHost: x\r\nContent-Length: abc\r\n\r\n")
        head = s.recv(4096)
    assert b" 400 " in head.split(b"\r\n")[0]
    assert served.status.snapshot()["modality"] == "snooker"
