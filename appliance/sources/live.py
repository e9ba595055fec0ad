"""Live cameras: V4L2 through OpenCV's CAP_V4L2 backend, and the Nano's CSI camera through a
``gst-launch-1.0 ... ! fdsink`` pipe (pip's OpenCV has no GStreamer).

A live source never ends and never raises on a camera fault: a camera that cannot be opened,
disappears, stops delivering or delivers frames of the wrong size is released and reopened
with exponential backoff (0.5 s doubling up to ``reopen_backoff_max_s``), forever, until
``close()``. Frames are stamped with time.monotonic() as they are read. ``stats()`` says what
happened (opens, failures, frames of the wrong size, the last error) for the status page.
"""
import logging
import os
import shlex
import subprocess
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Tuple

import cv2
import numpy as np

from appliance.errors import MoltError
from appliance.sources.base import Frame, FrameSource, query_options

log = logging.getLogger(__name__)

FOURCCS = ("MJPG", "YUYV")
READ_TIMEOUT_MS = 2000
BACKOFF_INITIAL_S = 0.5


def fourcc_code(name: str) -> int:
    return cv2.VideoWriter_fourcc(*name)


def fourcc_name(code: float) -> str:
    c = int(code)
    s = "".join(chr((c >> (8 * i)) & 0xFF) for i in range(4))
    return s if s.isprintable() and s.strip() else f"0x{c:08x}"


class ReopeningSource(FrameSource):
    """A live source over an ``opener() -> capture`` (cv2.VideoCapture-like: ``isOpened``,
    ``read() -> (ok, image)``, ``release``). Reopens with backoff on any fault, never raises.

    read() blocks until a frame of ``frame_size`` arrives or the source is closed (then None).
    ``fail_limit`` consecutive failed or wrong-size reads count as a camera that stopped.

    Frame indices follow time: a camera keeps only its newest frame or two, so when the box
    reads late the frames in between are gone without a trace; the index then advances by the
    frame periods that passed (``round`` of the gap over the period, jitter under 0.6 of a period
    ignored), so durations counted in frames (the shot detector's) stay durations in time.
    ``clock``: the time source (time.monotonic; injectable for tests).
    """

    finite = False

    def __init__(self, url: str, opener: Callable[[], Any], frame_size: Tuple[int, int], fps: float,
                 backoff_max_s: float = 10.0, fail_limit: int = 3, sleep: Optional[Callable[[float], Any]] = None,
                 clock: Optional[Callable[[], float]] = None) -> None:
        self.url = url
        self.fps = float(fps)
        self.frame_size = (int(frame_size[0]), int(frame_size[1]))
        self._opener = opener
        self._backoff_max = float(backoff_max_s)
        self._fail_limit = int(fail_limit)
        self._stop = threading.Event()
        self._sleep = sleep or self._stop.wait
        self._lock = threading.Lock()
        self._cap: Any = None
        self._backoff = BACKOFF_INITIAL_S
        self._fails = 0
        self._index = 0
        self._clock = clock or time.monotonic
        self._last_t: Optional[float] = None
        self._stats: Dict[str, Any] = {"opens": 0, "open_failures": 0, "read_failures": 0, "wrong_size": 0,
                                       "reopens": 0, "frames": 0, "last_error": None, "connected": False}

    def stats(self) -> Dict[str, Any]:
        return dict(self._stats)

    def _fault(self, message: str) -> None:
        self._stats["last_error"] = message
        log.warning("%s: %s; retrying in %.1f s", self.url, message, self._backoff)
        self._sleep(self._backoff)
        self._backoff = min(self._backoff * 2.0, self._backoff_max)

    def _release(self) -> None:
        if self._cap is not None:
            try:
                self._cap.release()
            except Exception:  # noqa: BLE001 - a vanished device may fail to release; it is gone anyway
                log.debug("%s: release failed", self.url, exc_info=True)
            self._cap = None
        self._stats["connected"] = False

    def read(self) -> Optional[Frame]:
        while not self._stop.is_set():
            with self._lock:
                if self._stop.is_set():
                    break
                if self._cap is None:
                    try:
                        cap = self._opener()
                        ok = cap is not None and cap.isOpened()
                    except Exception as exc:  # noqa: BLE001 - any opener fault means "not now"
                        cap, ok = None, False
                        err = f"cannot open camera: {exc}"
                    else:
                        err = "cannot open camera"
                    if not ok:
                        if cap is not None:
                            cap.release()
                        self._stats["open_failures"] += 1
                        fault: Optional[str] = err
                    else:
                        self._cap = cap
                        self._stats["opens"] += 1
                        if self._stats["opens"] > 1:
                            self._stats["reopens"] += 1
                        self._stats["connected"] = True
                        self._fails = 0
                        fault = None
                    if fault is None:
                        continue
                else:
                    try:
                        ok, img = self._cap.read()
                    except Exception as exc:  # noqa: BLE001
                        ok, img = False, None
                        log.debug("%s: read raised %s", self.url, exc)
                    if ok and img is not None and img.ndim == 3 and (img.shape[1], img.shape[0]) == self.frame_size:
                        self._fails = 0
                        self._backoff = BACKOFF_INITIAL_S
                        now = self._clock()
                        if self._last_t is not None:
                            self._index += max(1, int((now - self._last_t) * self.fps + 0.4))
                        self._last_t = now
                        frame = Frame(self._index, now, img)
                        self._stats["frames"] += 1
                        return frame
                    if ok and img is not None:
                        self._stats["wrong_size"] += 1
                        what = f"frame of the wrong size {img.shape[1]}x{img.shape[0]} (want {self.frame_size[0]}x{self.frame_size[1]})"
                    else:
                        self._stats["read_failures"] += 1
                        what = "camera delivered no frame"
                    self._fails += 1
                    if self._fails < self._fail_limit:
                        continue
                    self._release()
                    fault = f"{what} {self._fails} times: reopening"
            self._fault(fault)
        return None

    def close(self) -> None:
        self._stop.set()
        # A read in progress holds the lock for at most one capture call (bounded by the read
        # timeout); release the device once it is done.
        if self._lock.acquire(timeout=READ_TIMEOUT_MS / 1000.0 + 3.0):
            try:
                self._release()
            finally:
                self._lock.release()


