"""GET /api/events: server-sent events from the EventBus, one per new shot and per state change.

Each client gets its own bounded bus queue (a slow phone loses its oldest events, it never
holds up the pipeline). The stream opens with a ``status`` event (the current snapshot and the
newest shot id), sends every bus event as ``event: <kind>`` with JSON ``data``, drops a
``shot`` event whose id and revision it already sent (the store and the daemon may both announce
a shot; a shot completed in place comes again with a higher ``revision``),
sends a ``: keep-alive`` comment when idle, and ends when the app is stopping.
"""
import asyncio
import itertools
import json
import queue
import threading
from typing import Any, AsyncIterator, Dict, Optional

from starlette.requests import Request

POLL_S = 0.2
MAX_CLIENTS = 64
RETRY_MS = 3000


class EventStreams:
    """Counts open streams and formats them; one per app."""

    def __init__(self, bus: Any, keepalive_s: float, stopping: threading.Event) -> None:
        self.bus = bus
        self.keepalive_s = float(keepalive_s)
        self.stopping = stopping
        self._lock = threading.Lock()
        self.clients = 0
        self._ids = itertools.count(1)

    def try_open(self) -> bool:
        with self._lock:
            if self.clients >= MAX_CLIENTS:
                return False
            self.clients += 1
            return True

    def release(self) -> None:
        """Count a stream out (the stream does it itself when it ends)."""
        with self._lock:
            self.clients -= 1

    @staticmethod
    def format(kind: str, data: Dict[str, Any], event_id: Optional[int] = None) -> str:
        lines = []
        if event_id is not None:
            lines.append(f"id: {event_id}")
        lines.append(f"event: {kind}")
        lines.append("data: " + json.dumps(data, separators=(",", ":"), default=str))
        return "\n".join(lines) + "\n\n"

    async def stream(self, request: Request, hello: Dict[str, Any]) -> AsyncIterator[str]:
        """The event stream body (the caller has already counted it in with ``try_open``)."""
        q = self.bus.subscribe() if self.bus is not None else None
        sent_shots = set()
        if hello.get("latest_shot_id"):
            sent_shots.add((hello["latest_shot_id"], 1))
        try:
            yield f"retry: {RETRY_MS}\n\n"
            yield self.format("status", hello, next(self._ids))
            loop = asyncio.get_running_loop()
            idle_since = loop.time()
            while not self.stopping.is_set():
                sent = False
                while q is not None:
                    try:
                        ev = q.get_nowait()
                    except queue.Empty:
                        break
                    data = dict(ev.get("data") or {})
                    kind = str(ev.get("kind") or "message")
                    if kind == "shot":
                        sid = (data.get("id") or data.get("shot_id"), int(data.get("revision") or 1))
                        if sid in sent_shots:
                            continue
                        sent_shots.add(sid)
                    data.setdefault("time", ev.get("time"))
                    yield self.format(kind, data, next(self._ids))
                    sent = True
                now = loop.time()
                if sent:
                    idle_since = now
                elif now - idle_since >= self.keepalive_s:
                    yield ": keep-alive\n\n"
                    idle_since = now
                if await request.is_disconnected():
                    break
                await asyncio.sleep(POLL_S)
        finally:
            if q is not None:
                self.bus.unsubscribe(q)
            self.release()


__all__ = ["EventStreams", "MAX_CLIENTS"]
