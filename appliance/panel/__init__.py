"""The serial control panel: a small board by the table with MODE, PIN and REFIND buttons and
one RGB LED showing the box's state, on USB serial or the Nano's UART.

``Panel`` owns one thread that opens the port with ``serial.serial_for_url``, reads the panel's
commands and acts on them through the ``Controller`` (the same calls the admin API makes), and
forwards ``state``/``modality``/``shot`` events from the ``EventBus`` as protocol lines. A port
that cannot be opened, or that vanishes (unplugged), is retried with exponential backoff; the
thread survives any input. Nothing here is called from the capture path: the bus never blocks
its publisher, so a stuck panel cannot stall capture. Protocol: docs/panel-protocol.md.
"""
import collections
import logging
import queue
import threading
import time
from typing import Any, Callable, Deque, Dict, List, Optional, Tuple, Union

import serial

from appliance.panel import protocol as proto
from appliance.state import Controller, EventBus, Status

log = logging.getLogger(__name__)

PortUrl = Union[str, Callable[[], str]]
Monitor = Callable[[str, str], None]

_STABLE_S = 2.0          # a connection that lasted this long resets the reopen backoff
_ECHO_WINDOW_S = 1.0     # on an echoing link, a MODE line equal to one sent this recently is our own
_LOG_EVERY_S = 10.0      # repeated warnings of one kind are summarised at most this often


class _Throttle:
    """Rate-limits repeated log lines of one kind: the first is logged, later ones are counted
    and summarised at most every ``every_s`` seconds."""

    def __init__(self, every_s: float = _LOG_EVERY_S) -> None:
        self._every = every_s
        self._last: Dict[str, float] = {}
        self._suppressed: Dict[str, int] = collections.defaultdict(int)

    def warn(self, key: str, msg: str, *args: Any) -> None:
        now = time.monotonic()
        last = self._last.get(key)
        if last is not None and now - last < self._every:
            self._suppressed[key] += 1
            log.debug(msg, *args)
            return
        self._last[key] = now
        n = self._suppressed.pop(key, 0)
        if n:
            log.warning(msg + " (and %d more like it since the last report)", *args, n)
        else:
            log.warning(msg, *args)


class _TokenBucket:
    """At most ``burst`` replies at once, refilled at ``rate_per_s``: caps the ERR lines a
    flood of garbage can make the box send."""

    def __init__(self, rate_per_s: float, burst: int) -> None:
        self._rate = float(rate_per_s)
        self._burst = float(burst)
        self._tokens = float(burst)
        self._t = time.monotonic()

    def take(self) -> bool:
        now = time.monotonic()
        self._tokens = min(self._burst, self._tokens + (now - self._t) * self._rate)
        self._t = now
        if self._tokens >= 1.0:
            self._tokens -= 1.0
            return True
        return False