# --- V4L2 ----------------------------------------------------------------------------------------

_V4L2_OPTIONS = {"fourcc": (str, 0, 0), "w": (int, 16, 8192), "h": (int, 16, 8192), "fps": (float, 0.1, 240.0),
                 "buffer": (int, 1, 2), "backoff": (float, 0.1, 600.0)}


def _camera_settings(query: Dict[str, str], url: str, config: Any) -> Dict[str, Any]:
    q = query_options(query, url, _V4L2_OPTIONS)
    if config is None:  # the [source] section's own defaults, so a bare URL opens the camera as the box would
        from appliance.config import SourceConfig
        config = SourceConfig()
    s = {"fourcc": config.fourcc, "w": config.width_px, "h": config.height_px, "fps": config.fps,
         "buffer": config.buffer_frames, "backoff": config.reopen_backoff_max_s}
    s.update(q)
    s["fourcc"] = str(s["fourcc"]).upper()
    if s["fourcc"] not in FOURCCS:
        raise MoltError(f"source {url!r}: fourcc {s['fourcc']!r} not one of {', '.join(FOURCCS)}")
    return s


def configure_v4l2(cap: Any, device: str, settings: Dict[str, Any]) -> Dict[str, Any]:
    """Apply FOURCC, size, fps and buffer size to an open capture, read them back and log both."""
    cap.set(cv2.CAP_PROP_FOURCC, fourcc_code(settings["fourcc"]))
    cap.set(cv2.CAP_PROP_FRAME_WIDTH, settings["w"])
    cap.set(cv2.CAP_PROP_FRAME_HEIGHT, settings["h"])
    cap.set(cv2.CAP_PROP_FPS, settings["fps"])
    cap.set(cv2.CAP_PROP_BUFFERSIZE, settings["buffer"])
    timeout = getattr(cv2, "CAP_PROP_READ_TIMEOUT_MSEC", None)
    if timeout is not None:
        cap.set(timeout, READ_TIMEOUT_MS)
    got = {"fourcc": fourcc_name(cap.get(cv2.CAP_PROP_FOURCC)), "w": int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
           "h": int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), "fps": float(cap.get(cv2.CAP_PROP_FPS)),
           "buffer": int(cap.get(cv2.CAP_PROP_BUFFERSIZE))}
    log.info("v4l2 %s: %s %dx%d @ %.1f fps, buffer %d (asked %s %dx%d @ %.1f fps, buffer %d)", device,
             got["fourcc"], got["w"], got["h"], got["fps"], got["buffer"],
             settings["fourcc"], settings["w"], settings["h"], settings["fps"], settings["buffer"])
    if (got["w"], got["h"]) != (settings["w"], settings["h"]) or got["fourcc"] != settings["fourcc"]:
        log.warning("v4l2 %s: the camera did not accept the requested format; frames of another size "
                    "are rejected (set [source] width_px/height_px/fourcc to a mode it supports)", device)
    return got


