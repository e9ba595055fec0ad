"""The daemon's latency figure for ``make bench``: end of a shot to its listing in the store.

``measure_shot_latency`` plays a synthetic session through the real daemon at the camera's frame
rate (frames dropped, not queued, when the box falls behind, as with a camera) and reports, per
shot, the seconds from the end decision (every ball still for ``still_time_s``) to the store
listing the shot, plus the frames dropped. Nothing is printed here; ``molt bench`` prints it.
"""
import tempfile
import time
from typing import Any, Callable, Dict, Optional

from appliance.config import parse_config


def measure_shot_latency(modality: str = "snooker", seed: int = 0, shots: int = 2, tier: str = "realistic",
                         insights: bool = True, open_source: Optional[Callable[..., Any]] = None,
                         make_pipeline: Optional[Callable[..., Any]] = None, timeout_s: float = 600.0) -> Dict[str, Any]:
    """Run ``synth:<modality>?seed=..&shots=..&tier=..`` paced at its frame rate through the daemon.

    Returns ``latencies_s`` (list, one per stored shot), ``max_latency_s``, ``shots_stored``,
    ``frames_captured``, ``frames_dropped`` (capture ring + tracking ring), ``wall_s``.
    open_source / make_pipeline: injectable (tests); default the real source and pipeline.
    """
    from appliance.daemon import Daemon
    from appliance.sdnotify import Notifier
    with tempfile.TemporaryDirectory(prefix="molt-bench-") as state:
        cfg = parse_config({"game": {"modality": modality},
                            "source": {"url": f"synth:{modality}?seed={int(seed)}&shots={int(shots)}&tier={tier}",
                                       "realtime": True},
                            "shot": {"insights": bool(insights)},
                            "store": {"state_dir": state, "min_free_bytes": 0}}, "bench")
        d = Daemon(cfg, notifier=Notifier(""), open_source=open_source, make_pipeline=make_pipeline,
                   exit_at_end=True, install_signals=False, serve_http=False)
        t0 = time.monotonic()
        import threading
        th = threading.Thread(target=d.run, name="molt-bench-daemon", daemon=True)
        th.start()
        th.join(timeout_s)
        if th.is_alive():
            d.request_stop("bench timeout")
            th.join(60)
        lat = list(d.tracker.latencies)
        return {"latencies_s": [round(x, 4) for x in lat], "max_latency_s": round(max(lat), 4) if lat else None,
                "shots_stored": d.tracker.shots_saved, "frames_captured": d.capture.frames_read,
                "frames_dropped": d.ring.dropped + d.tracker.ring.dropped, "wall_s": round(time.monotonic() - t0, 2)}
