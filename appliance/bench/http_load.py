"""A bounded load from loopback clients: N phones polling the newest shot and fetching its X3D.

``run_load(base_url, clients=50, duration_s=10, interval_s=1.0)`` starts ``clients`` threads,
each with its own keep-alive connection, polling every ``interval_s``: ``GET /api/shots/latest``
then ``GET <its x3d link>`` (gzip accepted, no cache, like a phone opening a new shot), until
``duration_s`` or ``max_requests`` is reached. Returns request counts, errors and latency percentiles in milliseconds. Only
loopback addresses are accepted: this is for measuring the box on itself (``make bench``).
"""
import gzip
import http.client
import ipaddress
import json
import threading
import time
from typing import Any, Dict, List
from urllib.parse import urlsplit

MAX_CLIENTS = 200
MAX_DURATION_S = 120.0


def _loopback_host(base_url: str) -> Any:
    parts = urlsplit(base_url)
    if parts.scheme != "http" or not parts.hostname:
        raise ValueError(f"run_load: base_url must be http://HOST:PORT (got {base_url!r})")
    host = parts.hostname
    if host != "localhost":
        try:
            loop = ipaddress.ip_address(host).is_loopback
        except ValueError:
            loop = False
        if not loop:
            raise ValueError(f"run_load: only loopback targets are allowed (127.0.0.0/8, ::1, localhost); got {host!r}")
    return host, parts.port or 80


def _percentile(sorted_ms: List[float], q: float) -> float:
    if not sorted_ms:
        return float("nan")
    k = min(len(sorted_ms) - 1, max(0, int(round(q / 100.0 * (len(sorted_ms) - 1)))))
    return sorted_ms[k]


def run_load(base_url: str, clients: int = 50, duration_s: float = 10.0, max_requests: int = 200000,
             timeout_s: float = 10.0, interval_s: float = 1.0) -> Dict[str, Any]:
    """Drive the load and return ``requests``, ``errors``, ``bytes``, ``p50_ms``, ``p99_ms``,
    ``max_ms``, ``duration_s``, ``clients``, and the same percentiles per route (``latest``, ``x3d``).

    clients: 1..200 threads; duration_s: 0.1..120 s; max_requests: total cap (>= 1);
    interval_s: 0..60 s from the start of one poll (latest + x3d) to the next, per client (a phone
    polling once a second is 1.0; 0 hammers as fast as the server answers).
    """
    host, port = _loopback_host(base_url)
    if not isinstance(clients, int) or not (1 <= clients <= MAX_CLIENTS):
        raise ValueError(f"run_load: clients must be an integer in 1..{MAX_CLIENTS} (got {clients!r})")
    if not (0.1 <= float(duration_s) <= MAX_DURATION_S):
        raise ValueError(f"run_load: duration_s must be in 0.1..{MAX_DURATION_S} s (got {duration_s!r})")
    if not (0.0 <= float(interval_s) <= 60.0):
        raise ValueError(f"run_load: interval_s must be in 0..60 s (got {interval_s!r})")
    if not isinstance(max_requests, int) or max_requests < 1:
        raise ValueError(f"run_load: max_requests must be an integer >= 1 (got {max_requests!r})")
    lock = threading.Lock()
    lat: Dict[str, List[float]] = {"latest": [], "x3d": []}
    counters = {"requests": 0, "errors": 0, "bytes": 0}
    error_samples: List[str] = []
    t_end = time.monotonic() + float(duration_s)

    def take_slot() -> bool:
        with lock:
            if counters["requests"] >= max_requests:
                return False
            counters["requests"] += 1
            return True

    def record(route: str, ms: float, nbytes: int, err: str = "") -> None:
        with lock:
            if err:
                counters["errors"] += 1
                if len(error_samples) < 10:
                    error_samples.append(err)
            else:
                lat[route].append(ms)
                counters["bytes"] += nbytes

    def one(conn: http.client.HTTPConnection, path: str, route: str) -> bytes:
        t0 = time.perf_counter()
        conn.request("GET", path, headers={"Accept-Encoding": "gzip", "Cache-Control": "no-cache"})
        resp = conn.getresponse()
        body = resp.read()
        ms = (time.perf_counter() - t0) * 1000.0
        wire = len(body)
        if resp.getheader("Content-Encoding", "") == "gzip":
            body = gzip.decompress(body)
        if resp.status != 200:
            record(route, ms, 0, f"{route}: HTTP {resp.status}")
            return b""
        record(route, ms, wire)
        return body

    def client() -> None:
        conn = http.client.HTTPConnection(host, port, timeout=timeout_s)
        try:
            next_poll = time.monotonic()
            while time.monotonic() < t_end:
                wait = next_poll - time.monotonic()
                if wait > 0:
                    time.sleep(min(wait, max(0.0, t_end - time.monotonic())))
                    if time.monotonic() >= t_end:
                        break
                next_poll = time.monotonic() + float(interval_s)
                if not take_slot():
                    break
                try:
                    body = one(conn, "/api/shots/latest", "latest")
                    if not body or time.monotonic() >= t_end or not take_slot():
                        continue
                    link = json.loads(body.decode("utf-8"))["links"]["x3d"]
                    one(conn, link, "x3d")
                except (OSError, EOFError, http.client.HTTPException, ValueError, KeyError) as exc:
                    record("latest", 0.0, 0, f"{type(exc).__name__}: {exc}")
                    conn.close()
                    conn = http.client.HTTPConnection(host, port, timeout=timeout_s)
        finally:
            conn.close()

    started = time.monotonic()
    threads = [threading.Thread(target=client, name=f"load-{k}", daemon=True) for k in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(float(duration_s) + timeout_s + 5.0)
    elapsed = time.monotonic() - started
    everything = sorted(lat["latest"] + lat["x3d"])
    out: Dict[str, Any] = {
        "clients": clients, "duration_s": round(elapsed, 3), "requests": counters["requests"],
        "ok": len(everything), "errors": counters["errors"], "error_samples": error_samples,
        "bytes": counters["bytes"], "p50_ms": _percentile(everything, 50), "p99_ms": _percentile(everything, 99),
        "max_ms": everything[-1] if everything else float("nan"),
    }
    for route, values in lat.items():
        values.sort()
        out[route] = {"ok": len(values), "p50_ms": _percentile(values, 50), "p99_ms": _percentile(values, 99)}
    return out


__all__ = ["run_load"]