class Panel:
    """The box side of the serial panel, on its own thread.

    Args:
        url: where the panel is: a device path (``/dev/serial/by-id/usb-...``, ``/dev/ttyTHS1``),
            any pyserial URL (``loop://``, ``rfc2217://host:port``), or a callable returning one,
            called before every (re)open. A by-id path is re-resolved at every reopen, so a
            panel that comes back under another ttyACM number is found again.
        baud: line speed in bit/s, 1200..4000000 (ignored by USB CDC boards and pseudo ports).
        controller: acts on MODE (``set_modality``), PIN (``pin_last``), REFIND (``refind_baize``).
        bus: the EventBus whose ``state``, ``modality`` and ``shot`` events go to the panel.
        status: read for the STATUS? reply and the status block sent when the port opens.
        reopen_backoff_max_s: the longest wait between reopen attempts, in seconds (0.1..600);
            waits start at ``reopen_backoff_min_s`` and double on each failure.
        monitor: optional ``monitor(direction, text)`` called on the panel thread for every line
            received (``"rx"``), sent (``"tx"``), and rejected by the splitter (``"bad"``, with
            the ERR code and why: a wrong baud rate shows up as these); used by
            ``molt panel-test``. Must not block.
        read_timeout_s: how long one read waits for input, in seconds; bounds the latency of
            events to the panel and of ``stop()``.
        write_timeout_s: a write that cannot complete in this time (a panel that stopped
            reading) is dropped with a log line rather than blocking the thread.

    ``start()`` starts the thread (idempotent), ``stop()`` stops it and closes the port. While
    running it keeps ``panel_connected`` (bool) in ``status`` up to date.
    The constructor raises ValueError naming the argument for a bad value or URL scheme.
    """

    def __init__(self, url: PortUrl, baud: int, controller: Controller, bus: EventBus,
                 status: Optional[Status], reopen_backoff_max_s: float = 10.0, *,
                 monitor: Optional[Monitor] = None, reopen_backoff_min_s: float = 0.1,
                 read_timeout_s: float = 0.05, write_timeout_s: float = 1.0,
                 max_line_bytes: int = proto.MAX_LINE_BYTES, send_status_on_open: bool = True) -> None:
        if callable(url):
            self._url: PortUrl = url
        elif isinstance(url, str) and url.strip():
            try:
                serial.serial_for_url(url, do_not_open=True)  # checks the URL scheme only
            except (ValueError, serial.SerialException) as exc:
                raise ValueError(f"panel url {url!r}: {exc}") from None
            self._url = url.strip()
        else:
            raise ValueError(f"panel url must be a device path, a pyserial URL or a callable, got {url!r}")
        if isinstance(baud, bool) or not isinstance(baud, int) or not 1200 <= baud <= 4_000_000:
            raise ValueError(f"panel baud must be an int in [1200, 4000000], got {baud!r}")
        if controller is None or bus is None:
            raise ValueError("panel needs a controller and an event bus")
        for name, value, lo, hi in (("reopen_backoff_max_s", reopen_backoff_max_s, 0.1, 600.0),
                                    ("reopen_backoff_min_s", reopen_backoff_min_s, 0.001, 600.0),
                                    ("read_timeout_s", read_timeout_s, 0.001, 5.0),
                                    ("write_timeout_s", write_timeout_s, 0.01, 60.0)):
            if not lo <= float(value) <= hi:
                raise ValueError(f"panel {name} must be in [{lo}, {hi}] s, got {value!r}")
        if reopen_backoff_min_s > reopen_backoff_max_s:
            raise ValueError(f"panel reopen_backoff_min_s ({reopen_backoff_min_s}) exceeds "
                             f"reopen_backoff_max_s ({reopen_backoff_max_s})")
        self.baud = baud
        self.controller = controller
        self.bus = bus
        self.status = status
        self.reopen_backoff_max_s = float(reopen_backoff_max_s)
        self._backoff_min = float(reopen_backoff_min_s)
        self._read_timeout = float(read_timeout_s)
        self._write_timeout = float(write_timeout_s)
        self._monitor = monitor
        self._send_status_on_open = send_status_on_open
        self._splitter = proto.LineSplitter(max_line_bytes)
        self._stop = threading.Event()
        self._connected = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._events: Optional["queue.Queue[Dict[str, Any]]"] = None
        self._throttle = _Throttle()
        self._err_bucket = _TokenBucket(rate_per_s=16.0, burst=32)
        self._sent_modes: Deque[Tuple[float, str]] = collections.deque(maxlen=8)
        self._last_shot: Optional[Tuple[str, int, int]] = None
        self._echoing = False  # this connection has returned a box-only line: it echoes
        self._lock = threading.Lock()
        self._stats: Dict[str, int] = collections.Counter()
        self.port_name: Optional[str] = None
        self.last_error: Optional[str] = None

    # ----------------------------------------------------------------- lifecycle

    def start(self) -> "Panel":
        """Start the panel thread (subscribing to the bus first, so no event is missed)."""
        if self._thread is not None and self._thread.is_alive():
            return self
        self._stop.clear()
        self._events = self.bus.subscribe()
        self._publish_connected(False)
        self._thread = threading.Thread(target=self._run, name="molt-panel", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop the thread, close the port and leave the bus; waits at most ``timeout_s``."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                log.warning("panel thread did not stop within %.1f s", timeout_s)
            self._thread = None
        if self._events is not None:
            self.bus.unsubscribe(self._events)
            self._events = None

    def __enter__(self) -> "Panel":
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    @property
    def connected(self) -> bool:
        """True while the port is open."""
        return self._connected.is_set()

    def wait_connected(self, timeout_s: float) -> bool:
        """Block the caller until the port is open or ``timeout_s`` passed; True if open."""
        return self._connected.wait(timeout_s)

    @property
    def pending_input_bytes(self) -> int:
        """Bytes of an unfinished panel line received so far (0 between lines)."""
        return self._splitter.pending_bytes

    def stats(self) -> Dict[str, int]:
        """Counters: opens, open_failures, disconnects, lines_in, commands, errors_sent,
        errors_suppressed, echoes_ignored, partial_lines_dropped, lines_out, writes_dropped,
        events_dropped."""
        with self._lock:
            return dict(self._stats)

    def _count(self, key: str, n: int = 1) -> None:
        with self._lock:
            self._stats[key] += n

    # ----------------------------------------------------------------- the thread

    def _resolve(self) -> str:
        url = self._url() if callable(self._url) else self._url
        if not isinstance(url, str) or not url.strip():
            raise ValueError(f"panel url callable returned {url!r}, not a port name")
        return url.strip()

    def _open(self, url: str) -> serial.SerialBase:
        kwargs: Dict[str, Any] = {"baudrate": self.baud, "timeout": self._read_timeout,
                                  "write_timeout": self._write_timeout}
        if "://" not in url:
            kwargs["exclusive"] = True  # a second molt (panel-test beside the daemon) gets a clear error
        return serial.serial_for_url(url, **kwargs)

    def _run(self) -> None:
        backoff = self._backoff_min
        failures = 0
        while not self._stop.is_set():
            url = None
            try:
                url = self._resolve()
                port = self._open(url)
            except Exception as exc:  # noqa: BLE001 - any failure to open means "retry later"
                failures += 1
                self.last_error = f"{url or self._url!r}: {exc}"
                self._count("open_failures")
                if failures == 1:
                    log.warning("panel: cannot open %s: %s (retrying, at most every %.1f s)",
                                url or self._url, exc, self.reopen_backoff_max_s)
                else:
                    log.debug("panel: open attempt %d failed: %s", failures, exc)
                self._stop.wait(backoff)
                backoff = min(backoff * 2.0, self.reopen_backoff_max_s)
                continue
            opened_at = time.monotonic()
            self.port_name = url
            self._count("opens")
            log.info("panel: opened %s at %d baud%s", url, self.baud,
                     f" after {failures} failed attempts" if failures else "")
            failures = 0
            self._echoing = False
            self._sent_modes.clear()
            self._connected.set()
            self._publish_connected(True)
            try:
                self._on_open(port)
                self._serve(port)
            except (serial.SerialException, OSError) as exc:
                self.last_error = f"{url}: {exc}"
                self._count("disconnects")
                log.warning("panel: lost %s: %s", url, exc)
            except Exception:  # noqa: BLE001 - a bug must not kill the panel for good
                self._count("disconnects")
                log.exception("panel: unexpected error on %s; reopening", url)
            finally:
                self._connected.clear()
                self._publish_connected(False)
                dropped = self._splitter.reset()
                if dropped:
                    self._count("partial_lines_dropped")
                    log.warning("panel: dropped an unfinished line of %d bytes at disconnect", dropped)
                try:
                    port.close()
                except Exception:  # noqa: BLE001 - closing a vanished device may fail; it is gone either way
                    pass
            if self._stop.is_set():
                break
            if time.monotonic() - opened_at >= _STABLE_S:
                backoff = self._backoff_min
            self._stop.wait(backoff)
            backoff = min(backoff * 2.0, self.reopen_backoff_max_s)

    def _publish_connected(self, connected: bool) -> None:
        # Additive Status key, so /api/status shows whether the configured panel is plugged in.
        if self.status is not None:
            self.status.update(panel_connected=connected)

    def _on_open(self, port: serial.SerialBase) -> None:
        # Events queued while the port was closed are stale: the status block says the same now.
        self._drain_events(port, send=False)
        if self._send_status_on_open:
            for line in self._status_block():
                self._send(port, line)

    def _serve(self, port: serial.SerialBase) -> None:
        while not self._stop.is_set():
            waiting = port.in_waiting
            data = port.read(min(max(waiting, 1), 4096))
            if data:
                for item in self._splitter.feed(data):
                    self._handle(port, item)
            self._drain_events(port, send=True)

    # ----------------------------------------------------------------- panel -> box

    def _handle(self, port: serial.SerialBase, item: proto.Received) -> None:
        if item.error is not None:
            self._count("lines_in")
            self._emit("bad", f"{item.error} {item.detail}")
            self._throttle.warn("bad-line", "panel: %s (%s)", item.error, item.detail)
            self._send_err(port, item.error, item.detail)
            return
        line = item.line or ""
        self._count("lines_in")
        self._emit("rx", line)
        if proto.is_echo(line):
            self._echoing = True
        if self._echoing and (proto.is_echo(line) or self._is_mode_echo(line)):
            self._count("echoes_ignored")
            log.debug("panel: ignored echoed line %r", line)
            return
        try:
            cmd = proto.parse_command(line)
        except proto.ProtocolError as exc:
            self._throttle.warn("bad-command", "panel: %s %s", exc.code, exc.detail)
            self._send_err(port, exc.code, exc.detail)
            return
        self._count("commands")
        for reply in self._execute(cmd):
            self._send(port, reply)

    def _is_mode_echo(self, line: str) -> bool:
        # Only asked once this link has echoed a box-only line: a real panel may well send the
        # MODE the box has just announced, and that must stay a command.
        words = line.split()
        if len(words) != 2 or words[0].upper() != "MODE":
            return False
        norm = f"MODE {words[1].lower()}"
        now = time.monotonic()
        return any(sent == norm and now - t <= _ECHO_WINDOW_S for t, sent in self._sent_modes)

    def _execute(self, cmd: proto.Command) -> List[str]:
        """The reply lines for one command, after acting on it through the controller."""
        try:
            if cmd.name == "PING":
                return [proto.PONG]
            if cmd.name == "STATUS?":
                return self._status_block() + [proto.format_ok("STATUS?")]
            if cmd.name == "MODE":
                self.controller.set_modality(cmd.arg)
                return [proto.format_ok("MODE", cmd.arg)]
            if cmd.name == "PIN":
                shot_id = self.controller.pin_last()
                try:
                    return [proto.format_ok("PIN", shot_id)]
                except ValueError:
                    return [proto.format_ok("PIN")]
            if cmd.name == "REFIND":
                self.controller.refind_baize()
                return [proto.format_ok("REFIND")]
        except KeyError as exc:
            reason = exc.args[0] if exc.args else "not found"
            code = proto.ERR_NO_SHOT if cmd.name == "PIN" else proto.ERR_FAILED
            return self._err_lines(code, f"{cmd.name} {reason}")
        except ValueError as exc:
            return self._err_lines(proto.ERR_BAD_ARGUMENT, f"{cmd.name} {exc}")
        except Exception as exc:  # noqa: BLE001 - the controller's failure is the panel's ERR, not our crash
            log.exception("panel: %s failed", cmd.name)
            return self._err_lines(proto.ERR_FAILED, f"{cmd.name} {type(exc).__name__}: {exc}")
        raise AssertionError(f"unhandled panel command {cmd.name}")  # COMMANDS and this switch disagree

    def _err_lines(self, code: str, detail: str) -> List[str]:
        self._count("errors_sent")
        return [proto.format_err(code, detail)]

    def _send_err(self, port: serial.SerialBase, code: str, detail: str) -> None:
        if not self._err_bucket.take():
            self._count("errors_suppressed")
            self._throttle.warn("err-flood", "panel: input flood, ERR replies suppressed")
            return
        self._count("errors_sent")
        self._send(port, proto.format_err(code, detail))

    def _status_block(self) -> List[str]:
        snapshot = self.status.snapshot() if self.status is not None else {}
        return proto.status_lines(snapshot, self._latest_shot())

    def _latest_shot(self) -> Optional[Tuple[str, int, int]]:
        if self._last_shot is not None:
            return self._last_shot
        store = getattr(self.controller, "store", None)
        if store is None or not hasattr(store, "latest"):
            return None
        try:
            meta = store.latest()
            if meta is None:
                return None
            shot = (str(meta["id"]), int(meta["n_balls"]), int(meta["n_potted"]))
            proto.format_shot(*shot)
            return shot
        except Exception as exc:  # noqa: BLE001 - STATUS? still answers without a last shot
            self._throttle.warn("latest", "panel: cannot read the latest shot: %s", exc)
            return None

    # ----------------------------------------------------------------- box -> panel

    def _drain_events(self, port: serial.SerialBase, send: bool) -> None:
        q = self._events
        if q is None:
            return
        stalled = False
        while not self._stop.is_set():
            try:
                event = q.get_nowait()
            except queue.Empty:
                return
            try:
                line = proto.event_to_line(event)
            except ValueError as exc:
                self._count("events_dropped")
                self._throttle.warn("bad-event", "panel: dropped malformed %s event: %s", event.get("kind"), exc)
                continue
            if event.get("kind") == "shot" and line is not None:
                data = event["data"]
                self._last_shot = (str(data["id"]), int(data["n_balls"]), int(data["n_potted"]))
            if not send or line is None:
                continue
            if stalled:
                self._count("writes_dropped")
            elif not self._send(port, line):
                # The panel is not reading: drop the rest of this batch instead of waiting
                # write_timeout_s for each (a STATUS? from the panel catches up later).
                stalled = True

    def _send(self, port: serial.SerialBase, line: str) -> bool:
        """Write one line; False if it timed out (the panel stopped reading) and was dropped."""
        data = (line + "\n").encode("ascii")
        try:
            port.write(data)
        except serial.SerialTimeoutException:
            # The panel stopped reading (its buffer is full): drop the line, keep the port.
            self._count("writes_dropped")
            self._throttle.warn("write-timeout", "panel: write timed out, dropped %r", line)
            return False
        self._count("lines_out")
        if line.startswith("MODE "):
            self._sent_modes.append((time.monotonic(), line))
        self._emit("tx", line)
        return True

    def _emit(self, direction: str, line: str) -> None:
        if self._monitor is None:
            return
        try:
            self._monitor(direction, line)
        except Exception:  # noqa: BLE001 - a broken monitor must not take the panel down
            self._throttle.warn("monitor", "panel: monitor callback failed")
