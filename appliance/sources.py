"""Frame sources behind one small interface, chosen by a URL-like string.

``open_source(url)`` returns a ``FrameSource``: ``read()`` gives the next ``Frame`` (or None at
the end of a finite source, or once closed), ``fps``, ``frame_size`` (w, h) and ``close()``;
sources are context managers and iterable.

=========================================  =====================================================
``file:PATH[?fps=F]``                      any video OpenCV decodes; ``realtime=True`` paces it at
                                           its own frame rate (or F)
``frames:DIR[?fps=F]``                     the image files of a folder in natural order (20 fps)
``bgrdat:PATH[?w=W&h=H&fps=F]``            raw BGR24 frames back to back (the paper's BGR.dat;
                                           640x480 at 20 fps by default)
``synth:MODALITY[?seed=N&shots=K&tier=T]`` a live simulated table (``molt_core.sim.live``;
                                           also ``&w=&h=&fps=``, ``&style=club`` for
                                           club-like sessions); endless without ``shots``
``v4l2:/dev/videoN`` or a by-id path       a USB camera (see ``appliance.sources_live``)
``csi:N`` or ``gst:PIPELINE``              the Nano's CSI camera through a gst-launch-1.0 pipe
=========================================  =====================================================

A bare path is classified by what it is: a /dev path is a camera, a folder is ``frames:``, a
``.dat`` file is ``bgrdat:``, any other file is ``file:``. Bad input is a MoltError naming the
file and the problem; a finite source checks at its end that it delivered what it announced.
"""
import logging
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Tuple
from urllib.parse import parse_qsl

import cv2
import numpy as np

from appliance.errors import MoltError

log = logging.getLogger(__name__)

SCHEMES = ("file", "frames", "bgrdat", "synth", "v4l2", "csi", "gst")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".ppm", ".pgm")
DEFAULT_FPS = 20.0
BGRDAT_SIZE = (640, 480)


@dataclass(frozen=True)
class Frame:
    """One frame: its index in the source (from 0), when it was read (time.monotonic(), s)
    and the (h, w, 3) uint8 BGR image."""

    index: int
    t_monotonic: float
    image: np.ndarray


class FrameSource:
    """The interface every source implements. ``finite`` is False for cameras and live tables."""

    url: str = ""
    fps: float = DEFAULT_FPS
    frame_size: Tuple[int, int] = (0, 0)
    finite: bool = True

    def read(self) -> Optional[Frame]:
        raise NotImplementedError

    def close(self) -> None:
        pass

    def __enter__(self) -> "FrameSource":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __iter__(self) -> Iterator[Frame]:
        while True:
            f = self.read()
            if f is None:
                return
            yield f


# --- URL parsing ---------------------------------------------------------------------------------

def parse_url(url: str) -> Tuple[str, str, Dict[str, str]]:
    """``scheme:rest?query`` -> (scheme, rest, query dict); a bare path gets its scheme from what
    it is. MoltError for an unknown scheme or a missing path."""
    if not isinstance(url, str) or not url.strip():
        raise MoltError("source: empty source URL")
    m = re.match(r"^([a-z][a-z0-9]*):(.*)$", url)
    if m and m.group(1) in SCHEMES:
        scheme, rest = m.group(1), m.group(2)
    elif m and len(m.group(1)) > 1 and not os.path.exists(url):
        raise MoltError(f"source {url!r}: unknown scheme {m.group(1)!r}; allowed: {', '.join(SCHEMES)} or a path")
    else:
        scheme, rest = "", url
    query: Dict[str, str] = {}
    if "?" in rest and scheme not in ("gst", ""):
        rest, q = rest.split("?", 1)
        for k, v in parse_qsl(q, keep_blank_values=True):
            query[k] = v
    if not scheme:
        scheme = classify_path(rest)
    if scheme in ("file", "frames", "bgrdat") and not rest:
        raise MoltError(f"source {url!r}: no path given")
    return scheme, rest, query


def classify_path(path: str) -> str:
    """The scheme a bare path stands for: v4l2 (a /dev node or by-id link), frames (a folder),
    bgrdat (a .dat file) or file (anything else)."""
    if path.startswith("/dev/video") or path.startswith("/dev/v4l/"):
        return "v4l2"
    p = Path(path)
    if p.is_dir():
        return "frames"
    if p.suffix.lower() == ".dat":
        return "bgrdat"
    return "file"


