"""Pure-ASGI guards in front of every route: no Range requests, and only the box's own host names.

``StripRange``: the box never serves partial content, and Starlette 0.41.3 (the Nano's lock:
the fixed releases need Python >= 3.9) parses ``Range`` with a regex that backtracks for
seconds on a 15 KB header while holding the GIL (CVE-2025-62727), freezing every thread. The
``Range`` and ``If-Range`` headers are removed before any route or static file sees them, so
every response is the whole 200.

``HostAllowList``: a page on the club network can point its own domain at the box (DNS
rebinding) and read every open route from a phone's browser. A request is served only when its
``Host`` names the box: localhost, the host name and its mDNS ``.local`` name, an address of the
box (the one the request arrived on, or one the host name resolves to) or a name listed in
``http.allowed_hosts`` (``"*"`` turns the check off). Anything else is a 421 naming the host.
"""
import ipaddress
import json
import socket
from typing import Any, Callable, Dict, FrozenSet, Iterable, Optional

Scope = Dict[str, Any]
App = Callable[..., Any]

STRIPPED = (b"range", b"if-range")
LOCAL_NAMES = ("localhost", "localhost.localdomain", "ip6-localhost")


class StripRange:
    """Removes Range and If-Range from every HTTP request's headers."""

    def __init__(self, app: App) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Callable[..., Any], send: Callable[..., Any]) -> None:
        if scope["type"] == "http":
            headers = scope.get("headers") or ()
            if any(name in STRIPPED for name, _ in headers):
                scope = dict(scope, headers=[(n, v) for n, v in headers if n not in STRIPPED])
        await self.app(scope, receive, send)


def box_names(extra: Iterable[str] = ()) -> FrozenSet[str]:
    """The host names (lower case, no trailing dot) and addresses that name this box: localhost,
    the host name, ``<host name>.local`` (avahi's mDNS name), what the host name resolves to,
    and ``extra`` (http.allowed_hosts)."""
    names = set(LOCAL_NAMES)
    hostname = socket.gethostname().strip().lower().rstrip(".")
    if hostname:
        short = hostname.split(".")[0]
        names.update({hostname, short, short + ".local"})
        try:
            for info in socket.getaddrinfo(hostname, None):
                names.add(_normal_address(str(info[4][0])))
        except OSError:  # a name that does not resolve is still the box's name
            pass
    names.update(_normal_host(h) for h in extra)
    return frozenset(n for n in names if n)


def _normal_host(host: str) -> str:
    host = host.strip().lower().rstrip(".")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    return _normal_address(host)


def _normal_address(host: str) -> str:
    try:
        return str(ipaddress.ip_address(host.split("%", 1)[0]))
    except ValueError:
        return host


def host_of(header: str) -> str:
    """The host part of a Host header (port and IPv6 brackets removed), normalised."""
    value = header.strip()
    if value.startswith("["):
        end = value.find("]")
        return _normal_host(value[:end + 1] if end > 0 else value)
    return _normal_host(value.rsplit(":", 1)[0] if value.count(":") == 1 else value)


class HostAllowList:
    """421 for a request whose Host header does not name the box (see the module docstring).

    names: the allowed names and addresses (``box_names()``), or None to allow every host.
    """

    def __init__(self, app: App, names: Optional[FrozenSet[str]]) -> None:
        self.app = app
        self.names = names

    def allowed(self, scope: Scope) -> Optional[str]:
        """None when the request may be served, else the refused host."""
        if self.names is None:
            return None
        raw = next((v for n, v in scope.get("headers") or () if n == b"host"), None)
        if raw is None:  # HTTP/1.0 without Host: no browser, so no rebinding
            return None
        host = host_of(raw.decode("latin-1"))
        if host in self.names:
            return None
        try:
            address = ipaddress.ip_address(host)
        except ValueError:
            return host
        server = scope.get("server") or (None,)
        if address.is_loopback or (server[0] is not None and _normal_address(str(server[0])) == host):
            return None
        return host

    async def __call__(self, scope: Scope, receive: Callable[..., Any], send: Callable[..., Any]) -> None:
        if scope["type"] == "http":
            refused = self.allowed(scope)
            if refused is not None:
                body = json.dumps({"error": f"host {refused!r} does not name this box; add it to "
                                            f"http.allowed_hosts to serve it"}).encode("utf-8")
                await send({"type": "http.response.start", "status": 421,
                            "headers": [(b"content-type", b"application/json"),
                                        (b"content-length", str(len(body)).encode()), (b"connection", b"close")]})
                await send({"type": "http.response.body", "body": body})
                return
        await self.app(scope, receive, send)


__all__ = ["StripRange", "HostAllowList", "box_names", "host_of"]
