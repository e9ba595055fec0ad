"""Bounded connections: uvicorn's h11 protocol with a header deadline and a cap on open sockets.

uvicorn (0.33 on the Nano, and current releases) never closes a connection that has sent
nothing, or only part of its request line and headers: each one holds a file descriptor for
good, and about a thousand of them under the default 1,024-file limit made every shot save fail
with "Too many open files". ``bounded_protocol(header_timeout_s, max_connections)`` is the
protocol class the server runs instead:

- A connection has ``header_timeout_s`` to deliver a complete request line and headers, from
  when it opens and again from the first byte of each further request on a kept-alive
  connection; past it the socket is closed (the idle time between requests stays uvicorn's
  ``timeout_keep_alive``).
- At most ``max_connections`` sockets are open. A connection beyond that closes the oldest one
  that is not inside a request (idle, or still sending its headers), so a flood of idle sockets
  costs its sender its oldest sockets, never the phones' requests; when every open connection
  is inside a request, the newcomer is closed instead.

Together with ``LimitNOFILE=8192`` in the unit, the HTTP side can never take the file
descriptors the store needs.
"""
import time
from typing import Any, Optional

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol


def bounded_protocol(header_timeout_s: float, max_connections: int) -> type:
    """An H11Protocol subclass with the header deadline and the connection cap above.

    header_timeout_s: seconds (0.05..3600) a connection may take to send a request's headers.
    max_connections: open sockets (>= 2) before the oldest idle one is closed.
    """
    if not (0.05 <= float(header_timeout_s) <= 3600.0):
        raise ValueError(f"bounded_protocol: header_timeout_s must be in 0.05..3600 s (got {header_timeout_s!r})")
    if not isinstance(max_connections, int) or isinstance(max_connections, bool) or max_connections < 2:
        raise ValueError(f"bounded_protocol: max_connections must be an integer >= 2 (got {max_connections!r})")
    timeout_s = float(header_timeout_s)
    cap = int(max_connections)

    class BoundedH11Protocol(H11Protocol):
        header_timeout_s = timeout_s
        max_connections = cap

        def connection_made(self, transport: Any) -> None:  # type: ignore[override]
            self._molt_deadline: Optional[Any] = None
            self._molt_opened = time.monotonic()
            self._molt_closed = False
            super().connection_made(transport)
            self._molt_arm()
            if len(self.connections) > cap:
                self._molt_make_room()

        def connection_lost(self, exc: Optional[Exception]) -> None:
            self._molt_disarm()
            super().connection_lost(exc)

        def data_received(self, data: bytes) -> None:
            super().data_received(data)
            if self.conn.their_state is h11.IDLE:
                # Waiting for (more of) a request's headers: the deadline runs, from the first
                # byte of a request that follows an answered one on a kept-alive connection.
                if self._molt_deadline is None and data:
                    self._molt_arm()
            else:
                self._molt_disarm()

        def _molt_idle(self) -> bool:
            """True outside a request: nothing received yet, part of the headers, or between requests."""
            cycle = self.cycle
            return (not self._molt_closed and self.conn.their_state is h11.IDLE
                    and (cycle is None or cycle.response_complete))

        def _molt_arm(self) -> None:
            self._molt_disarm()
            self._molt_deadline = self.loop.call_later(timeout_s, self._molt_header_timeout)

        def _molt_disarm(self) -> None:
            handle = getattr(self, "_molt_deadline", None)
            if handle is not None:
                handle.cancel()
                self._molt_deadline = None

        def _molt_close(self) -> None:
            self._molt_closed = True
            self._molt_disarm()
            # Out of the count at once, so the cap sees the room before connection_lost runs.
            self.connections.discard(self)
            if not self.transport.is_closing():
                self.transport.close()

        def _molt_header_timeout(self) -> None:
            self._molt_deadline = None
            if self.conn.their_state is h11.IDLE and not self.transport.is_closing():
                self._molt_close()

        def _molt_make_room(self) -> None:
            idle = sorted((c for c in list(self.connections)
                           if c is not self and isinstance(c, BoundedH11Protocol) and c._molt_idle()),
                          key=lambda c: c._molt_opened)
            while len(self.connections) > cap and idle:
                idle.pop(0)._molt_close()
            if len(self.connections) > cap:
                self._molt_close()

    return BoundedH11Protocol


__all__ = ["bounded_protocol"]