def _query(query: Dict[str, str], url: str, allowed: Dict[str, Tuple[type, float, float]]) -> Dict[str, Any]:
    """Typed, bounded query values; MoltError naming the key, the value and the allowed range."""
    out: Dict[str, Any] = {}
    for k, v in query.items():
        if k not in allowed:
            raise MoltError(f"source {url!r}: unknown option {k!r}; allowed: {', '.join(sorted(allowed)) or 'none'}")
        typ, lo, hi = allowed[k]
        try:
            val = typ(v)
        except ValueError:
            raise MoltError(f"source {url!r}: option {k}={v!r} is not a valid {typ.__name__}") from None
        if typ in (int, float) and not (lo <= val <= hi):
            raise MoltError(f"source {url!r}: option {k}={v} out of range [{lo:g}, {hi:g}]")
        out[k] = val
    return out


_FPS = (float, 0.1, 240.0)
_SIZE = (int, 16, 8192)


# --- finite sources ------------------------------------------------------------------------------

class _Pacer:
    """Sleeps so that frame i is returned no earlier than t0 + i / fps (realtime playback)."""

    def __init__(self, fps: float, enabled: bool) -> None:
        self.fps, self.enabled, self.t0 = fps, enabled, None  # type: float, bool, Optional[float]

    def wait(self, index: int) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if self.t0 is None:
            self.t0 = now
        delay = self.t0 + index / self.fps - now
        if delay > 0:
            time.sleep(delay)


class VideoFileSource(FrameSource):
    """A video file through OpenCV (FFmpeg). Raises MoltError if it cannot be opened or decoded,
    changes frame size, or ends more than one frame short of the count its container announces."""

    def __init__(self, path: str, realtime: bool = False, fps: Optional[float] = None, url: str = "") -> None:
        self.url = url or f"file:{path}"
        self.path = path
        if not Path(path).is_file():
            raise MoltError(f"{path}: no such video file")
        self._cap = cv2.VideoCapture(path)
        if not self._cap.isOpened():
            raise MoltError(f"{path}: cannot open as a video (unreadable, truncated or not a video)")
        ok, first = self._cap.read()
        if not ok or first is None:
            self._cap.release()
            raise MoltError(f"{path}: no frame could be decoded (truncated or corrupt video)")
        self._first: Optional[np.ndarray] = first
        own_fps = float(self._cap.get(cv2.CAP_PROP_FPS) or 0.0)
        if fps is not None:
            self.fps = float(fps)
        elif 0.1 <= own_fps <= 1000.0:
            self.fps = own_fps
        else:
            log.warning("%s: no usable frame rate in the file (%r); assuming %.0f fps", path, own_fps, DEFAULT_FPS)
            self.fps = DEFAULT_FPS
        self.frame_size = (int(first.shape[1]), int(first.shape[0]))
        count = self._cap.get(cv2.CAP_PROP_FRAME_COUNT)
        self.announced_frames = int(count) if count and count > 0 else None
        self._index = 0
        self._done = False
        self._pacer = _Pacer(self.fps, realtime)

    def read(self) -> Optional[Frame]:
        if self._done:
            return None
        if self._first is not None:
            img, self._first = self._first, None
        else:
            ok, img = self._cap.read()
            if not ok or img is None:
                self._finish()
                return None
        if (img.shape[1], img.shape[0]) != self.frame_size:
            self.close()
            raise MoltError(f"{self.path}: frame {self._index} is {img.shape[1]}x{img.shape[0]}, "
                            f"the first was {self.frame_size[0]}x{self.frame_size[1]}")
        self._pacer.wait(self._index)
        frame = Frame(self._index, time.monotonic(), img)
        self._index += 1
        return frame

    def _finish(self) -> None:
        self.close()
        n = self._index
        if self.announced_frames is not None and n < self.announced_frames - 1:
            raise MoltError(f"{self.path}: truncated or corrupt video: decoded {n} of the "
                            f"{self.announced_frames} frames its container announces")

    def close(self) -> None:
        self._done = True
        if self._cap is not None:
            self._cap.release()


