"""A fake serial panel on a pty pair, for the panel tests.

The box opens the slave side by name (through a symlink the test re-points, as udev re-points
/dev/serial/by-id/... when a board is plugged back); the test plays the panel on the master fd.
"""
import os
import queue
import select
import threading
import time
import tty
from pathlib import Path
from typing import Callable, List, Optional, Union


def wait_for(cond: Callable[[], bool], timeout_s: float = 5.0, what: str = "condition") -> None:
    """Poll ``cond`` until true; AssertionError naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


class PtyPanel:
    """One plugged-in panel: a pty whose slave path ``link`` points to while plugged."""

    def __init__(self, link: Optional[Path] = None) -> None:
        self.master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo or line editing before the box configures the port
        self.path = os.ttyname(self._slave)
        self.link = link
        if link is not None:
            tmp = link.with_name(link.name + ".new")
            if tmp.is_symlink():
                tmp.unlink()
            os.symlink(self.path, tmp)
            os.replace(tmp, link)
        self.lines: "queue.Queue[str]" = queue.Queue()
        self.received: List[str] = []
        self._buf = bytearray()
        self._closed = threading.Event()
        self._paused = threading.Event()
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        while not self._closed.is_set():
            if self._paused.is_set():
                time.sleep(0.01)
                continue
            try:
                ready, _, _ = select.select([self.master], [], [], 0.02)
                if not ready:
                    continue
                data = os.read(self.master, 4096)
            except OSError:
                return
            if not data:
                return
            self._buf += data
            while b"\n" in self._buf:
                raw, _, rest = bytes(self._buf).partition(b"\n")
                self._buf = bytearray(rest)
                line = raw.decode("ascii", "replace")
                self.received.append(line)
                self.lines.put(line)

    def send(self, data: Union[bytes, str]) -> None:
        """Write raw bytes (or a str) to the box, all of it."""
        if isinstance(data, str):
            data = data.encode("ascii")
        view = memoryview(data)
        while view:
            n = os.write(self.master, view)
            view = view[n:]

    def expect(self, wanted: Union[str, Callable[[str], bool]], timeout_s: float = 5.0) -> str:
        """The next line equal to (or satisfying) ``wanted``; lines before it are skipped."""
        match = (lambda s: s == wanted) if isinstance(wanted, str) else wanted
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no line matching {wanted!r}; got so far {self.received[-20:]!r}")
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                continue
            if match(line):
                return line

    def drain(self) -> List[str]:
        """The lines received and not yet consumed by ``expect``."""
        out = []
        while True:
            try:
                out.append(self.lines.get_nowait())
            except queue.Empty:
                return out

    def sync(self, timeout_s: float = 5.0) -> List[str]:
        """Send PING and return every line received before its PONG (so all earlier replies are in)."""
        self.send(b"PING\n")
        before: List[str] = []
        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"no PONG; got {before!r}")
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                continue
            if line == "PONG":
                return before
            before.append(line)

    def pause(self, paused: bool = True) -> None:
        """Stop (or resume) reading, as a panel whose firmware hangs: the pty buffer fills."""
        if paused:
            self._paused.set()
        else:
            self._paused.clear()

    def unplug(self) -> None:
        """Close both ends, as a USB cable pulled out (the box's next read fails)."""
        self._closed.set()
        self._thread.join(2.0)
        for fd in (self.master, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
