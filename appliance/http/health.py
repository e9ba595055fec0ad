"""Liveness, readiness and the metrics beyond the pipeline's own (memory, shots, latency, drops
per ring, the board's temperatures and throttling).

- ``/livez``: 200 while the process answers HTTP at all (for a supervisor: restart when not).
- ``/readyz``: 200 when the box can record a shot now: frames arriving, the store writable with
  room, the server not stopping; else 503 with every reason. ``/healthz`` stays what it was.
- ``ShotMetrics``: counts the shots saved and their latency (wall time from the shot's end,
  ``wall_end``, to its being stored) through the store's ``on_saved`` callback.
- ``system_metrics``: VmRSS/VmHWM from /proc/self/status; every thermal zone's temperature and
  whether it is past its first passive trip point (the kernel throttles there: on the Jetson
  Nano the CPU, GPU and PLL zones of soctherm), and the CPU clock against its maximum.
"""
import bisect
import os
import threading
import time
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

router = APIRouter()

NO_STORE = {"Cache-Control": "no-store"}
LATENCY_BUCKETS_S = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0)


class ShotMetrics:
    """Shots saved since start and a histogram of their latency (s). Thread-safe."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.saved = 0
        self.counts = [0] * (len(LATENCY_BUCKETS_S) + 1)
        self.latency_sum_s = 0.0
        self.latency_n = 0

    def observe(self, meta: Dict[str, Any], now: Optional[float] = None) -> None:
        """One save; a shot completed in place (``revision`` above 1: ShotStore.update) is not a
        new shot and is not counted again."""
        if int(meta.get("revision") or 1) > 1:
            return
        end = meta.get("wall_end")
        with self._lock:
            self.saved += 1
            if isinstance(end, (int, float)) and end > 0:
                lat = max(0.0, (time.time() if now is None else now) - float(end))
                self.counts[bisect.bisect_left(LATENCY_BUCKETS_S, lat)] += 1
                self.latency_sum_s += lat
                self.latency_n += 1

    def attach(self, store: Any) -> None:
        """Observe every save of ``store`` (chained before its existing on_saved callback)."""
        previous = getattr(store, "on_saved", None)

        def on_saved(meta: Dict[str, Any]) -> None:
            self.observe(meta)
            if previous is not None:
                previous(meta)

        store.on_saved = on_saved

    def render(self) -> List[str]:
        with self._lock:
            out = ["# HELP molt_shots_saved_total Shots stored since the box started.",
                   "# TYPE molt_shots_saved_total counter", f"molt_shots_saved_total {self.saved}",
                   "# HELP molt_shot_latency_seconds From a shot's end to its being stored (s).",
                   "# TYPE molt_shot_latency_seconds histogram"]
            total = 0
            for le, n in zip(LATENCY_BUCKETS_S + (float("inf"),), self.counts):
                total += n
                out.append(f'molt_shot_latency_seconds_bucket{{le="{"+Inf" if le == float("inf") else le}"}} {total}')
            out += [f"molt_shot_latency_seconds_sum {self.latency_sum_s!r}", f"molt_shot_latency_seconds_count {self.latency_n}"]
        return out


def _read(path: Path) -> Optional[str]:
    try:
        return path.read_text(encoding="ascii", errors="replace").strip()
    except OSError:
        return None


def process_memory_kb(proc: Path = Path("/proc/self/status")) -> Dict[str, int]:
    """{"VmRSS": kB, "VmHWM": kB} of this process (empty where /proc is absent)."""
    out: Dict[str, int] = {}
    text = _read(proc) or ""
    for line in text.splitlines():
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "VmHWM") and rest.split():
            out[key] = int(rest.split()[0])
    return out


def thermal_zones(sysfs: Path = Path("/sys")) -> List[Tuple[str, float, bool]]:
    """[(zone type, degrees C, past its first passive trip point)] for every readable zone."""
    out = []
    base = sysfs / "class" / "thermal"
    for zone in sorted(base.glob("thermal_zone*")) if base.is_dir() else []:
        temp = _read(zone / "temp")
        if temp is None or not temp.lstrip("-").isdigit():
            continue
        celsius = int(temp) / 1000.0
        passive = []
        for t in zone.glob("trip_point_*_type"):
            if _read(t) == "passive":
                limit = _read(Path(str(t)[:-len("type")] + "temp"))
                if limit is not None and limit.lstrip("-").isdigit():
                    passive.append(int(limit) / 1000.0)
        out.append((_read(zone / "type") or zone.name, celsius, bool(passive) and celsius >= min(passive)))
    return out


def cpu_clock_ratio(sysfs: Path = Path("/sys")) -> Optional[float]:
    """The slowest CPU's current clock over its maximum (1.0: full speed), or None."""
    ratios = []
    for cpu in (sysfs / "devices" / "system" / "cpu").glob("cpu[0-9]*"):
        cur, top = _read(cpu / "cpufreq" / "scaling_cur_freq"), _read(cpu / "cpufreq" / "cpuinfo_max_freq")
        if cur and top and cur.isdigit() and top.isdigit() and int(top) > 0:
            ratios.append(int(cur) / int(top))
    return min(ratios) if ratios else None


