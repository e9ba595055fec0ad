"""A real uvicorn on 127.0.0.1 serving a store filled with shots, for the HTTP and viewer tests."""
import socket
import time
from dataclasses import dataclass
from typing import Any, List, Tuple

from appliance.config import parse_config
from appliance.http import ServerThread, create_app
from appliance.state import Controller, EventBus, Status
from appliance.store import ShotStore
from tests.helpers.shotfactory import standard_shot

TOKEN = "s3cret-admin-token-0123456789"


class RecordingController(Controller):
    """The base Controller, recording re-find requests (the daemon does the real work)."""

    def __init__(self, store: Any, status: Any) -> None:
        super().__init__(store, status)
        self.refinds = 0

    def refind_baize(self) -> None:
        self.refinds += 1


@dataclass
class Served:
    server: ServerThread
    store: ShotStore
    status: Status
    bus: EventBus
    controller: RecordingController
    ids: List[str]
    shots: List[Tuple[Any, ...]]

    @property
    def url(self) -> str:
        return self.server.url


def serve(root: Any, n_shots: int = 3, token: Any = TOKEN, max_body_bytes: int = 1024,
          keepalive_s: float = 0.5, http_extra: Any = None) -> Served:
    """``http_extra``: more [http] keys for the config (allowed_hosts, max_connections, ...)."""
    store = ShotStore(root)
    shots = [standard_shot(k) for k in range(n_shots)]
    ids = [store.save(d, x, p, created_at=1_700_000_000.0 + k) for k, (d, x, p, _) in enumerate(shots)]
    bus = EventBus()
    status = Status(bus, camera_connected=True, last_frame_monotonic=time.monotonic(), modality="snooker")
    http = dict({"max_body_bytes": max_body_bytes}, **(http_extra or {}))
    if token:
        http["admin_token"] = token
    config = parse_config({"http": http}, "<test>")
    controller = RecordingController(store, status)
    app = create_app(store, status, config, controller=controller, bus=bus, sse_keepalive_s=keepalive_s)
    server = ServerThread(app).start()
    return Served(server, store, status, bus, controller, ids, shots)


def raw_get(url: str, target: str, method: str = "GET", headers: str = "") -> Tuple[int, bytes]:
    """Send a request line exactly as given (no client-side path normalisation); (status, body)."""
    host, port = url[len("http://"):].split(":")
    with socket.create_connection((host, int(port)), timeout=10) as s:
        s.sendall(f"{method} {target} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n{headers}\r\n".encode())
        data = b""
        while True:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    head, _, body = data.partition(b"\r\n\r\n")
    return int(head.split(b" ", 2)[1]), body
