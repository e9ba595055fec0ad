"""The system section: the daemon (``molt run``) on a rendered snooker session played at its
own 20 fps from a ``file:`` source, as a child process.

Measured: resident memory (``VmRSS`` of ``/proc/PID/status``, with its anonymous and file-backed
parts, sampled every 0.1 s; the peak is reported, and the peak while a shot was being tracked),
from the daemon's event stream (``/api/events``, structured: no log parsing) each shot's
latency from its end (the capture time of the frame on which every ball had been still for the
configured time, ``declared_at`` of its ``shot_end`` event) to its listing by the store (the
time of its ``shot`` event, published once the index lists it), the shots stored (start and end
frames, from the ``shot`` events) against the session's truth, and the frames dropped per ring
(capture, tracking; ``/api/status``). From just before the first shot's strike on, a 50-client
loopback HTTP load (``appliance.bench.http_load.run_load``: polling ``/api/shots/latest`` and
fetching ``shot.x3d``) with its p50/p99 latency and the frames the daemon dropped meanwhile. The
store is seeded with one shot so the clients have an X3D to fetch from the start.

Before the daemon starts, the offline pipeline (with insights) runs over the session's first
shot in this process, so every kernel the daemon needs is in the numba cache: the figures are
the box's steady state, not its first-boot JIT.
"""
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

RSS_LIMIT_MB = 300.0
LATENCY_LIMIT_S = 0.5


def write_session_video(frames: List[Any], fps: float, path: Path, quality: int = 85) -> None:
    """(h, w, 3) uint8 BGR frames -> an MJPG AVI at ``fps`` (what a USB camera's MJPG gives)."""
    import cv2
    h, w = frames[0].shape[:2]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), float(fps), (w, h))
    if not out.isOpened():
        raise RuntimeError(f"{path}: OpenCV cannot write an MJPG AVI here")
    out.set(cv2.VIDEOWRITER_PROP_QUALITY, quality)
    try:
        for f in frames:
            out.write(f)
    finally:
        out.release()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _get_json(url: str, timeout_s: float = 2.0) -> Optional[Dict[str, Any]]:
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as resp:
            return json.loads(resp.read().decode("utf-8"))
    except (OSError, ValueError):
        return None


def run_system(seed: int = 0, shots: int = 3, load_clients: int = 50, load_s: float = 10.0,
               timeout_s: float = 900.0, log: Optional[Callable[[str], None]] = None) -> Dict[str, Any]:
    """Play a rendered snooker session through ``molt run`` and measure it (module docstring).

    seed, shots: the session (``simulate_session("snooker", seed, shots)``, realistic tier).
    load_clients, load_s: the HTTP load (1..200 clients, 0.1..120 s). Returns a JSON-ready dict.
    """
    from appliance.bench.http_load import run_load
    from molt_core.sim import simulate_session

    say = log or (lambda msg: None)
    t0 = time.perf_counter()
    session = simulate_session("snooker", seed, shots=shots, tier="realistic")
    say(f"system: rendered a {len(session.frames)}-frame snooker session ({shots} shots) in "
        f"{time.perf_counter() - t0:.0f} s")
    out: Dict[str, Any] = {"session": {"modality": "snooker", "seed": seed, "shots": shots, "tier": "realistic",
                                       "frames": len(session.frames), "fps": session.fps,
                                       "truth_shots": [[int(s.extra["start_frame"]), int(s.extra["end_frame"])]
                                                       for s in session.shots]}}
    # Compile (or load) every kernel of the offline path here first, so the daemon finds them in
    # the numba cache: the first shot (tracking, reconstruction, insights) and a still start.
    from molt_core.pipeline import PipelineOptions, track_frames
    from molt_core.table import modality_preset
    t0 = time.perf_counter()
    warm = None
    try:
        warm = track_frames(session.frames[:12], modality_preset("snooker"), session.fps, PipelineOptions())
        if session.shots:
            a, b = out["session"]["truth_shots"][0]
            track_frames(session.frames[max(0, a - 2):b + 5], modality_preset("snooker"), session.fps,
                         PipelineOptions())
    except ValueError as exc:
        say(f"system: warm-up tracking failed ({exc}); the daemon may compile its kernels itself")
    out["warmup_s"] = time.perf_counter() - t0
    first_start = out["session"]["truth_shots"][0][0] if out["session"]["truth_shots"] else 0
    with tempfile.TemporaryDirectory(prefix="molt-bench-run-") as tmp:
        if warm is not None:
            _seed_store(Path(tmp) / "var", warm)
        video = Path(tmp) / "session.avi"
        write_session_video(session.frames, session.fps, video)
        fps = session.fps
        del session
        cfg = Path(tmp) / "molt.toml"
        cfg.write_text('[game]\nmodality = "snooker"\n\n[source]\nrealtime = true\n', encoding="utf-8")
        port = _free_port()
        base = f"http://127.0.0.1:{port}"
        cmd = [sys.executable, "-m", "appliance", "run", "--config", str(cfg), "--source", f"file:{video}",
               "--state-dir", str(Path(tmp) / "var"), "--listen", f"127.0.0.1:{port}", "--exit-at-end"]
        out.update(_drive(cmd, base, fps, max(0.0, first_start / fps - 1.0), load_clients, load_s, timeout_s,
                          run_load, say))
    out["shots_missed"], out["shots_invented"] = match_shots(
        [(s["start_frame"], s["end_frame"]) for s in out["shots"]], out["session"]["truth_shots"])
    return out