def _esc(v: Any) -> str:
    return str(v).replace("\\", "\\\\").replace("\n", "\\n").replace('"', '\\"')


def system_metrics(status: Dict[str, Any], sysfs: Path = Path("/sys"),
                   proc: Path = Path("/proc/self/status")) -> List[str]:
    """The metrics lines for memory, per-ring drops, temperatures and throttling."""
    out: List[str] = []
    mem = process_memory_kb(proc)
    for key, name, text in (("VmRSS", "molt_process_resident_bytes", "Resident memory of the molt process."),
                            ("VmHWM", "molt_process_peak_resident_bytes", "Peak resident memory of the molt process.")):
        if key in mem:
            out += [f"# HELP {name} {text}", f"# TYPE {name} gauge", f"{name} {mem[key] * 1024}"]
    out += ["# HELP molt_ring_frames_dropped_total Frames dropped, by the ring that was full.",
            "# TYPE molt_ring_frames_dropped_total counter",
            f'molt_ring_frames_dropped_total{{ring="capture"}} {int(status.get("frames_dropped_capture") or 0)}',
            f'molt_ring_frames_dropped_total{{ring="tracking"}} {int(status.get("frames_dropped_tracking") or 0)}']
    zones = thermal_zones(sysfs)
    if zones:
        out += ["# HELP molt_thermal_celsius Temperature of each thermal zone (degrees C).",
                "# TYPE molt_thermal_celsius gauge"]
        out += [f'molt_thermal_celsius{{zone="{_esc(z)}"}} {c!r}' for z, c, _ in zones]
        out += ["# HELP molt_thermal_throttled 1 while a zone is past its passive trip point (the kernel slows the clocks).",
                "# TYPE molt_thermal_throttled gauge"]
        out += [f'molt_thermal_throttled{{zone="{_esc(z)}"}} {1 if hot else 0}' for z, _, hot in zones]
    ratio = cpu_clock_ratio(sysfs)
    if ratio is not None:
        out += ["# HELP molt_cpu_clock_ratio The slowest CPU's clock over its maximum (below 1: slowed).",
                "# TYPE molt_cpu_clock_ratio gauge", f"molt_cpu_clock_ratio {round(ratio, 4)!r}"]
    return out


@router.get("/livez")
def livez() -> JSONResponse:
    """200 while the process serves HTTP."""
    return JSONResponse({"ok": True, "pid": os.getpid()}, headers=NO_STORE)


def readiness(svc: Any) -> Tuple[bool, List[str]]:
    """(ready, reasons it is not): frames fresh, the store writable with room, not stopping."""
    reasons = []
    if not svc.status.frames_fresh():
        reasons.append("no frame from the camera in the last 2 s")
    try:
        disk = svc.store.disk_usage()
        floor = int(getattr(svc.store, "min_free_bytes", 0) or 0)
        if disk.get("free_bytes") is not None and int(disk["free_bytes"]) < floor:
            reasons.append(f"the store's disk has {disk['free_bytes']} bytes free, below min_free_bytes={floor}")
    except Exception as exc:  # noqa: BLE001 - any store failure means not ready
        reasons.append(f"the shot store cannot be read: {exc}")
    root = getattr(svc.store, "root", None)
    if root is not None and not os.access(str(root), os.W_OK):
        reasons.append(f"the store folder {root} is not writable")
    stopping = getattr(svc, "stopping", None)
    if stopping is not None and stopping.is_set():
        reasons.append("the server is stopping")
    return not reasons, reasons


@router.get("/readyz")
def readyz(request: Request) -> JSONResponse:
    """200 when a shot played now would be recorded and stored; 503 with the reasons otherwise."""
    ok, reasons = readiness(request.app.state)
    body: Dict[str, Any] = {"ok": ok}
    if reasons:
        body["error"] = "; ".join(reasons)
        body["reasons"] = reasons
    return JSONResponse(body, status_code=200 if ok else 503, headers=NO_STORE)


__all__ = ["ShotMetrics", "router", "readiness", "system_metrics", "thermal_zones", "process_memory_kb"]