def _natural_key(name: str) -> List[Any]:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


class FramesDirSource(FrameSource):
    """The image files of a folder (by suffix, natural order: 2.png before 10.png)."""

    def __init__(self, folder: str, realtime: bool = False, fps: Optional[float] = None, url: str = "") -> None:
        self.url = url or f"frames:{folder}"
        self.folder = folder
        p = Path(folder)
        if not p.is_dir():
            raise MoltError(f"{folder}: no such folder of frames")
        self.files = sorted((f for f in p.iterdir() if f.is_file() and f.suffix.lower() in IMAGE_SUFFIXES
                             and not f.name.startswith(".")), key=lambda f: _natural_key(f.name))
        if not self.files:
            raise MoltError(f"{folder}: empty folder: no image files ({', '.join(IMAGE_SUFFIXES)})")
        self.fps = float(fps) if fps is not None else DEFAULT_FPS
        first = self._load(0)
        self._first: Optional[np.ndarray] = first
        self.frame_size = (int(first.shape[1]), int(first.shape[0]))
        self._index = 0
        self._pacer = _Pacer(self.fps, realtime)

    def _load(self, i: int) -> np.ndarray:
        img = cv2.imread(str(self.files[i]), cv2.IMREAD_COLOR)
        if img is None:
            raise MoltError(f"{self.files[i]}: cannot read image (corrupt or not an image)")
        return img

    def read(self) -> Optional[Frame]:
        i = self._index
        if i >= len(self.files):
            return None
        if self._first is not None:
            img, self._first = self._first, None
        else:
            img = self._load(i)
        if (img.shape[1], img.shape[0]) != self.frame_size:
            raise MoltError(f"{self.files[i]}: image is {img.shape[1]}x{img.shape[0]}, "
                            f"the first was {self.frame_size[0]}x{self.frame_size[1]}")
        self._pacer.wait(i)
        self._index += 1
        return Frame(i, time.monotonic(), img)

    def close(self) -> None:
        self._index = len(self.files)


class BgrDatSource(FrameSource):
    """Raw BGR24 frames back to back (the paper dataset's BGR.dat), read one frame at a time."""

    def __init__(self, path: str, size: Tuple[int, int] = BGRDAT_SIZE, fps: float = DEFAULT_FPS,
                 realtime: bool = False, url: str = "") -> None:
        self.url = url or f"bgrdat:{path}"
        self.path = path
        if not Path(path).is_file():
            raise MoltError(f"{path}: no such BGR.dat file")
        w, h = int(size[0]), int(size[1])
        self.frame_size = (w, h)
        self.fps = float(fps)
        self.frame_bytes = w * h * 3
        total = Path(path).stat().st_size
        n, rem = divmod(total, self.frame_bytes)
        if total == 0:
            raise MoltError(f"{path}: empty file (no {w}x{h} BGR24 frames)")
        if rem:
            raise MoltError(f"{path}: size {total} bytes is not a whole number of {w}x{h} BGR24 frames "
                            f"({self.frame_bytes} bytes each): {n} frames and {rem} bytes left over "
                            f"(give ?w=&h= if the frames are another size)")
        self.n_frames = n
        self._fh = open(path, "rb")
        self._index = 0
        self._pacer = _Pacer(self.fps, realtime)

    def read(self) -> Optional[Frame]:
        if self._fh is None or self._index >= self.n_frames:
            return None
        buf = self._fh.read(self.frame_bytes)
        if len(buf) != self.frame_bytes:      # the file shrank while we read it
            self.close()
            raise MoltError(f"{self.path}: truncated at frame {self._index} (file changed while reading)")
        w, h = self.frame_size
        img = np.frombuffer(buf, np.uint8).reshape(h, w, 3).copy()
        self._pacer.wait(self._index)
        frame = Frame(self._index, time.monotonic(), img)
        self._index += 1
        return frame

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None


