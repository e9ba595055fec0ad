"""GET /api/events: server-sent events from the EventBus, one per new shot and per state change.

Each client gets its own bounded bus queue (a slow phone loses its oldest events, it never
holds up the pipeline). The stream opens with a ``status`` event (the current snapshot and the
newest shot id), sends every bus event as ``event: <kind>`` with JSON ``data``, drops a
``shot`` event whose id and revision it already sent (the store and the daemon may both announce
a shot; a shot completed in place comes again with a higher ``revision``),
sends a ``: keep-alive`` comment when idle, and ends when the app is stopping.

At most MAX_CLIENTS streams are open, and ``per_client`` from one client address (a phone, or a
page that would hold every slot). Every event's ``id`` is the newest shot id the stream has
announced (``0`` before any), so a browser reconnecting with ``Last-Event-ID`` says which shot it
has: when the store's newest shot differs, the stream sends it as a ``shot`` event right after
``status`` (a phone that slept through a shot gets it). Without the header nothing is sent
twice: the ``status`` event carries ``latest_shot_id``.
"""
import asyncio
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

    def __init__(self, bus: Any, keepalive_s: float, stopping: threading.Event, per_client: int = MAX_CLIENTS,
                 store: Any = None) -> None:
        self.bus = bus
        self.keepalive_s = float(keepalive_s)
        self.stopping = stopping
        self.per_client = int(per_client)
        self.store = store
        self._lock = threading.Lock()
        self.clients = 0
        self._by_client: Dict[str, int] = {}

    def try_open(self, client: str = "") -> Optional[str]:
        """Count a stream in; None when it may open, else why not (for the 503)."""
        with self._lock:
            if self.clients >= MAX_CLIENTS:
                return f"too many event streams open ({MAX_CLIENTS}); retry later"
            if self._by_client.get(client, 0) >= self.per_client:
                return (f"too many event streams from {client or 'this client'} ({self.per_client}, "
                        f"http.max_event_streams_per_client); retry later")
            self.clients += 1
            self._by_client[client] = self._by_client.get(client, 0) + 1
            return None

    def release(self, client: str = "") -> None:
        """Count a stream out (the stream does it itself when it ends)."""
        with self._lock:
            self.clients -= 1
            left = self._by_client.get(client, 0) - 1
            if left > 0:
                self._by_client[client] = left
            else:
                self._by_client.pop(client, None)

    def missed_shot(self, last_event_id: Optional[str], latest_id: Optional[str]) -> Optional[Dict[str, Any]]:
        """The newest shot's metadata when a reconnecting client's Last-Event-ID is another shot
        (reads the store: call it on a worker thread)."""
        if last_event_id is None or not latest_id or last_event_id.strip() == latest_id or self.store is None:
            return None
        try:
            return dict(self.store.get(latest_id))
        except KeyError:  # deleted meanwhile
            return None

    @staticmethod
    def format(kind: str, data: Dict[str, Any], event_id: Optional[Any] = None) -> str:
        lines = []
        if event_id is not None:
            lines.append(f"id: {event_id}")
        lines.append(f"event: {kind}")
        lines.append("data: " + json.dumps(data, separators=(",", ":"), default=str))
        return "\n".join(lines) + "\n\n"

    async def stream(self, request: Request, hello: Dict[str, Any], client: str = "",
                     missed: Optional[Dict[str, Any]] = None) -> AsyncIterator[str]:
        """The event stream body (the caller has already counted it in with ``try_open(client)``).

        missed: the newest shot a reconnecting client lacks (``missed_shot`` of its Last-Event-ID)."""
        q = self.bus.subscribe() if self.bus is not None else None
        sent_shots = set()
        newest = hello.get("latest_shot_id") or "0"
        if hello.get("latest_shot_id"):
            sent_shots.add((hello["latest_shot_id"], 1))
        try:
            yield f"retry: {RETRY_MS}\n\n"
            yield self.format("status", hello, newest)
            if missed is not None:
                yield self.format("shot", missed, newest)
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
                        newest = str(sid)
                    data.setdefault("time", ev.get("time"))
                    yield self.format(kind, data, newest)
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
            self.release(client)




__all__ = ["EventStreams", "MAX_CLIENTS"]
