"""The trajectory picture of a shot, as SVG (table millimetres as user units) or PNG.

Drawn from the shot file alone: the baize inside a rail, the pocket holes (``baize.pockets``),
each ball's path in its colour from a ring at its start to a disc of its radius
(``balls[].radius_mm``) at its end (none for a potted ball), and the events where they happened:
strike (triangle), collision (ring), cushion (diamond), pot (cross). Shots written before the
pockets and radii were stored draw without pockets and with 26 mm balls.
"""
from typing import Any, Dict, List, Tuple
from xml.sax.saxutils import escape

import cv2
import numpy as np

from molt_core.table import DISPLAY_RGB

RAIL_MM = 60.0
DEFAULT_RADIUS_MM = 26.0
BAIZE_RGB = (0.08, 0.43, 0.16)
RAIL_RGB = (0.35, 0.18, 0.08)
POCKET_RGB = (0.04, 0.04, 0.04)
EVENT_RGB = {"strike": (1.0, 1.0, 1.0), "collision": (1.0, 0.85, 0.2), "cushion": (0.55, 0.85, 1.0),
             "pot": (1.0, 0.35, 0.35), "rest": (0.8, 0.8, 0.8)}
MARKER_MM = 24.0


def scene(record: Dict[str, Any]) -> Dict[str, Any]:
    """What the picture shows, in table mm: size, pockets, per-ball paths, events.
    ValueError naming the key when the shot lacks baize.size_mm or balls."""
    try:
        length, width = (float(v) for v in record["baize"]["size_mm"])
        balls = record["balls"]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"trajectory picture: the shot lacks baize.size_mm or balls ({exc})") from None
    if not (length > 0 and width > 0):
        raise ValueError(f"trajectory picture: baize.size_mm must be positive (got {[length, width]})")
    paths = []
    for b in balls:
        pts = [(float(p["x_mm"]), float(p["y_mm"])) for p in b.get("track", ()) if p.get("state") != "potted"]
        if not pts:
            continue
        potted = any(p.get("state") == "potted" for p in b.get("track", ()))
        paths.append({"id": str(b.get("id")), "rgb": DISPLAY_RGB.get(str(b.get("colour")), (0.8, 0.8, 0.8)),
                      "points": pts, "radius_mm": float(b.get("radius_mm") or DEFAULT_RADIUS_MM), "potted": potted})
    pockets = [(float(p["x_mm"]), float(p["y_mm"]), float(p["radius_mm"]))
               for p in (record["baize"].get("pockets") or ())]
    events = [{"type": str(e.get("type")), "x_mm": float(e["x_mm"]), "y_mm": float(e["y_mm"]),
               "frame": int(e.get("frame", 0)), "balls": [str(x) for x in e.get("balls", ())]}
              for e in (record.get("events") or ()) if isinstance(e, dict)
              and e.get("x_mm") is not None and e.get("y_mm") is not None and e.get("type") != "rest"]
    return {"size_mm": (length, width), "pockets": pockets, "paths": paths, "events": events}


def _hex(rgb: Tuple[float, float, float]) -> str:
    return "#" + "".join(f"{int(round(255 * max(0.0, min(1.0, c)))):02x}" for c in rgb)


def _marker_svg(kind: str, x: float, y: float) -> str:
    s, c = MARKER_MM, _hex(EVENT_RGB.get(kind, (1, 1, 1)))
    if kind == "strike":
        pts = f"{x:.1f},{y - s:.1f} {x + s * 0.87:.1f},{y + s * 0.5:.1f} {x - s * 0.87:.1f},{y + s * 0.5:.1f}"
        return f'<polygon points="{pts}" fill="none" stroke="{c}" stroke-width="5"/>'
    if kind == "cushion":
        pts = f"{x:.1f},{y - s:.1f} {x + s:.1f},{y:.1f} {x:.1f},{y + s:.1f} {x - s:.1f},{y:.1f}"
        return f'<polygon points="{pts}" fill="none" stroke="{c}" stroke-width="5"/>'
    if kind == "pot":
        return (f'<path d="M{x - s:.1f},{y - s:.1f}L{x + s:.1f},{y + s:.1f}M{x - s:.1f},{y + s:.1f}L{x + s:.1f},{y - s:.1f}"'
                f' stroke="{c}" stroke-width="7"/>')
    return f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{s:.1f}" fill="none" stroke="{c}" stroke-width="5"/>'


