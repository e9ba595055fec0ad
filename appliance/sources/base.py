"""What every frame source shares: ``Frame``, the ``FrameSource`` interface, the URL parsing
(``parse_url``, ``classify_path``), the typed query options (``query_options``) and the realtime
``Pacer``. The sources themselves are in ``appliance.sources.files`` and ``appliance.sources.live``;
``appliance.sources.open_source`` chooses one by URL.
"""
import os
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterator, Optional, Tuple
from urllib.parse import parse_qsl

import numpy as np

from appliance.errors import MoltError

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


def query_options(query: Dict[str, str], url: str, allowed: Dict[str, Tuple[type, float, float]]) -> Dict[str, Any]:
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


FPS_OPTION = (float, 0.1, 240.0)
SIZE_OPTION = (int, 16, 8192)


class Pacer:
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


