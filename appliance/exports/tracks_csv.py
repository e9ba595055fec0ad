"""``tracks.csv``: a shot's tracks as one row per ball per tracked frame, for spreadsheets.

Columns: ``frame`` (source frame index), ``t_s`` (frame / fps, s), ``ball`` (id), ``colour``,
``x_px``, ``y_px`` (ball centre, source pixels), ``x_mm``, ``y_mm``, ``z_mm`` (table mm, contact
point; z negative while sinking into a pocket), ``state`` (``on_table`` or ``potted``) and
``uncertain`` (1 where the tracker marked the frame uncertain for that ball, else 0). Rows are by
frame, then by the ball's order in the shot file. Numbers as in the shot file (px 0.001, mm 0.01).
"""
import csv
import io
from typing import Any, Dict, Iterator, List

COLUMNS = ("frame", "t_s", "ball", "colour", "x_px", "y_px", "x_mm", "y_mm", "z_mm", "state", "uncertain")


def _uncertain(record: Dict[str, Any]) -> Dict[str, set]:
    q = record.get("quality")
    frames = q.get("uncertain_frames") if isinstance(q, dict) else None
    if not isinstance(frames, dict):
        return {}
    return {str(k): {int(f) for f in v} for k, v in frames.items() if isinstance(v, list)}


def track_rows(record: Dict[str, Any]) -> Iterator[List[Any]]:
    """The CSV rows (without the header) of a molt-shot/1 dict. ValueError naming the key."""
    try:
        fps = float(record["fps"])
        balls = record["balls"]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"tracks.csv: the shot lacks fps or balls ({exc})") from None
    if not fps > 0:
        raise ValueError(f"tracks.csv: fps must be positive (got {fps!r})")
    uncertain = _uncertain(record)
    rows = []
    for order, ball in enumerate(balls):
        bid = str(ball["id"])
        marked = uncertain.get(bid, set())
        for p in ball["track"]:
            f = int(p["frame"])
            rows.append((f, order, [f, round(f / fps, 4), bid, ball["colour"], p["x_px"], p["y_px"], p["x_mm"], p["y_mm"],
                                    p.get("z_mm", 0.0), p["state"], 1 if f in marked else 0]))
    rows.sort(key=lambda r: (r[0], r[1]))
    for _, _, row in rows:
        yield row


def tracks_csv(record: Dict[str, Any]) -> str:
    """The whole tracks.csv text (header first, ``\\r\\n`` line ends as RFC 4180 says)."""
    out = io.StringIO()
    w = csv.writer(out)
    w.writerow(COLUMNS)
    for row in track_rows(record):
        w.writerow(row)
    return out.getvalue()


__all__ = ["COLUMNS", "track_rows", "tracks_csv"]
