"""The system section: the daemon (``molt run``) on a rendered snooker session played at its
own 20 fps from a ``file:`` source, as a child process.

Measured: resident memory (``VmRSS`` of ``/proc/PID/status``, sampled every 0.1 s; the peak is
reported, and the peak while a shot was being tracked), the latency from each shot's end (last
ball still for the configured time) to its listing by the store and the frames dropped per shot
(both from the daemon's ``shot ... stored`` log lines), and, from just before the first shot's
strike on, a 50-client loopback HTTP load (``appliance.http.loadtest.run_load``: polling
``/api/shots/latest`` and fetching ``shot.x3d``) with its p50/p99 latency and the frames the
daemon dropped meanwhile (``frames_dropped`` of ``/api/status`` before and after). The store is
seeded with one shot (the warm-up's track of the session's first frames) so the clients have an
X3D to fetch from the start.
"""
import json
import os
import re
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
STORED = re.compile(r"shot (\S+) stored \(frames (\d+)-(\d+), (\d+) balls, (\d+) frames dropped(?:, (\d+) ms after the end)?\)")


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


def _rss_kb(pid: int) -> Optional[int]:
    try:
        with open(f"/proc/{pid}/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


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
    from appliance.http.loadtest import run_load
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
    # the numba cache: the figures are the box's steady state, not its first-boot JIT.
    from molt_core.pipeline import PipelineOptions, track_frames
    from molt_core.table import modality_preset
    t0 = time.perf_counter()
    warm = None
    try:
        warm = track_frames(session.frames[:12], modality_preset("snooker"), session.fps, PipelineOptions())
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
    return out


def _seed_store(state_dir: Path, shot: Any) -> None:
    from appliance.shot_record import ShotMeta, save_shot
    from appliance.store import ShotStore
    from molt_core.table import modality_preset
    store = ShotStore(state_dir)
    try:
        now = time.time()
        save_shot(store, shot, modality_preset("snooker"), ShotMeta(0, shot.n_frames - 1, now - 1.0, now,
                                                                   source="bench warm-up"))
    finally:
        store.close()


def _drive(cmd: List[str], base: str, fps: float, load_at_s: float, load_clients: int, load_s: float,
           timeout_s: float, run_load: Callable[..., Dict[str, Any]], say: Callable[[str], None]) -> Dict[str, Any]:
    """Run the daemon; the load starts ``load_at_s`` of playback after its first frame."""
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines: List[Tuple[float, str]] = []
    rss: List[Tuple[float, int]] = []
    stop = threading.Event()

    def read_log() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.append((time.monotonic(), line.rstrip("\n")))

    def sample() -> None:
        while not stop.is_set():
            kb = _rss_kb(proc.pid)
            if kb is not None:
                rss.append((time.monotonic(), kb))
            stop.wait(0.1)

    threads = [threading.Thread(target=read_log, daemon=True), threading.Thread(target=sample, daemon=True)]
    for t in threads:
        t.start()
    t_start = time.monotonic()
    load: Dict[str, Any] = {"skipped": "the daemon ended before the load was due"}
    try:
        while proc.poll() is None and time.monotonic() - t_start < timeout_s:
            t_play = next((t for t, line in lines if "first frame:" in line), None)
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
    return _summarise(lines, rss, load, fps)


def _load(base: str, clients: int, seconds: float, run_load: Callable[..., Dict[str, Any]],
          say: Callable[[str], None]) -> Dict[str, Any]:
    before = (_get_json(base + "/api/status") or {}).get("frames_dropped")
    say(f"system: {clients} clients for {seconds:.0f} s while the session plays")
    res = run_load(base, clients=clients, duration_s=seconds)
    time.sleep(1.5)  # the daemon publishes frames_dropped every 20 frames
    after = (_get_json(base + "/api/status") or {}).get("frames_dropped")
    res["frames_dropped_during"] = None if before is None or after is None else int(after) - int(before)
    if after is None:
        res["note"] = "the daemon had stopped (end of the session) before the load ended: errors include refused connections"
    return res


def _summarise(lines: List[Tuple[float, str]], rss: List[Tuple[float, int]], load: Dict[str, Any],
               fps: float) -> Dict[str, Any]:
    shots = []
    for t, line in lines:
        m = STORED.search(line)
        if m:
            shots.append({"id": m.group(1), "start_frame": int(m.group(2)), "end_frame": int(m.group(3)),
                          "balls": int(m.group(4)), "frames_dropped": int(m.group(5)),
                          "latency_s": None if m.group(6) is None else int(m.group(6)) / 1000.0, "t": t})
    # a shot is "being tracked" from its start frame's playback time to its listing
    peak_kb = max((kb for _, kb in rss), default=None)
    t_play = next((t for t, line in lines if "first frame:" in line), None)
    during: List[int] = []
    if t_play is not None:
        for s in shots:
            a = t_play + s["start_frame"] / fps
            during += [kb for t, kb in rss if a <= t <= s["t"]]
    lat = [s["latency_s"] for s in shots if s["latency_s"] is not None]
    for s in shots:
        s.pop("t")
    notable = [line for _, line in lines if " WARNING " in line or " ERROR " in line or STORED.search(line)]
    return {
        "rss_peak_mb": None if peak_kb is None else peak_kb / 1024.0,
        "rss_shot_peak_mb": max(during) / 1024.0 if during else None,
        "rss_limit_mb": RSS_LIMIT_MB, "rss_samples": len(rss),
        "shots_stored": len(shots), "shots": shots,
        "latency_max_s": max(lat) if lat else None, "latency_limit_s": LATENCY_LIMIT_S,
        "frames_dropped_in_shots": sum(s["frames_dropped"] for s in shots),
        "http_load": load,
        "log_excerpt": notable[:20],
    }
