"""What the running box publishes (status, events) and how it is told to act (controller).

The pipeline writes ``Status`` and publishes on the ``EventBus``; the HTTP API, the SSE stream
and the serial panel read them. Commands from the admin API and from the panel go through
one ``Controller``, so both act through the same paths.
"""
import queue
import threading
import time
from typing import Any, Dict, List, Optional

# "starting": the daemon is loading its kernels (appliance.daemon.warmup) and records no shot yet.
STATES = ("idle", "armed", "shot", "processing", "starting")


class EventBus:
    """Thread-safe fan-out of small events to any number of bounded subscriber queues.

    A subscriber that does not keep up loses its oldest events rather than blocking the
    publisher (the capture and tracking threads publish).
    """

    def __init__(self, max_queue: int = 256) -> None:
        self._lock = threading.Lock()
        self._subs: List["queue.Queue[Dict[str, Any]]"] = []
        self._max = max_queue

    def subscribe(self) -> "queue.Queue[Dict[str, Any]]":
        q: "queue.Queue[Dict[str, Any]]" = queue.Queue(self._max)
        with self._lock:
            self._subs.append(q)
        return q

    def unsubscribe(self, q: "queue.Queue[Dict[str, Any]]") -> None:
        with self._lock:
            if q in self._subs:
                self._subs.remove(q)

    def publish(self, kind: str, data: Optional[Dict[str, Any]] = None) -> None:
        event = {"kind": kind, "time": time.time(), "data": dict(data or {})}
        with self._lock:
            subs = list(self._subs)
        for q in subs:
            while True:
                try:
                    q.put_nowait(event)
                    break
                except queue.Full:
                    try:
                        q.get_nowait()
                    except queue.Empty:
                        pass


class Status:
    """The live status of the box, updated by the pipeline, read as a snapshot dict.

    Keys: state, camera_connected, capture_fps, tracking_fps, frames_captured, frames_dropped,
    frame_errors (frames the frame loop failed on), modality, source, last_shot_id, last_shot_time, last_frame_monotonic, baize_confidence,
    version. ``update`` publishes a ``state`` event on the bus when ``state`` or ``modality``
    changes.
    """

    def __init__(self, bus: Optional[EventBus] = None, **initial: Any) -> None:
        from molt_core import __version__
        self._lock = threading.Lock()
        self._bus = bus
        self._data: Dict[str, Any] = {
            "state": "idle", "camera_connected": False, "capture_fps": 0.0, "tracking_fps": 0.0,
            "frames_captured": 0, "frames_dropped": 0, "frame_errors": 0, "modality": None, "source": None,
            "last_shot_id": None, "last_shot_time": None, "last_frame_monotonic": None,
            "baize_confidence": None, "version": __version__,
        }
        self._data.update(initial)

    def update(self, **changes: Any) -> None:
        with self._lock:
            old_state, old_mod = self._data.get("state"), self._data.get("modality")
            self._data.update(changes)
            new_state, new_mod = self._data.get("state"), self._data.get("modality")
        if self._bus is not None:
            if new_state != old_state:
                self._bus.publish("state", {"state": new_state})
            if new_mod != old_mod:
                self._bus.publish("modality", {"modality": new_mod})

    def snapshot(self) -> Dict[str, Any]:
        with self._lock:
            return dict(self._data)

    def frames_fresh(self, max_age_s: float = 2.0) -> bool:
        """True while frames keep arriving (for /healthz)."""
        t = self.snapshot().get("last_frame_monotonic")
        return t is not None and (time.monotonic() - t) <= max_age_s


class Controller:
    """The actions an operator can take; the daemon provides the real implementation.

    Every method raises ``ValueError`` with a message naming the bad value, or ``KeyError``
    for an unknown shot id. This base class acts on a store and a status only (used by tests
    and by the HTTP app when run without a daemon).
    """

    def __init__(self, store: Any = None, status: Optional[Status] = None) -> None:
        self.store = store
        self.status = status

    def set_modality(self, name: str) -> None:
        from molt_core.table import MODALITIES
        if name not in MODALITIES:
            raise ValueError(f"unknown modality {name!r}; allowed: {', '.join(MODALITIES)}")
        if self.status is not None:
            self.status.update(modality=name)

    def pin(self, shot_id: str, pinned: bool = True) -> None:
        self.store.pin(shot_id, pinned)

    def pin_last(self) -> str:
        latest = self.store.latest()
        if latest is None:
            raise KeyError("no shot stored yet")
        self.store.pin(latest["id"], True)
        return latest["id"]

    def delete(self, shot_id: str) -> None:
        self.store.delete(shot_id)

    def refind_baize(self) -> None:
        """Ask the pipeline to re-find the baize on the next still frame."""