def open_v4l2(device: str, query: Dict[str, str], url: str, config: Any = None,
              capture_factory: Optional[Callable[[str], Any]] = None) -> ReopeningSource:
    """A V4L2 camera by device path (a /dev/v4l/by-id link is resolved at every reopen, so a
    replugged camera that comes back as another /dev/videoN is found again)."""
    if not device:
        raise MoltError(f"source {url!r}: no device path given (e.g. v4l2:/dev/video0)")
    settings = _camera_settings(query, url, config)
    factory = capture_factory or (lambda path: cv2.VideoCapture(path, cv2.CAP_V4L2))

    def opener() -> Any:
        path = os.path.realpath(device)
        cap = factory(path)
        if cap is not None and cap.isOpened():
            configure_v4l2(cap, path, settings)
        return cap

    return ReopeningSource(url, opener, (settings["w"], settings["h"]), settings["fps"], settings["backoff"])


# --- GStreamer pipe (CSI camera) -----------------------------------------------------------------

class PipeCapture:
    """A cv2.VideoCapture-like reader of raw BGR24 frames from a subprocess's stdout."""

    def __init__(self, argv: List[str], frame_size: Tuple[int, int]) -> None:
        self.frame_size = frame_size
        self.frame_bytes = frame_size[0] * frame_size[1] * 3
        try:
            self._proc: Optional[subprocess.Popen] = subprocess.Popen(
                argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL, bufsize=0)
        except OSError as exc:
            log.warning("cannot start %s: %s", argv[0], exc)
            self._proc = None

    def isOpened(self) -> bool:  # noqa: N802 - the cv2.VideoCapture spelling
        return self._proc is not None and self._proc.poll() is None

    def read(self) -> Tuple[bool, Optional[np.ndarray]]:
        if self._proc is None or self._proc.stdout is None:
            return False, None
        chunks, need = [], self.frame_bytes
        while need:
            b = self._proc.stdout.read(need)
            if not b:
                return False, None
            chunks.append(b)
            need -= len(b)
        w, h = self.frame_size
        return True, np.frombuffer(b"".join(chunks), np.uint8).reshape(h, w, 3).copy()

    def release(self) -> None:
        if self._proc is not None:
            if self._proc.poll() is None:
                self._proc.terminate()
                try:
                    self._proc.wait(timeout=2.0)
                except subprocess.TimeoutExpired:
                    self._proc.kill()
                    self._proc.wait()
            if self._proc.stdout is not None:
                self._proc.stdout.close()
            self._proc = None


def csi_pipeline(sensor_id: int, w: int, h: int, fps: float) -> List[str]:
    """gst-launch-1.0 argv for the Nano's CSI camera (nvarguscamerasrc) as BGR24 on stdout."""
    desc = (f"nvarguscamerasrc sensor-id={sensor_id} ! video/x-raw(memory:NVMM),width={w},height={h},"
            f"framerate={int(round(fps))}/1 ! nvvidconv ! video/x-raw,format=BGRx ! videoconvert ! "
            f"video/x-raw,format=BGR ! fdsink fd=1 sync=false")
    return ["gst-launch-1.0", "-q"] + shlex.split(desc)


def open_gst(scheme: str, rest: str, query: Dict[str, str], url: str, config: Any = None) -> ReopeningSource:
    """``csi:N[?w=&h=&fps=]`` (sensor N through nvarguscamerasrc) or ``gst:PIPELINE`` (a
    gst-launch-1.0 description whose last element writes BGR24 frames of [source] width_px x
    height_px to fd 1)."""
    if scheme == "csi":
        settings = _camera_settings(query, url, config)
        try:
            sensor = int(rest or "0")
        except ValueError:
            raise MoltError(f"source {url!r}: CSI sensor id {rest!r} is not an integer") from None
        argv = csi_pipeline(sensor, settings["w"], settings["h"], settings["fps"])
    elif scheme == "gst":
        settings = _camera_settings({}, url, config)
        if not rest.strip():
            raise MoltError(f"source {url!r}: empty GStreamer pipeline")
        argv = ["gst-launch-1.0", "-q"] + shlex.split(rest)
    else:  # pragma: no cover - parse_url only yields known schemes
        raise MoltError(f"source {url!r}: unknown scheme {scheme!r}")
    size = (settings["w"], settings["h"])
    return ReopeningSource(url, lambda: PipeCapture(argv, size), size, settings["fps"], settings["backoff"])
