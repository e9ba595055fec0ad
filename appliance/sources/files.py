"""The sources with an end, and the simulated table: a video file (OpenCV), a folder of image
files, a raw ``BGR.dat`` and ``synth:`` (``molt_core.sim.live``). Opened by
``appliance.sources.open_source``; bad input is a MoltError naming the file and the problem.
"""
import logging
import re
import time
from pathlib import Path
from typing import Any, List, Optional, Tuple

import cv2
import numpy as np

from appliance.errors import MoltError
from appliance.sources.base import BGRDAT_SIZE, DEFAULT_FPS, IMAGE_SUFFIXES, Frame, FrameSource, Pacer

log = logging.getLogger(__name__)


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
        self._pacer = Pacer(self.fps, realtime)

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
        self._pacer = Pacer(self.fps, realtime)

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
        self._pacer = Pacer(self.fps, realtime)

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
        self._pacer = Pacer(self.fps, realtime)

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
