"""Capture: one thread reads the frame source and writes into a bounded ring.

The camera is never blocked by the consumer: when the ring is full the oldest frame is dropped
and counted (a live camera's newest frame is what matters). A finite, non-live source (a file
played as fast as possible) is the exception: nothing is gained by dropping its frames, so the
ring can be told to make the producer wait instead (``block_when_full``).

A source that fails to open, raises, or returns None while it is not finite is closed and
reopened with exponential backoff, forever, without restarting the process;
``camera_connected`` in the Status follows. The thread's ``last_alive`` heartbeat lets the
frame loop feed the systemd watchdog only while capture is alive (a read that hangs trips it).
"""
import logging
import threading
import time
from collections import deque
from typing import Any, Callable, Deque, Optional, Tuple

import numpy as np

log = logging.getLogger(__name__)


class EndOfStream:
    """Put in the ring after the last frame of a finite source."""

    def __repr__(self) -> str:
        return "EndOfStream()"


END_OF_STREAM = EndOfStream()


class FrameRing:
    """A bounded, thread-safe FIFO between one producer and one consumer.

    capacity: at most this many droppable items are held. ``put`` of a droppable item into a full
    ring drops the oldest droppable item (counted in ``dropped``) unless ``block_when_full``, in
    which case it waits for room. Items put with ``droppable=False`` (control messages, end of
    stream) are never dropped and never wait.
    """

    def __init__(self, capacity: int, block_when_full: bool = False) -> None:
        if not isinstance(capacity, int) or capacity < 1:
            raise ValueError(f"FrameRing capacity={capacity!r} must be an integer >= 1")
        self.capacity = capacity
        self.block_when_full = block_when_full
        self._items: Deque[Tuple[Any, bool]] = deque()
        self._n_droppable = 0
        self._cond = threading.Condition()
        self._closed = False
        self.dropped = 0
        self.put_count = 0

    def __len__(self) -> int:
        with self._cond:
            return len(self._items)

    @property
    def closed(self) -> bool:
        return self._closed

    def put(self, item: Any, droppable: bool = True, timeout: Optional[float] = None) -> bool:
        """Add an item; False when the ring is closed (or a blocking put timed out)."""
        with self._cond:
            if self._closed:
                return False
            if droppable:
                if self.block_when_full:
                    deadline = None if timeout is None else time.monotonic() + timeout
                    while self._n_droppable >= self.capacity and not self._closed:
                        left = None if deadline is None else deadline - time.monotonic()
                        if left is not None and left <= 0:
                            return False
                        self._cond.wait(left if left is not None else 0.5)
                    if self._closed:
                        return False
                while self._n_droppable >= self.capacity:
                    self._drop_oldest()
                self._n_droppable += 1
            self._items.append((item, droppable))
            self.put_count += 1
            self._cond.notify_all()
            return True

    def _drop_oldest(self) -> None:
        for i, (_, droppable) in enumerate(self._items):
            if droppable:
                del self._items[i]
                self._n_droppable -= 1
                self.dropped += 1
                return

    def get(self, timeout: Optional[float] = None) -> Any:
        """The oldest item, or None after ``timeout`` seconds with nothing (or when closed and empty)."""
        with self._cond:
            deadline = None if timeout is None else time.monotonic() + timeout
            while not self._items:
                if self._closed:
                    return None
                left = None if deadline is None else deadline - time.monotonic()
                if left is not None and left <= 0:
                    return None
                self._cond.wait(left)
            item, droppable = self._items.popleft()
            if droppable:
                self._n_droppable -= 1
            self._cond.notify_all()
            return item

    def clear(self) -> int:
        """Drop every droppable item now (counted); control items stay. Returns how many."""
        with self._cond:
            keep = deque((it, d) for it, d in self._items if not d)
            n = len(self._items) - len(keep)
            self._items = keep
            self._n_droppable = 0
            self.dropped += n
            self._cond.notify_all()
            return n

    def close(self) -> None:
        """No more puts; waiting getters return what is left, then None."""
        with self._cond:
            self._closed = True
            self._cond.notify_all()


def check_frame_image(image: Any) -> Optional[str]:
    """None for a usable (h, w, 3) uint8 image, else what is wrong with it."""
    if not isinstance(image, np.ndarray):
        return f"frame image is a {type(image).__name__}, not a numpy array"
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        return f"frame image has shape {image.shape} dtype {image.dtype}, expected (h, w, 3) uint8"
    if image.shape[0] < 16 or image.shape[1] < 16:
        return f"frame image of {image.shape[1]}x{image.shape[0]} is too small"
    return None


