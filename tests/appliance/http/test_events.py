"""GET /api/events: server-sent events under a real uvicorn, and a clean end on shutdown."""
import json
import threading

import httpx
import pytest

import appliance.http.events as events_mod
from tests.helpers.httpfixtures import serve


def _events(lines):
    """Yield ('comment', text) and (kind, data) pairs from an SSE line iterator."""
    kind, data = None, []
    for line in lines:
        if line == "":
            if data:
                yield kind or "message", json.loads("\n".join(data))
            kind, data = None, []
        elif line.startswith(":"):
            yield "comment", line[1:].strip()
        elif line.startswith("event:"):
            kind = line[6:].strip()
        elif line.startswith("data:"):
            data.append(line[5:].strip())


@pytest.fixture()
def served(tmp_path):
    s = serve(tmp_path, n_shots=2, keepalive_s=0.3)
    yield s
    s.server.stop()


def test_stream_sends_status_shots_states_and_keepalives(served):
    d, x, p, _ = served.shots[0]
    with httpx.Client(timeout=30) as c:
        with c.stream("GET", served.url + "/api/events", headers={"Accept-Encoding": "gzip"}) as r:
            assert r.status_code == 200 and r.headers["content-type"].startswith("text/event-stream")
            assert "content-encoding" not in r.headers and r.headers["cache-control"] == "no-cache"
            ev = _events(r.iter_lines())
            kind, hello = next(ev)
            assert kind == "status" and hello["latest_shot_id"] == served.ids[-1]
            assert hello["camera_connected"] is True and "disk" in hello
            new_id = served.store.save(d, x, p)          # the store announces the save
            kind, data = next(ev)
            assert kind == "shot" and data["id"] == new_id and data["n_balls"] == len(d["balls"])
            served.bus.publish("shot", {"id": new_id})   # the daemon announcing it again: dropped
            served.status.update(state="shot")
            kind, data = next(ev)
            assert (kind, data["state"]) == ("state", "shot")
            served.status.update(modality="carom")
            assert next(ev)[0] == "modality"
            kind, text = next(ev)
            assert (kind, text) == ("comment", "keep-alive")


def test_stream_ends_cleanly_on_shutdown(tmp_path):
    s = serve(tmp_path, n_shots=1, keepalive_s=60)
    got = {"kinds": [], "error": None, "ended": False}
    opened = threading.Event()

    def reader():
        try:
            with httpx.Client(timeout=30) as c:
                with c.stream("GET", s.url + "/api/events") as r:
                    for kind, _ in _events(r.iter_lines()):
                        got["kinds"].append(kind)
                        opened.set()
            got["ended"] = True
        except Exception as exc:  # noqa: BLE001 - reported below
            got["error"] = exc
            opened.set()

    t = threading.Thread(target=reader)
    t.start()
    assert opened.wait(30)
    s.server.stop(timeout_s=10)  # raises if the open stream held the server up
    t.join(10)
    assert not t.is_alive()
    assert got["error"] is None and got["ended"] and got["kinds"] == ["status"]


def test_stream_count_is_bounded(served, monkeypatch):
    monkeypatch.setattr(events_mod, "MAX_CLIENTS", 1)
    with httpx.Client(timeout=30) as c:
        with c.stream("GET", served.url + "/api/events") as first:
            ev = _events(first.iter_lines())  # held: dropping it would close the stream
            next(ev)
            with c.stream("GET", served.url + "/api/events") as second:
                assert second.status_code == 503
                second.read()
                assert "too many" in second.json()["error"]
            assert "molt_sse_clients 1" in c.get(served.url + "/metrics").text
            assert next(ev)[0] == "comment"  # the first stream is still open
    assert served.server.app.state.events.clients in (0, 1)  # the first one is closing
