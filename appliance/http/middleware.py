"""Pure-ASGI middleware of the box's HTTP app: body size limit, request counting, gzip, headers.

Pure ASGI (not BaseHTTPMiddleware) so the server-sent event stream is never buffered.
"""
import json
import threading
from typing import Any, Callable, Dict, List

from starlette.middleware.gzip import GZipMiddleware

Scope = Dict[str, Any]
App = Callable[..., Any]

# Scripts and styles only from the box itself. X_ITE compiles shaders and evaluates X3D Script
# nodes (none in our scenes), and builds blob: workers; connect-src 'self' keeps fetches local.
CONTENT_SECURITY_POLICY = ("default-src 'self'; script-src 'self' 'unsafe-eval' 'wasm-unsafe-eval' blob:; "
                           "worker-src 'self' blob:; style-src 'self' 'unsafe-inline'; "
                           "img-src 'self' data: blob:; font-src 'self' data:; connect-src 'self' data: blob:; "
                           "object-src 'none'; frame-ancestors 'none'; base-uri 'self'")


async def _send_json(send: Callable[..., Any], status: int, payload: Dict[str, Any]) -> None:
    body = json.dumps(payload).encode("utf-8")
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})


class BodyLimitMiddleware:
    """Refuse request bodies over ``max_bytes`` with 413 (by Content-Length, or while reading a
    chunked body), before the route sees any of it. Bodies are read whole (they are tiny)."""

    def __init__(self, app: App, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = int(max_bytes)

    async def __call__(self, scope: Scope, receive: Callable[..., Any], send: Callable[..., Any]) -> None:
        if scope["type"] != "http" or scope["method"] in ("GET", "HEAD", "OPTIONS"):
            await self.app(scope, receive, send)
            return
        too_big = {"error": f"request body over the limit of {self.max_bytes} bytes (http.max_body_bytes)"}
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    await _send_json(send, 400, {"error": "invalid Content-Length header"})
                    return
                if declared > self.max_bytes:
                    await _send_json(send, 413, too_big)
                    return
        chunks: List[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                return
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_bytes:
                await _send_json(send, 413, too_big)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        body = b"".join(chunks)
        replayed = False

        async def replay() -> Dict[str, Any]:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


class ResponseCounts:
    """Responses sent, by status code, for /metrics (thread-safe snapshot)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._by_status: Dict[int, int] = {}

    def add(self, code: int) -> None:
        with self._lock:
            self._by_status[code] = self._by_status.get(code, 0) + 1

    def snapshot(self) -> Dict[int, int]:
        with self._lock:
            return dict(self._by_status)


class RequestCounter:
    """Counts every response's status code into a ``ResponseCounts``."""

    def __init__(self, app: App, counts: ResponseCounts) -> None:
        self.app = app
        self.counts = counts

    async def __call__(self, scope: Scope, receive: Callable[..., Any], send: Callable[..., Any]) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def counting_send(message: Dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                self.counts.add(int(message["status"]))
            await send(message)

        await self.app(scope, receive, counting_send)


class SecurityHeaders:
    """Adds nosniff, a same-origin Content-Security-Policy and no-referrer to every response."""

    def __init__(self, app: App) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Callable[..., Any], send: Callable[..., Any]) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def with_headers(message: Dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                names = {k.lower() for k, _ in headers}
                extra = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer"),
                         (b"content-security-policy", CONTENT_SECURITY_POLICY.encode())]
                headers += [(k, v) for k, v in extra if k not in names]
                message = dict(message, headers=headers)
            await send(message)

        await self.app(scope, receive, with_headers)


class GzipExceptEvents:
    """Starlette's GZipMiddleware for everything but the event stream (which must flush at once)."""

    def __init__(self, app: App, minimum_size: int = 1000, skip_paths: tuple = ("/api/events",)) -> None:
        self.app = app
        self.gzip = GZipMiddleware(app, minimum_size=minimum_size)
        self.skip_paths = skip_paths

    async def __call__(self, scope: Scope, receive: Callable[..., Any], send: Callable[..., Any]) -> None:
        if scope["type"] == "http" and scope.get("path") in self.skip_paths:
            await self.app(scope, receive, send)
        else:
            await self.gzip(scope, receive, send)


__all__ = ["BodyLimitMiddleware", "RequestCounter", "ResponseCounts", "SecurityHeaders", "GzipExceptEvents",
           "CONTENT_SECURITY_POLICY"]
