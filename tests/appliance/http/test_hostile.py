"""Hostile clients on the club network, against a real uvicorn on 127.0.0.1: Range headers (the
Nano's Starlette 0.41.3 backtracks for seconds on them, CVE-2025-62727), idle and half-sent
sockets, foreign Host names (DNS rebinding), and a client holding event streams.

``make test-nano`` runs this file on the Nano's own lock (Python 3.8) as well."""
import json
import os
import resource
import socket
import subprocess
import sys
import time

import httpx
import pytest

from appliance.http.app import PAGE
from appliance.http.guard import box_names, host_of
from tests.helpers.httpfixtures import serve
from tests.helpers.shotfactory import standard_shot


@pytest.fixture()
def served(tmp_path):
    s = serve(tmp_path, n_shots=2)
    yield s
    s.server.stop()


def _raw(url, request: bytes, timeout=30.0):
    """Send raw request bytes; (status, headers dict, body) of the answer (connection closed)."""
    host, port = url[len("http://"):].split(":")
    with socket.create_connection((host, int(port)), timeout=timeout) as s:
        s.sendall(request)
        data = b""
        while True:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    lines = head.decode("latin-1").split("\r\n")
    headers = {k.strip().lower(): v.strip() for k, _, v in (ln.partition(":") for ln in lines[1:])}
    return int(lines[0].split(" ", 2)[1]), headers, body


@pytest.mark.parametrize("target", ["/", "/static/viewer.js", "shot-page"])
def test_range_requests_are_answered_whole(served, target):
    if target == "shot-page":
        target = f"/shots/{served.ids[0]}"
    with httpx.Client(base_url=served.url, timeout=30) as c:
        whole = c.get(target)
        for rng in ("bytes=0-9", "bytes=-5", "bytes=5-"):
            r = c.get(target, headers={"Range": rng, "If-Range": whole.headers.get("etag", "x")})
            assert r.status_code == 200 and "content-range" not in r.headers, (rng, r.status_code)
            assert r.content == whole.content


def test_a_15_kb_range_header_is_ignored(served, capsys):
    """The header that takes 2.3-2.9 s of CPU (GIL held) in Starlette 0.41.3's Range parser."""
    header = "bytes=" + "1" * 15000
    host = served.url[len("http://"):]
    request = f"GET / HTTP/1.1\r\nHost: {host}\r\nRange: {header}\r\nConnection: close\r\n\r\n".encode()
    size = len(PAGE.read_bytes())
    t0 = time.perf_counter()
    status, headers, body = _raw(served.url, request)
    elapsed_ms = (time.perf_counter() - t0) * 1000.0
    with capsys.disabled():
        print(f"\n[probe] a 15 KB Range header on / answered in {elapsed_ms:.1f} ms (status {status})")
    assert status == 200 and "content-range" not in headers and len(body) == size


@pytest.mark.parametrize("host,code", [("evil.example", 421), ("evil.example:8080", 421), ("127.0.0.1", 200),
                                       ("localhost", 200), ("[::1]", 200), ("box-name", None), ("extra.lan", 200)])
def test_host_allow_list(tmp_path, host, code):
    s = serve(tmp_path, n_shots=1, http_extra={"allowed_hosts": ["extra.lan"]})
    try:
        if host == "box-name":
            host, code = socket.gethostname().split(".")[0] + ".local", 200
        status, headers, body = _raw(s.url, f"GET /api/status HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"
                                     .encode())
        assert status == code, body
        if code == 421:
            assert "does not name this box" in json.loads(body)["error"] and "http.allowed_hosts" in body.decode()
    finally:
        s.server.stop()


def test_host_allow_list_can_be_turned_off(tmp_path):
    s = serve(tmp_path, n_shots=1, http_extra={"allowed_hosts": ["*"]})
    try:
        status, _, _ = _raw(s.url, b"GET /api/status HTTP/1.1\r\nHost: anything.example\r\nConnection: close\r\n\r\n")
        assert status == 200
    finally:
        s.server.stop()


def test_box_names_and_host_parsing():
    names = box_names(["Extra.Lan."])
    short = socket.gethostname().split(".")[0].lower()
    assert {"localhost", short, short + ".local", "extra.lan"} <= names
    assert host_of("Box.Local:8080") == "box.local" and host_of("[::1]:80") == "::1" and host_of("10.0.0.2") == "10.0.0.2"


def test_event_streams_are_capped_per_client(tmp_path):
    s = serve(tmp_path, n_shots=1, http_extra={"max_event_streams_per_client": 2})
    try:
        with httpx.Client(timeout=30) as c:
            with c.stream("GET", s.url + "/api/events") as a, c.stream("GET", s.url + "/api/events") as b:
                assert a.status_code == b.status_code == 200
                held = [a.iter_lines(), b.iter_lines()]   # held: dropping one would close its stream
                assert [next(it) for it in held] == ["retry: 3000", "retry: 3000"]
                third = c.get(s.url + "/api/events")
                assert third.status_code == 503 and "from 127.0.0.1" in third.json()["error"]
                assert third.headers["retry-after"] == "5"
    finally:
        s.server.stop()