def trajectory_svg(record: Dict[str, Any]) -> str:
    """An SVG document (user units = table mm, origin at the baize's top-left corner)."""
    sc = scene(record)
    length, width = sc["size_mm"]
    r = RAIL_MM
    out: List[str] = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="{-r:g} {-r:g} {length + 2 * r:g} {width + 2 * r:g}" '
        f'width="{(length + 2 * r) / 4:.0f}" height="{(width + 2 * r) / 4:.0f}">',
        f'<title>{escape(str(record.get("modality", "shot")))} shot: trajectories</title>',
        f'<rect x="{-r:g}" y="{-r:g}" width="{length + 2 * r:g}" height="{width + 2 * r:g}" fill="{_hex(RAIL_RGB)}"/>',
        f'<rect x="0" y="0" width="{length:g}" height="{width:g}" fill="{_hex(BAIZE_RGB)}"/>',
        '<g class="pockets">']
    out += [f'<circle cx="{x:.1f}" cy="{y:.1f}" r="{pr:.1f}" fill="{_hex(POCKET_RGB)}"/>' for x, y, pr in sc["pockets"]]
    out.append('</g><g class="paths">')
    for p in sc["paths"]:
        c = _hex(p["rgb"])
        pts = " ".join(f"{x:.1f},{y:.1f}" for x, y in p["points"])
        out.append(f'<g class="ball" data-ball="{escape(p["id"])}">')
        if len(p["points"]) > 1:
            out.append(f'<polyline points="{pts}" fill="none" stroke="{c}" stroke-width="8" stroke-linejoin="round"/>')
        x0, y0 = p["points"][0]
        out.append(f'<circle cx="{x0:.1f}" cy="{y0:.1f}" r="{p["radius_mm"]:.1f}" fill="none" stroke="{c}" stroke-width="4"/>')
        if not p["potted"]:
            x1, y1 = p["points"][-1]
            out.append(f'<circle cx="{x1:.1f}" cy="{y1:.1f}" r="{p["radius_mm"]:.1f}" fill="{c}" stroke="#000" stroke-width="2"/>')
        out.append("</g>")
    out.append('</g><g class="events">')
    for e in sc["events"]:
        out.append(f'<g class="event {escape(e["type"])}" data-frame="{e["frame"]}">'
                   f'{_marker_svg(e["type"], e["x_mm"], e["y_mm"])}</g>')
    out.append("</g></svg>")
    return "\n".join(out) + "\n"


def trajectory_png(record: Dict[str, Any], width_px: int = 1024) -> bytes:
    """The same picture as PNG bytes, ``width_px`` wide (160..4096), height by the table's aspect."""
    if not isinstance(width_px, int) or isinstance(width_px, bool) or not (160 <= width_px <= 4096):
        raise ValueError(f"trajectory picture: width_px must be an integer in 160..4096 (got {width_px!r})")
    sc = scene(record)
    length, width = sc["size_mm"]
    scale = width_px / (length + 2 * RAIL_MM)
    height_px = int(round((width + 2 * RAIL_MM) * scale))

    def bgr(rgb: Tuple[float, float, float]) -> Tuple[int, int, int]:
        return tuple(int(round(255 * max(0.0, min(1.0, c)))) for c in reversed(rgb))

    def px(x: float, y: float) -> Tuple[int, int]:
        return int(round((x + RAIL_MM) * scale)), int(round((y + RAIL_MM) * scale))

    def mm(d: float, least: int = 1) -> int:
        return max(least, int(round(d * scale)))

    img = np.empty((height_px, width_px, 3), np.uint8)
    img[:] = bgr(RAIL_RGB)
    cv2.rectangle(img, px(0, 0), px(length, width), bgr(BAIZE_RGB), -1)
    for x, y, r in sc["pockets"]:
        cv2.circle(img, px(x, y), mm(r), bgr(POCKET_RGB), -1, cv2.LINE_AA)
    cv2.rectangle(img, px(0, 0), px(length, width), bgr(BAIZE_RGB), 0)
    for p in sc["paths"]:
        c = bgr(p["rgb"])
        pts = np.asarray([px(x, y) for x, y in p["points"]], np.int32).reshape(-1, 1, 2)
        if len(pts) > 1:
            cv2.polylines(img, [pts], False, c, mm(8.0, 2), cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in pts[0, 0]), mm(p["radius_mm"], 2), c, mm(4.0), cv2.LINE_AA)
        if not p["potted"]:
            end = tuple(int(v) for v in pts[-1, 0])
            cv2.circle(img, end, mm(p["radius_mm"], 2), c, -1, cv2.LINE_AA)
            cv2.circle(img, end, mm(p["radius_mm"], 2), (0, 0, 0), 1, cv2.LINE_AA)
    s = MARKER_MM
    for e in sc["events"]:
        x, y, c, t = e["x_mm"], e["y_mm"], bgr(EVENT_RGB.get(e["type"], (1, 1, 1))), mm(5.0, 1)
        if e["type"] in ("strike", "cushion"):
            shape = ([(x, y - s), (x + s * 0.87, y + s * 0.5), (x - s * 0.87, y + s * 0.5)] if e["type"] == "strike"
                     else [(x, y - s), (x + s, y), (x, y + s), (x - s, y)])
            cv2.polylines(img, [np.asarray([px(*q) for q in shape], np.int32).reshape(-1, 1, 2)], True, c, t, cv2.LINE_AA)
        elif e["type"] == "pot":
            cv2.line(img, px(x - s, y - s), px(x + s, y + s), c, mm(7.0), cv2.LINE_AA)
            cv2.line(img, px(x - s, y + s), px(x + s, y - s), c, mm(7.0), cv2.LINE_AA)
        else:
            cv2.circle(img, px(x, y), mm(s), c, t, cv2.LINE_AA)
    ok, buf = cv2.imencode(".png", img)
    if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
        raise RuntimeError("trajectory picture: PNG encoding failed")
    return buf.tobytes()


__all__ = ["scene", "trajectory_png", "trajectory_svg"]
