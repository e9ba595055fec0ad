"""The stored top-view thumbnail of a shot: every ball's path drawn on the baize, as PNG bytes."""
from typing import Any, Dict, Tuple

import cv2
import numpy as np

from molt_core.table import DISPLAY_RGB

_BAIZE_BGR = (40, 110, 20)
_RAIL_BGR = (20, 45, 90)


def render_thumbnail(shot_dict: Dict[str, Any], width_px: int = 320) -> bytes:
    """A top view of a molt-shot/1 dict: baize, each ball's path in table mm, its end position.

    width_px: image width (64..2048); the height follows the baize's aspect. Returns PNG bytes.
    Raises ValueError naming the key when the dict lacks ``baize.size_mm`` or ``balls``.
    """
    if not isinstance(width_px, int) or not (64 <= width_px <= 2048):
        raise ValueError(f"render_thumbnail: width_px must be an integer in 64..2048 (got {width_px!r})")
    try:
        length_mm, breadth_mm = (float(v) for v in shot_dict["baize"]["size_mm"])
        balls = shot_dict["balls"]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"render_thumbnail: shot dict lacks baize.size_mm or balls ({exc})") from None
    if length_mm <= 0 or breadth_mm <= 0:
        raise ValueError(f"render_thumbnail: baize.size_mm must be positive (got {[length_mm, breadth_mm]})")
    margin = max(4, width_px // 40)
    inner_w = width_px - 2 * margin
    scale = inner_w / length_mm
    height_px = int(round(breadth_mm * scale)) + 2 * margin
    img = np.empty((height_px, width_px, 3), np.uint8)
    img[:] = _RAIL_BGR
    cv2.rectangle(img, (margin, margin), (width_px - margin - 1, height_px - margin - 1), _BAIZE_BGR, -1)

    def to_px(x_mm: float, y_mm: float) -> Tuple[int, int]:
        return int(round(margin + x_mm * scale)), int(round(margin + y_mm * scale))

    radius = max(2, int(round(26.0 * scale)))
    for ball in balls:
        rgb = DISPLAY_RGB.get(str(ball.get("colour")), (0.8, 0.8, 0.8))
        bgr = tuple(int(round(255 * c)) for c in reversed(rgb))
        pts = [to_px(p["x_mm"], p["y_mm"]) for p in ball.get("track", ()) if p.get("state") != "potted"]
        if not pts:
            continue
        if len(pts) > 1:
            cv2.polylines(img, [np.asarray(pts, np.int32).reshape(-1, 1, 2)], False, bgr, 2, cv2.LINE_AA)
        cv2.circle(img, pts[-1], radius, bgr, -1, cv2.LINE_AA)
        cv2.circle(img, pts[-1], radius, (0, 0, 0), 1, cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError("render_thumbnail: PNG encoding failed")
    return buf.tobytes()


__all__ = ["render_thumbnail"]