def _sse(lines):
    ev = {}
    for line in lines:
        if line == "":
            if "event" in ev:   # (the opening retry: block is no event)
                yield ev
            ev = {}
        elif not line.startswith(":"):
            k, _, v = line.partition(":")
            ev[k] = v.strip()


def test_last_event_id_brings_the_shot_a_sleeping_phone_missed(served):
    with httpx.Client(timeout=30) as c:
        with c.stream("GET", served.url + "/api/events") as r:
            status = next(e for e in _sse(r.iter_lines()) if e.get("event") == "status")
            assert status["id"] == served.ids[-1]          # the id names the newest shot announced
        d, x, p, _ = served.shots[0]
        missed = served.store.save(d, x, p)                 # stored while the phone slept
        with c.stream("GET", served.url + "/api/events", headers={"Last-Event-ID": status["id"]}) as r:
            events = _sse(r.iter_lines())
            first, second = next(events), next(events)
            assert first["event"] == "status" and json.loads(first["data"])["latest_shot_id"] == missed
            assert second["event"] == "shot" and json.loads(second["data"])["id"] == missed
            assert second["id"] == missed
        with c.stream("GET", served.url + "/api/events", headers={"Last-Event-ID": missed}) as r:
            events = _sse(r.iter_lines())
            assert next(events)["event"] == "status"
            served.status.update(state="armed")             # nothing missed: the next event is news
            nxt = next(events)
            assert nxt["event"] == "state" and nxt["id"] == missed


HOLDER = r"""
import socket, sys, time
host, port, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
held, failed = [], 0
for k in range(n):
    try:
        s = socket.create_connection((host, port), timeout=2)
        if k % 2:   # half-sent: a request line and part of the headers, never finished
            s.sendall(b"GET / HTTP/1.1\r\nHost: " + host.encode() + b"\r\nX-Slow: 1")
        held.append(s)
    except OSError:
        failed += 1
print(len(held), failed, flush=True)
sys.stdin.read()
"""


def test_a_thousand_idle_and_half_sent_sockets_do_not_stop_saves(tmp_path, capsys):
    """Under the Nano's default 1,024 open files, 1,000 idle and half-sent sockets (or as many as
    the process has files left, the issue's probe) held from another process: every save
    succeeds, the viewer answers, and the server holds at most max_connections."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    limit = min(1024, hard) if hard != resource.RLIM_INFINITY else 1024
    s = serve(tmp_path, n_shots=1)
    resource.setrlimit(resource.RLIMIT_NOFILE, (limit, hard))
    n_sockets = max(1000, limit - len(os.listdir("/proc/self/fd")) - 1)
    holder = None
    try:
        host, port = s.url[len("http://"):].split(":")
        holder = subprocess.Popen([sys.executable, "-c", HOLDER, host, port, str(n_sockets)], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True)
        held, failed = map(int, holder.stdout.readline().split())
        cap = s.server.app.state.config.http.max_connections
        d, x, p, _ = standard_shot(0)
        saved, errors = 0, []
        for k in range(10):
            try:
                s.store.save(d, x, p)
                saved += 1
            except Exception as exc:  # noqa: BLE001 - counted and shown below
                errors.append(repr(exc))
        with httpx.Client(timeout=30) as c:
            page = c.get(s.url + "/")
            latest = c.get(s.url + "/api/shots/latest")
        open_now = len(s.server.server.server_state.connections)
        with capsys.disabled():
            print(f"\n[probe] {n_sockets} idle/half-sent sockets ({held} connected, {failed} refused): {saved}/10 saves, "
                  f"viewer {page.status_code}, the server holding {open_now} (max_connections {cap}), "
                  f"RLIMIT_NOFILE {limit}")
        assert saved == 10, errors[:3]
        assert page.status_code == 200 and latest.status_code == 200
        assert open_now <= cap
    finally:
        resource.setrlimit(resource.RLIMIT_NOFILE, (soft, hard))
        if holder is not None:
            holder.stdin.close()
            holder.wait(30)
            holder.stdout.close()
        s.server.stop()


@pytest.mark.parametrize("sent", [b"", b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n"])
def test_a_socket_that_never_finishes_its_headers_is_closed(tmp_path, sent):
    s = serve(tmp_path, n_shots=1, http_extra={"header_timeout_s": 0.5})
    try:
        host, port = s.url[len("http://"):].split(":")
        with socket.create_connection((host, int(port)), timeout=30) as sock:
            sock.sendall(sent)
            assert sock.recv(1024) == b""          # closed by the server (30 s bound: the test ends)
        # A complete request on a kept-alive connection is answered, then it may idle as usual.
        with httpx.Client(timeout=30) as c:
            assert c.get(s.url + "/api/status").status_code == 200
    finally:
        s.server.stop()