def match_shots(got: List[Tuple[int, int]], truth: List[Tuple[int, int]], start_tol: int = 3,
                end_tol: int = 10) -> Tuple[List[List[int]], List[List[int]]]:
    """(truth shots no stored shot matches, stored shots matching no truth shot): a match starts
    within ``start_tol`` and ends within ``end_tol`` frames (issue 4's done-when)."""
    def near(a: Tuple[int, int], b: Tuple[int, int]) -> bool:
        return abs(int(a[0]) - int(b[0])) <= start_tol and abs(int(a[1]) - int(b[1])) <= end_tol
    missed = [list(t) for t in truth if not any(near(g, t) for g in got)]
    invented = [list(g) for g in got if not any(near(g, t) for t in truth)]
    return missed, invented


def _seed_store(state_dir: Path, shot: Any) -> None:
    from appliance.store import ShotStore
    from appliance.store.record import ShotMeta, save_shot
    from molt_core.table import modality_preset
    store = ShotStore(state_dir)
    try:
        now = time.time()
        save_shot(store, shot, modality_preset("snooker"), ShotMeta(0, shot.n_frames - 1, now - 1.0, now,
                                                                   source="bench warm-up"))
    finally:
        store.close()


def _events(base: str, stop: threading.Event, out: List[Dict[str, Any]]) -> None:
    """Read the daemon's server-sent events into ``out`` (kind, data, received) until ``stop``."""
    import http.client
    from urllib.parse import urlsplit
    parts = urlsplit(base)
    while not stop.is_set():
        try:
            conn = http.client.HTTPConnection(parts.hostname, parts.port, timeout=2.0)
            conn.request("GET", "/api/events", headers={"Accept": "text/event-stream"})
            resp = conn.getresponse()
            if resp.status != 200:
                conn.close()
                stop.wait(0.2)
                continue
            kind, data = "", ""
            while not stop.is_set():
                try:
                    raw = resp.fp.readline()
                except socket.timeout:
                    continue
                if not raw:
                    break
                line = raw.decode("utf-8", "replace").rstrip("\r\n")
                if line.startswith("event:"):
                    kind = line[6:].strip()
                elif line.startswith("data:"):
                    data += line[5:].strip()
                elif not line and kind:
                    try:
                        payload = json.loads(data) if data else {}
                    except ValueError:
                        payload = {"raw": data}
                    out.append({"kind": kind, "data": payload, "received": time.time()})
                    kind, data = "", ""
            conn.close()
        except (OSError, http.client.HTTPException):
            stop.wait(0.2)