class CaptureThread(threading.Thread):
    """Reads frames from a source (opened by ``open_source()``) into ``ring`` until stopped.

    open_source: a callable returning an object with ``read() -> Optional[Frame]`` and ``close()``
    (appliance.sources' FrameSource). finite: the source ends (a file): ``None`` from ``read``
    means end of stream, not a lost camera. status: an appliance.state.Status to update
    (camera_connected, capture_fps, frames_captured, frames_dropped). Frames whose image is not
    (h, w, 3) uint8 are counted in ``bad_frames`` and skipped.
    """

    def __init__(self, open_source: Callable[[], Any], ring: FrameRing, finite: bool = False,
                 status: Any = None, backoff_initial_s: float = 0.5, backoff_max_s: float = 10.0,
                 name: str = "molt-capture") -> None:
        super().__init__(name=name, daemon=True)
        if not (0 < backoff_initial_s <= backoff_max_s):
            raise ValueError(f"backoff_initial_s={backoff_initial_s} must be in (0, backoff_max_s={backoff_max_s}]")
        self._open = open_source
        self.ring = ring
        self.finite = finite
        self.status = status
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self._stop_event = threading.Event()
        self.source: Any = None
        self.last_alive = time.monotonic()
        self.frames_read = 0
        self.bad_frames = 0
        self.reopens = 0
        self.open_failures = 0
        self.connected = False
        self.ended = False
        self.last_error: Optional[str] = None
        self._fps_t: Optional[float] = None
        self._fps = 0.0

    def stop(self) -> None:
        self._stop_event.set()
        self.ring.close()

    @property
    def stopping(self) -> bool:
        return self._stop_event.is_set()

    def _set_connected(self, value: bool) -> None:
        if value != self.connected:
            self.connected = value
            if self.status is not None:
                self.status.update(camera_connected=value)

    def _close_source(self) -> None:
        src, self.source = self.source, None
        if src is not None:
            try:
                src.close()
            except Exception as exc:  # closing a dead camera may fail; that is fine
                log.debug("closing the source failed: %s", exc)

    def _lost(self, why: str) -> None:
        if self.connected or self.last_error != why:
            log.warning("camera lost: %s; reopening", why)
        self.last_error = why
        self._set_connected(False)
        self._close_source()

    def run(self) -> None:
        backoff = self.backoff_initial_s
        try:
            while not self._stop_event.is_set():
                self.last_alive = time.monotonic()
                if self.source is None:
                    try:
                        self.source = self._open()
                        if self.frames_read or self.open_failures:
                            self.reopens += 1
                    except Exception as exc:  # any failure to open is retried, forever
                        self.open_failures += 1
                        msg = f"cannot open the source: {exc}"
                        if msg != self.last_error:
                            log.warning("%s (retrying with backoff up to %.0f s)", msg, self.backoff_max_s)
                        self.last_error = msg
                        self._set_connected(False)
                        self._sleep(backoff)
                        backoff = min(backoff * 2.0, self.backoff_max_s)
                        continue
                try:
                    frame = self.source.read()
                except Exception as exc:
                    self._lost(f"read failed: {exc}")
                    self._sleep(backoff)
                    backoff = min(backoff * 2.0, self.backoff_max_s)
                    continue
                self.last_alive = time.monotonic()
                if frame is None:
                    if self.finite:
                        self.ended = True
                        self._set_connected(False)
                        self.ring.put(END_OF_STREAM, droppable=False)
                        return
                    self._lost("the source returned no frame")
                    self._sleep(backoff)
                    backoff = min(backoff * 2.0, self.backoff_max_s)
                    continue
                problem = check_frame_image(getattr(frame, "image", None))
                if problem is not None:
                    self.bad_frames += 1
                    if self.bad_frames in (1, 10, 100) or self.bad_frames % 1000 == 0:
                        log.warning("skipping a bad frame (%d so far): %s", self.bad_frames, problem)
                    continue
                backoff = self.backoff_initial_s
                self.last_error = None
                self._set_connected(True)
                self.frames_read += 1
                self._update_rate(frame)
                # In blocking mode wait in short steps so that stop() is honoured.
                while not self.ring.put(frame, timeout=0.2 if self.ring.block_when_full else None):
                    if self.ring.closed or self._stop_event.is_set():
                        return
                    self.last_alive = time.monotonic()
        finally:
            self._close_source()

    def _sleep(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while not self._stop_event.is_set():
            left = end - time.monotonic()
            if left <= 0:
                return
            self.last_alive = time.monotonic()
            self._stop_event.wait(min(left, 0.25))

    def _update_rate(self, frame: Any) -> None:
        now = time.monotonic()
        if self._fps_t is not None:
            dt = now - self._fps_t
            if dt > 0:
                self._fps = 0.9 * self._fps + 0.1 * (1.0 / dt) if self._fps else 1.0 / dt
        self._fps_t = now
        if self.status is not None and (self.frames_read % 5 == 0 or self.frames_read < 3):
            self.status.update(capture_fps=round(self._fps, 2), frames_captured=self.frames_read,
                               last_frame_monotonic=float(getattr(frame, "t_monotonic", now)))