class SynthSource(FrameSource):
    """A live simulated table (molt_core.sim.live.LiveTable): stills, arms, shots, forever or for
    ``shots`` shots. ``realtime`` paces it at its frame rate (the daemon's default camera)."""

    def __init__(self, modality_name: str, seed: int = 0, shots: Optional[int] = None, tier: str = "realistic",
                 realtime: bool = False, url: str = "", modality: Any = None, **table_options: Any) -> None:
        self.url = url or f"synth:{modality_name}"
        try:
            from molt_core.sim.live import LiveTable
        except ImportError as exc:
            raise MoltError(f"source {self.url!r}: the simulator is not available ({exc})") from None
        if modality is None:
            from molt_core.table import MODALITIES, modality_preset
            if modality_name not in MODALITIES:
                raise MoltError(f"source {self.url!r}: unknown modality {modality_name!r}; allowed: {', '.join(MODALITIES)}")
            modality = modality_preset(modality_name)
        try:
            self.table = LiveTable(modality, seed, shots=shots, tier=tier, **table_options)
        except ValueError as exc:
            raise MoltError(f"source {self.url!r}: {exc}") from None
        self.fps = float(self.table.fps)
        self.frame_size = tuple(self.table.frame_size)  # type: ignore[assignment]
        self.finite = shots is not None
        self._index = 0
        self._closed = False
        self._pacer = _Pacer(self.fps, realtime)

    def read(self) -> Optional[Frame]:
        if self._closed:
            return None
        img = self.table.next_frame()
        if img is None:
            return None
        self._pacer.wait(self._index)
        frame = Frame(self._index, time.monotonic(), img)
        self._index += 1
        return frame

    def close(self) -> None:
        self._closed = True


# --- the factory ---------------------------------------------------------------------------------

def open_source(url: str, realtime: bool = False, config: Any = None,
                capture_factory: Optional[Callable[[str], Any]] = None) -> FrameSource:
    """Open a frame source by URL (see the module docstring).

    realtime: pace finite sources at their frame rate (cameras are always live).
    config: an ``appliance.config.SourceConfig`` whose camera settings (fourcc, size, fps,
    buffer, reopen backoff) are the defaults for ``v4l2:``/``csi:``; URL options override them.
    capture_factory: for ``v4l2:``, a callable(device path) -> a cv2.VideoCapture-like object
    (tests inject a fake camera).
    """
    scheme, rest, query = parse_url(url)
    if scheme == "file":
        q = _query(query, url, {"fps": _FPS})
        return VideoFileSource(rest, realtime=realtime, fps=q.get("fps"), url=url)
    if scheme == "frames":
        q = _query(query, url, {"fps": _FPS})
        return FramesDirSource(rest, realtime=realtime, fps=q.get("fps"), url=url)
    if scheme == "bgrdat":
        q = _query(query, url, {"w": _SIZE, "h": _SIZE, "fps": _FPS})
        size = (q.get("w", BGRDAT_SIZE[0]), q.get("h", BGRDAT_SIZE[1]))
        return BgrDatSource(rest, size=size, fps=q.get("fps", DEFAULT_FPS), realtime=realtime, url=url)
    if scheme == "synth":
        q = _query(query, url, {"seed": (int, 0, 2 ** 31 - 1), "shots": (int, 1, 100), "tier": (str, 0, 0),
                                "w": (int, 64, 4096), "h": (int, 48, 4096), "fps": (float, 5.0, 240.0),
                                "style": (str, 0, 0)})
        tier = q.get("tier", "realistic")
        if tier not in ("clean", "realistic", "hard", "looks"):
            raise MoltError(f"source {url!r}: tier {tier!r} not one of clean, realistic, hard, looks")
        style = q.get("style", "calm")
        if style not in ("calm", "club"):
            raise MoltError(f"source {url!r}: style {style!r} not one of calm, club")
        size = (q.get("w", 640), q.get("h", 480))
        return SynthSource(rest or "snooker", seed=q.get("seed", 0), shots=q.get("shots"), tier=tier,
                           realtime=realtime, url=url, frame_size=size, fps=q.get("fps", DEFAULT_FPS), style=style)
    from appliance import sources_live
    if scheme == "v4l2":
        return sources_live.open_v4l2(rest, query, url, config, capture_factory)
    return sources_live.open_gst(scheme, rest, query, url, config)
