"""The overlay video: the source frames with the tracking drawn on them (``molt track --overlay``).

Each frame shows every ball's path so far in its colour, a ring of its radius where it is and its
id beside it, and for one second after each event (strike, collision, cushion, pot) a marker on
the ball it names and a caption. Positions are the shot's own (source pixels); events are placed
at their first ball's position at the event's frame. Written as MP4 (``mp4v``) by OpenCV.
"""
import os
from typing import Any, Dict, Iterable, List, Optional, Tuple

import cv2
import numpy as np

from molt_core.shot import ShotTrack
from molt_core.table import DISPLAY_RGB

EVENT_BGR = {"strike": (255, 255, 255), "collision": (50, 215, 255), "cushion": (255, 215, 140),
             "pot": (90, 90, 255)}


def _bgr(colour: str) -> Tuple[int, int, int]:
    rgb = DISPLAY_RGB.get(colour, (0.8, 0.8, 0.8))
    return tuple(int(round(255 * c)) for c in reversed(rgb))


def _event_marks(shot: ShotTrack, events: List[Dict[str, Any]]) -> List[Tuple[int, str, Tuple[int, int], str]]:
    out = []
    for e in events:
        kind = str(e.get("type"))
        if kind not in EVENT_BGR or not e.get("balls"):
            continue
        frame = int(e.get("frame", -1))
        try:
            b = shot.ball(str(e["balls"][0]))
        except KeyError:
            continue
        i = int(np.searchsorted(b.frames, frame))
        if i >= len(b.frames):
            i = len(b.frames) - 1
        if i < 0 or len(b.frames) == 0:
            continue
        x, y = b.xy_px[i]
        out.append((frame, kind, (int(round(x)), int(round(y))), f"{kind} {' '.join(str(x) for x in e['balls'])}"))
    return out


def draw_overlay(image: np.ndarray, frame: int, shot: ShotTrack, marks: List[Tuple[int, str, Tuple[int, int], str]],
                 fps: float) -> np.ndarray:
    """A copy of ``image`` (H, W, 3) uint8 BGR, source frame ``frame``, with the tracking drawn."""
    out = np.ascontiguousarray(image, dtype=np.uint8).copy()
    for b in shot.balls:
        n = int(np.searchsorted(b.frames, frame, side="right"))
        if n == 0:
            continue
        c = _bgr(b.colour)
        on = ~b.potted[:n]
        pts = np.round(b.xy_px[:n][on]).astype(np.int32)
        if len(pts) > 1:
            cv2.polylines(out, [pts.reshape(-1, 1, 2)], False, c, 2, cv2.LINE_AA)
        if b.frames[n - 1] == frame and not b.potted[n - 1]:
            x, y = (int(round(v)) for v in b.xy_px[n - 1])
            r = max(3, int(round(b.radius_px)))
            cv2.circle(out, (x, y), r + 2, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.circle(out, (x, y), r + 2, c, 1, cv2.LINE_AA)
            cv2.putText(out, b.id, (x + r + 3, y - r), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(out, b.id, (x + r + 3, y - r), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    captions = []
    for ef, kind, (x, y), text in marks:
        if ef <= frame < ef + max(1, int(round(fps))):
            cv2.circle(out, (x, y), 14, EVENT_BGR[kind], 2, cv2.LINE_AA)
            captions.append((text, EVENT_BGR[kind]))
    label = f"frame {frame}  {frame / fps:.2f} s"
    cv2.putText(out, label, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, label, (8, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    for k, (text, c) in enumerate(captions[-3:]):
        cv2.putText(out, text, (8, 38 + 18 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(out, text, (8, 38 + 18 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.5, c, 1, cv2.LINE_AA)
    return out


def write_overlay(frames: Iterable[np.ndarray], shot: ShotTrack, path: str, fps: Optional[float] = None,
                  progress: Optional[Any] = None) -> int:
    """Write the overlay of ``frames`` (the source's frames from frame 0, BGR uint8) to ``path``
    (MP4) through a temporary file renamed at the end; returns the frames written. OSError when
    the video cannot be written (nothing is left behind)."""
    rate = float(fps or shot.fps)
    marks = _event_marks(shot, list(shot.extra.get("events") or ()))
    folder = os.path.dirname(os.path.abspath(path))
    tmp = os.path.join(folder, f".{os.path.basename(path)}.{os.getpid()}.tmp.mp4")
    writer = None
    n = 0
    try:
        for image in frames:
            if writer is None:
                h, w = image.shape[:2]
                writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), rate, (int(w), int(h)))
                if not writer.isOpened():
                    raise OSError(f"{path}: OpenCV cannot write an MP4 video here")
            writer.write(draw_overlay(image, n, shot, marks, rate))
            n += 1
            if progress is not None:
                progress(n)
        if writer is None:
            raise OSError(f"{path}: the source gave no frames")
        writer.release()
        writer = None
        os.replace(tmp, path)
    finally:
        if writer is not None:
            writer.release()
        if os.path.exists(tmp):
            os.unlink(tmp)
    return n


__all__ = ["draw_overlay", "write_overlay"]
