"""Where a ball leaves the playing area into a pocket, from its samples (for ``molt_core.insights.events``).

``table`` is an ``events.TableFrame``: ``length_mm``, ``width_mm`` and ``pockets_mm`` (P, 3) =
centre x, y and mouth radius, in table mm.

A ball's centre is on the cloth while it is inside the cushion lines and outside every pocket's
circle (the hole: a pocket set back beyond the line reaches less far onto the cloth, one centred
on the line a full radius); past either, the ball is over the pocket, already dropping.
"""
from typing import Optional

import numpy as np

from molt_core.insights.ball_motion import BallMotion
from molt_core.insights.smooth import MOVING

__all__ = ["MAX_RETURN_SPEED_M_S", "jaw_points", "last_inside", "lost_in_pocket", "on_cloth", "sunk_at"]

MAX_RETURN_SPEED_M_S = 3.0  # faster than any ball rattling back out of a pocket's jaws


def inside_lines(xy: np.ndarray, table) -> np.ndarray:
    """(N,) bool: centres (N, 2) mm inside the cushion lines."""
    return (xy[:, 0] >= 0.0) & (xy[:, 0] <= table.length_mm) & (xy[:, 1] >= 0.0) & (xy[:, 1] <= table.width_mm)


def in_pocket(xy: np.ndarray, table) -> np.ndarray:
    """(N,) bool: centres (N, 2) mm inside a pocket's circle."""
    c = table.pockets_mm
    if len(c) == 0:
        return np.zeros(len(xy), bool)
    return (np.linalg.norm(xy[:, None, :] - c[None, :, :2], axis=2) <= c[None, :, 2]).any(axis=1)


def on_cloth(xy: np.ndarray, table) -> np.ndarray:
    """(N,) bool: centres (N, 2) mm on the cloth: inside the cushion lines, over no pocket."""
    xy = np.asarray(xy, np.float64).reshape(-1, 2)
    return inside_lines(xy, table) & ~in_pocket(xy, table)


def last_inside(m: BallMotion, table) -> float:
    """Time of the last sample whose centre lies on the cloth (``on_cloth``; the last sample
    when the samples' mm are not kept, the first when none is on it)."""
    if m.y is None or len(m.y) != len(m.t):
        return float(m.t[-1])
    inside = on_cloth(np.asarray(m.y)[:, :2], table)
    return float(m.t[inside][-1]) if np.any(inside) else float(m.t[0])


def sunk_at(m: BallMotion, table) -> Optional[float]:
    """For a ball whose last sample lies past the cushion lines inside a pocket's circle and
    that is never seen back on the cloth (it has dropped: a tracker then holds on to the dark
    hole, its held samples dropped), the time of its last sample on the cloth; else None."""
    if m.y is None or len(m.y) != len(m.t) or len(table.pockets_mm) == 0:
        return None
    p = np.asarray(m.y)[-1:, :2]
    if inside_lines(p, table)[0] or not in_pocket(p, table)[0]:
        return None
    t_in = last_inside(m, table)
    # It must have rolled in: moving when it was last on the cloth.
    piece = int(m.motion.piece_of(np.array([t_in]), side="left")[0])
    return t_in if t_in < float(m.t[-1]) and m.motion.kinds[piece] == MOVING else None


def lost_in_pocket(frames: np.ndarray, xy_mm: np.ndarray, on: np.ndarray, table, fps: float,
                   max_speed_m_s: float = MAX_RETURN_SPEED_M_S, within: int = 6) -> Optional[int]:
    """Index of the sample where a tracker lost a ball in a pocket, or None.

    A ball whose centre is past the cushion lines inside a pocket's circle has dropped; a
    track that then returns onto the cloth through a jump no ball leaving a pocket can make
    (faster than ``max_speed_m_s`` between two of the next ``within`` on-table samples: a
    rattle in the jaws is slow) has left the ball in the pocket and followed something else.
    frames (N,), xy_mm (N, 2) table mm, on (N,) bool the samples on the cloth. Returns the index
    of the last on-table sample past the lines before the jump.
    """
    idx = np.flatnonzero(on)
    if len(idx) < 3 or len(table.pockets_mm) == 0:
        return None
    p = np.asarray(xy_mm, np.float64)[idx]
    f = np.asarray(frames, np.float64)[idx]
    past = ~inside_lines(p, table)
    in_mouth = in_pocket(p, table)
    step = np.linalg.norm(np.diff(p, axis=0), axis=1) / np.maximum(np.diff(f), 1.0) * fps / 1000.0  # m/s
    for k in np.flatnonzero(past & in_mouth):
        ahead = step[k:k + within]
        jump = np.flatnonzero(ahead > max_speed_m_s)
        if len(jump):
            j = k + int(jump[0])  # the step from sample j to j + 1 is the jump
            last_past = max(q for q in range(k, j + 1) if past[q] and in_mouth[q])
            return int(idx[last_past])
    return None


def jaw_points(table) -> np.ndarray:
    """(J, 3): jaw x, y and the cushion index of the side it ends (as the simulator builds them),
    measured from each pocket's point on the cushion lines (``pocket_line_mm``), not from its
    set-back centre: the cushions end where they do wherever the hole sits."""
    out = []
    L, W = table.length_mm, table.width_mm
    line = table.pockets_mm[:, :2] if table.pocket_line_mm is None else np.asarray(table.pocket_line_mm, np.float64)
    eps = 1e-6 * L
    for (x, y), r in zip(line, table.pockets_mm[:, 2]):
        x = 0.0 if abs(x) <= eps else (L if abs(x - L) <= eps else x)
        y = 0.0 if abs(y) <= eps else W if abs(y - W) <= eps else y
        corner = (x in (0.0, L)) and (y in (0.0, W))
        if corner:
            a = 1.35 * r
            sx = a if x == 0.0 else L - a
            sy = a if y == 0.0 else W - a
            out.append((sx, y, 0 if y == 0.0 else 2))
            out.append((x, sy, 3 if x == 0.0 else 1))
        else:
            side = 0 if y == 0.0 else 2
            out += [(x - r, y, side), (x + r, y, side)]
    return np.asarray(out, dtype=np.float64).reshape(-1, 3)
