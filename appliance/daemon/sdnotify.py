"""systemd's notify protocol, written against sd_notify(3): no libsystemd, no dependency.

A message is one AF_UNIX datagram of newline-separated ``KEY=VALUE`` lines sent to the socket
named by ``$NOTIFY_SOCKET``. A name starting with ``@`` is in the abstract namespace (its first
byte becomes NUL). Without ``NOTIFY_SOCKET`` every call is a no-op that returns False, so the
daemon behaves the same under systemd, in a terminal and in tests.

The daemon sends ``READY=1`` once the HTTP socket is bound (the camera is in ``STATUS=``),
``WATCHDOG=1`` from its frame loop while the HTTP loop answers its heartbeat, ``STATUS=...`` as a one-line human summary and
``STOPPING=1`` on SIGTERM.
"""
import logging
import os
import socket
import threading
from typing import Optional

log = logging.getLogger(__name__)

NOTIFY_ENV = "NOTIFY_SOCKET"


def _address(name: str) -> str:
    if name.startswith("@"):
        return "\0" + name[1:]
    return name


class Notifier:
    """A connection-less sender to the service manager's notify socket.

    ``socket_path``: the socket name (default: ``$NOTIFY_SOCKET`` read once at construction);
    None or empty disables the notifier. Thread-safe; send errors are logged once and
    swallowed (a lost watchdog ping must never crash the frame loop).
    """

    def __init__(self, socket_path: Optional[str] = None) -> None:
        name = os.environ.get(NOTIFY_ENV, "") if socket_path is None else socket_path
        self._address = _address(name) if name else None
        self._lock = threading.Lock()
        self._warned = False
        self.ready_sent = False

    @property
    def enabled(self) -> bool:
        return self._address is not None

    def notify(self, *assignments: str) -> bool:
        """Send ``KEY=VALUE`` lines as one datagram; True when it was sent."""
        if self._address is None:
            return False
        for a in assignments:
            if "=" not in a or "\n" in a:
                raise ValueError(f"sd_notify assignment {a!r} must be one KEY=VALUE line")
        payload = "\n".join(assignments).encode("utf-8")
        with self._lock:
            try:
                # A fresh socket per message (as libsystemd does): nothing to leak or to close.
                with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as sock:
                    # Never block the frame loop on a manager that is slow to read.
                    sock.sendto(payload, socket.MSG_DONTWAIT, self._address)
                return True
            except OSError as exc:
                if not self._warned:
                    log.warning("sd_notify to %r failed: %s", self._address.replace("\0", "@"), exc)
                    self._warned = True
                return False

    def ready(self, status: Optional[str] = None) -> bool:
        """READY=1 (at most once), with an optional STATUS line."""
        if self.ready_sent:
            return False
        self.ready_sent = True
        lines = ["READY=1", f"MAINPID={os.getpid()}"]
        if status:
            lines.append("STATUS=" + _one_line(status))
        return self.notify(*lines)

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def status(self, text: str) -> bool:
        return self.notify("STATUS=" + _one_line(text))

    def stopping(self, status: Optional[str] = None) -> bool:
        lines = ["STOPPING=1"]
        if status:
            lines.append("STATUS=" + _one_line(status))
        return self.notify(*lines)


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def watchdog_interval_s() -> Optional[float]:
    """Half the watchdog timeout systemd set ($WATCHDOG_USEC, for this $WATCHDOG_PID), or None.

    sd_watchdog_enabled(3) recommends pinging at half the timeout.
    """
    usec = os.environ.get("WATCHDOG_USEC")
    if not usec:
        return None
    pid = os.environ.get("WATCHDOG_PID")
    if pid and pid.strip() != str(os.getpid()):
        return None
    try:
        value = int(usec)
    except ValueError:
        log.warning("ignoring WATCHDOG_USEC=%r: not an integer", usec)
        return None
    if value <= 0:
        return None
    return value / 2e6
