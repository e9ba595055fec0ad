"""Running the app under uvicorn: a Server that ends the event streams on shutdown, and a thread.

Open event streams never finish by themselves, and uvicorn waits for every response before it
stops; ``MoltServer`` first sets the app's ``stopping`` event, which every stream checks, so a
shutdown takes well under a second. The daemon and the tests run the app through it.
"""
import inspect
import socket
import threading
import time
from typing import Any, Optional

import uvicorn

from appliance.http.connections import bounded_protocol

HEARTBEAT_MAX_AGE_S = 10.0
ACCEPT_BACKLOG = 64


def request_stop(app: Any) -> None:
    """Tell the app's event streams to end (idempotent)."""
    stopping = getattr(getattr(app, "state", None), "stopping", None)
    if stopping is not None:
        stopping.set()


class MoltServer(uvicorn.Server):
    """uvicorn.Server that ends the app's event streams before waiting for open connections."""

    def __init__(self, config: uvicorn.Config, app: Any = None) -> None:
        super().__init__(config)
        self._molt_app = app if app is not None else config.app

    async def shutdown(self, *args: Any, **kwargs: Any) -> None:
        request_stop(self._molt_app)
        await super().shutdown(*args, **kwargs)


def bind_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on host:port (port 0: a free port); errors name the address."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    # proto=IPPROTO_TCP matters: asyncio sets TCP_NODELAY only on sockets that say TCP, and
    # without it a response written in two pieces waits 40 ms for the client's delayed ACK.
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise OSError(exc.errno, f"cannot listen on {host}:{port}: {exc.strerror}") from None
    sock.listen(ACCEPT_BACKLOG)
    sock.setblocking(False)
    return sock


class ServerThread:
    """The app served by uvicorn on its own thread (for the daemon and the tests).

    ``start()`` returns once the socket is bound and uvicorn has started; ``url`` is the base
    URL; ``stop()`` shuts down (event streams included) and joins the thread. ``answering()``
    is True while the thread runs and its event loop ticks (the app's heartbeat).

    header_timeout_s, max_connections: see ``appliance.http.connections`` (default: the app's
    ``config.http`` values, else 10 s and 256).
    """

    def __init__(self, app: Any, host: str = "127.0.0.1", port: int = 0, log_level: str = "warning",
                 graceful_timeout_s: float = 5.0, header_timeout_s: Optional[float] = None,
                 max_connections: Optional[int] = None) -> None:
        self.app = app
        self.host = host
        self.sock = bind_socket(host, port)
        self.port = int(self.sock.getsockname()[1])
        kwargs = {}
        if "timeout_graceful_shutdown" in inspect.signature(uvicorn.Config).parameters:  # uvicorn >= 0.24
            kwargs["timeout_graceful_shutdown"] = graceful_timeout_s
        http_cfg = getattr(getattr(getattr(app, "state", None), "config", None), "http", None)
        if header_timeout_s is None:
            header_timeout_s = float(getattr(http_cfg, "header_timeout_s", 10.0))
        if max_connections is None:
            max_connections = int(getattr(http_cfg, "max_connections", 256))
        protocol = bounded_protocol(header_timeout_s, int(max_connections))
        # The protocol keeps the sockets at max_connections; uvicorn's own limit (a 503 at that
        # many connections or running requests) stays one above it, as the backstop for requests.
        # backlog: asyncio accepts up to this many sockets per loop pass before any protocol
        # sees them (uvicorn's 2048 let a burst take every file before the cap could act).
        config = uvicorn.Config(app, log_level=log_level, lifespan="on", access_log=False, http=protocol,
                                limit_concurrency=int(max_connections) + 1, timeout_keep_alive=5,
                                backlog=ACCEPT_BACKLOG, **kwargs)
        self.server = MoltServer(config, app=app)
        self._thread: Optional[threading.Thread] = None
        self.error: Optional[BaseException] = None

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"http://{host}:{self.port}"

    def answering(self, max_age_s: float = HEARTBEAT_MAX_AGE_S) -> bool:
        """True while the server thread runs, has not failed, and its event loop ticked within
        ``max_age_s`` (the app's lifespan updates ``app.state.heartbeat_monotonic`` every second)."""
        if self.error is not None or self._thread is None or not self._thread.is_alive():
            return False
        beat = getattr(getattr(self.app, "state", None), "heartbeat_monotonic", None)
        return beat is not None and time.monotonic() - float(beat) <= max_age_s

    def _run(self) -> None:
        try:
            self.server.run(sockets=[self.sock])
        except BaseException as exc:  # reported by start()/stop()
            self.error = exc

    def start(self, timeout_s: float = 20.0) -> "ServerThread":
        self._thread = threading.Thread(target=self._run, name="molt-http", daemon=True)
        self._thread.start()
        waited = 0.0
        while not self.server.started:
            if self.error is not None or not self._thread.is_alive():
                raise RuntimeError(f"HTTP server on {self.url} failed to start: {self.error!r}")
            if waited > timeout_s:
                raise RuntimeError(f"HTTP server on {self.url} did not start within {timeout_s} s")
            self._thread.join(0.02)
            waited += 0.02
        return self

    def stop(self, timeout_s: float = 15.0) -> None:
        request_stop(self.app)
        self.server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                raise RuntimeError(f"HTTP server on {self.url} did not stop within {timeout_s} s")
        try:
            self.sock.close()
        except OSError:  # pragma: no cover
            pass

    def __enter__(self) -> "ServerThread":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()


__all__ = ["MoltServer", "ServerThread", "bind_socket", "request_stop"]
