"""Where a ball leaves the playing area into a pocket, from its samples (for ``molt_core.events``).

``table`` is an ``events.TableFrame``: ``length_mm``, ``width_mm`` and ``pockets_mm`` (P, 3) =
centre x, y and mouth radius, in table mm.
"""
from typing import Optional

import numpy as np

from molt_core.smooth import MOVING
from molt_core.smooth_motion import BallMotion

__all__ = ["last_inside", "sunk_at"]


def last_inside(m: BallMotion, table) -> float:
    """Time of the last sample whose centre lies inside the cushion lines (the last sample
    when the samples' mm are not kept, the first when none is inside)."""
    if m.y is None or len(m.y) != len(m.t):
        return float(m.t[-1])
    y = np.asarray(m.y)[:, :2]
    inside = (y[:, 0] >= 0.0) & (y[:, 0] <= table.length_mm) & (y[:, 1] >= 0.0) & (y[:, 1] <= table.width_mm)
    return float(m.t[inside][-1]) if np.any(inside) else float(m.t[0])


def sunk_at(m: BallMotion, table) -> Optional[float]:
    """For a ball whose last sample lies past the cushion lines inside a pocket's mouth circle
    and that is never seen back on the cloth (it has dropped: a tracker then holds on to the
    dark hole, its held samples dropped), the time of its last sample inside the lines; else None."""
    if m.y is None or len(m.y) != len(m.t) or len(table.pockets_mm) == 0:
        return None
    p = np.asarray(m.y)[-1, :2]
    if 0.0 <= p[0] <= table.length_mm and 0.0 <= p[1] <= table.width_mm:
        return None
    c = table.pockets_mm
    if not np.any(np.linalg.norm(c[:, :2] - p, axis=1) <= c[:, 2]):
        return None
    t_in = last_inside(m, table)
    # It must have rolled in: moving when it was last inside the lines.
    piece = int(m.motion.piece_of(np.array([t_in]), side="left")[0])
    return t_in if t_in < float(m.t[-1]) and m.motion.kinds[piece] == MOVING else None