def _drive(cmd: List[str], base: str, fps: float, load_at_s: float, load_clients: int, load_s: float,
           timeout_s: float, run_load: Callable[..., Dict[str, Any]], say: Callable[[str], None]) -> Dict[str, Any]:
    """Run the daemon; the load starts ``load_at_s`` of playback after its first frame."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: List[Tuple[float, str]] = []
    rss: List[Tuple[float, Dict[str, int]]] = []
    events: List[Dict[str, Any]] = []
    statuses: List[Tuple[float, Dict[str, Any]]] = []
    stop = threading.Event()

    def read_log() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append((time.time(), line.rstrip("\n")))

    def sample() -> None:
        from appliance.daemon.memory import resident_kb
        while not stop.is_set():
            kb = resident_kb(str(proc.pid))
            if kb.get("VmRSS"):
                rss.append((time.time(), kb))
            stop.wait(0.1)

    def poll_status() -> None:
        while not stop.is_set():
            st = _get_json(base + "/api/status", timeout_s=2.0)
            if st is not None:
                statuses.append((time.time(), st))
            stop.wait(0.5)

    threads = [threading.Thread(target=read_log, daemon=True), threading.Thread(target=sample, daemon=True),
               threading.Thread(target=_events, args=(base, stop, events), daemon=True),
               threading.Thread(target=poll_status, daemon=True)]
    for t in threads:
        t.start()
    t_start = time.monotonic()
    load: Dict[str, Any] = {"skipped": "the daemon ended before the load was due"}
    try:
        t_play: Optional[float] = None
        while proc.poll() is None and time.monotonic() - t_start < timeout_s:
            if t_play is None and any(st.get("frames_captured", 0) > 0 for _, st in statuses[-3:]):
                t_play = time.monotonic()
            if t_play is not None and time.monotonic() >= t_play + load_at_s:
                load = _load(base, load_clients, load_s, run_load, say)
                break
            time.sleep(0.1)
        try:
            proc.wait(timeout=max(1.0, timeout_s - (time.monotonic() - t_start)))
        except subprocess.TimeoutExpired:
            proc.terminate()
            proc.wait(timeout=30)
            raise RuntimeError(f"molt run did not finish the session within {timeout_s:.0f} s")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        stop.set()
        for t in threads:
            t.join(5.0)
    if proc.returncode != 0:
        tail = " | ".join(line for _, line in lines[-3:])
        raise RuntimeError(f"molt run exited {proc.returncode}: {tail}")
    return _summarise(lines, rss, events, statuses, load, fps)


def _load(base: str, clients: int, seconds: float, run_load: Callable[..., Dict[str, Any]],
          say: Callable[[str], None]) -> Dict[str, Any]:
    keys = ("frames_dropped", "frames_dropped_capture", "frames_dropped_tracking")
    before = _get_json(base + "/api/status") or {}
    say(f"system: {clients} clients for {seconds:.0f} s while the session plays")
    res = run_load(base, clients=clients, duration_s=seconds)
    time.sleep(1.5)  # the daemon publishes its drop counts every 20 frames
    after = _get_json(base + "/api/status") or {}
    for key in keys:
        b, a = before.get(key), after.get(key)
        name = key.replace("frames_dropped", "frames_dropped_during")
        res[name] = None if a is None else int(a) - int(b or 0)
    if not after:
        res["note"] = "the daemon had stopped (end of the session) before the load ended: errors include refused connections"
    return res


def _summarise(lines: List[Tuple[float, str]], rss: List[Tuple[float, Dict[str, int]]], events: List[Dict[str, Any]],
               statuses: List[Tuple[float, Dict[str, Any]]], load: Dict[str, Any], fps: float) -> Dict[str, Any]:
    """The figures from the samples and the event stream (times are Unix seconds)."""
    ends = [e for e in events if e["kind"] == "shot_end"]
    starts = [e for e in events if e["kind"] == "shot_start"]
    shots = []
    for e in events:
        if e["kind"] != "shot" or e["data"].get("source") == "bench warm-up":
            continue
        d = e["data"]
        end = next((x for x in ends if x["data"].get("start_frame") == d.get("start_frame")), None)
        start = next((x for x in starts if x["data"].get("start_frame") == d.get("start_frame")), None)
        declared = None if end is None else end["data"].get("declared_at")
        listed = d.get("time")
        shots.append({"id": d.get("id"), "start_frame": d.get("start_frame"), "end_frame": d.get("end_frame"),
                      "balls": d.get("n_balls"),
                      "latency_s": None if declared is None or listed is None else round(float(listed) - float(declared), 3),
                      "t_start": None if start is None else start["data"].get("time"), "t_listed": listed})
    peak = max(rss, key=lambda r: r[1]["VmRSS"], default=None)
    during: List[Dict[str, int]] = []
    for sh in shots:
        if sh["t_start"] is not None and sh["t_listed"] is not None:
            these = [kb for t, kb in rss if sh["t_start"] <= t <= sh["t_listed"]]
            during += these
            sh["rss_peak_mb"] = round(max(kb["VmRSS"] for kb in these) / 1024.0, 1) if these else None
    shot_peak = max(during, key=lambda kb: kb["VmRSS"], default=None)
    for sh in shots:
        sh.pop("t_start")
        sh.pop("t_listed")
    lat = [sh["latency_s"] for sh in shots if sh["latency_s"] is not None]
    last = statuses[-1][1] if statuses else {}
    notable = [line for _, line in lines if " WARNING " in line or " ERROR " in line]

    def mb(kb: Optional[Dict[str, int]], key: str) -> Optional[float]:
        return None if not kb or key not in kb else round(kb[key] / 1024.0, 1)

    return {
        "rss_peak_mb": mb(peak[1] if peak else None, "VmRSS"),
        "rss_peak_anon_mb": mb(peak[1] if peak else None, "RssAnon"),
        "rss_peak_file_mb": mb(peak[1] if peak else None, "RssFile"),
        "rss_shot_peak_mb": mb(shot_peak, "VmRSS"),
        "rss_shot_peak_anon_mb": mb(shot_peak, "RssAnon"), "rss_shot_peak_file_mb": mb(shot_peak, "RssFile"),
        "rss_limit_mb": RSS_LIMIT_MB, "rss_samples": len(rss),
        "shots_stored": len(shots), "shots": shots,
        "latency_max_s": max(lat) if lat else None, "latency_limit_s": LATENCY_LIMIT_S,
        "frames_dropped_capture": last.get("frames_dropped_capture"),
        "frames_dropped_tracking": last.get("frames_dropped_tracking"),
        "frames_dropped_in_shots": last.get("frames_dropped"),
        "tracking_backlog_max": max((st.get("tracking_backlog") or 0 for _, st in statuses), default=None),
        "http_load": load,
        "events": len(events),
        "log_excerpt": notable[:20],
    }
