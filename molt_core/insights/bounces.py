"""The cushions a ball's velocity jump bounced off (for ``molt_core.insights.events``).

- ``jump_cushions``: a jump next to a cushion line that turned the motion towards it round (or
  mostly stopped it: a tracker lags at the rail), or, short of the line, a clean strong reversal
  towards it; in a corner (or a corner pocket's jaws) both lines' normal motion reversed and the
  change along the corner's diagonal (``corner_reversal``); else a pocket jaw it was pushed off;
- ``way_out``: the jump that ends a struck ball's short first piece, after which the piece is
  the way it left (a ball struck into a cushion and off it between two frames).

Table millimetres and frames, as in ``molt_core.insights.events``; ``table`` is its
``TableFrame`` and ``prm`` its ``EventParams``.
"""
from typing import List, Optional, Tuple

import numpy as np

from molt_core.insights.ball_motion import JUMP, BallMotion, Boundary

# Outward normals of the cushion lines (top, right, bottom, left), as ``events._NORMALS``.
NORMALS = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
CORNER_COS = 0.7071        # a corner bounce's velocity change is within 45 degrees of its diagonal
WAY_OUT_FRAMES = 2.5       # a start's piece this short may hide a bounce (``way_out``)


def turned(bd: Boundary, n: np.ndarray) -> bool:
    """The motion towards a line (outward normal n) was reversed, or mostly stopped (a tracker
    that lags at the rail shows the ball leaving late), by the velocity jump, and the jump is
    mostly along the normal."""
    vn_in, vn_out = float(bd.v_left @ n), float(bd.v_right @ n)
    dv = bd.v_right - bd.v_left
    return vn_in > 0.0 and (vn_out < 0.0 or (vn_out < 0.25 * vn_in and abs(dv @ n) > 0.7 * np.linalg.norm(dv)))


def corner_reversal(bd: Boundary, gaps: np.ndarray, tol: float, far: float) -> List[int]:
    """The two lines of a corner a velocity jump reversed the motion off (their indices, the
    nearer first), or []: both gaps within [-tol, far], the normal velocity towards each line
    reversed, and the change within 45 degrees of the corner's inward diagonal."""
    dv = bd.v_right - bd.v_left
    for k in range(4):
        k2 = (k + 1) % 4
        if not (-tol <= gaps[k] <= far and -tol <= gaps[k2] <= far):
            continue
        n1, n2 = NORMALS[k], NORMALS[k2]
        if min(bd.v_left @ n1, bd.v_left @ n2) <= 0.0 or max(bd.v_right @ n1, bd.v_right @ n2) >= 0.0:
            continue
        if -(dv @ (n1 + n2)) / np.sqrt(2.0) > CORNER_COS * np.linalg.norm(dv):
            return [k, k2] if gaps[k] <= gaps[k2] else [k2, k]
    return []


def jump_cushions(bd: Boundary, r: float, sigma: float, table, jaws: np.ndarray,
                  prm) -> List[Tuple[int, bool]]:
    """The cushions a velocity jump bounced off: [(cushion index, True for the cushion line /
    False for a pocket jaw)]. Two in a corner (both normal components reversed; they come less
    than a frame apart), in the order the incoming path reaches their lines."""
    gaps = table.cushion_gaps(bd.position, r)
    tol = max(prm.cushion_tol_ball * r, prm.sigmas * sigma)
    dv = bd.v_right - bd.v_left
    lines = []
    for corner in (False, True):
        for k in range(4):
            n = NORMALS[k]
            vn = bd.v_left @ n
            # Within tolerance of the line; in a corner (one line already hit) the other line
            # also when the incoming path would reach it within a frame.
            reach = tol + (min(vn, r) if corner else 0.0)
            if turned(bd, n) and -tol <= gaps[k] <= reach and k not in [q for _, q in lines]:
                lines.append((max(gaps[k], 0.0) / vn, k))
        if not lines:
            break
    if lines:
        return [(k, True) for _, k in sorted(lines)]
    # A clean, strong reversal of the motion towards the nearest line is a cushion even when
    # the tracked centre stops short of the line (trackers lag and mis-place balls at the rail).
    k = int(np.argmin(gaps))
    n = NORMALS[k]
    vn_in = bd.v_left @ n
    if -tol <= gaps[k] <= prm.cushion_far_ball * r and vn_in > 0.3 * np.linalg.norm(bd.v_left) \
            and turned(bd, n) and abs(dv @ n) > 0.7 * np.linalg.norm(dv):
        return [(k, True)]
    # The same in a corner or a corner pocket's jaws: both normal components reversed, the change
    # mostly along the corner's diagonal (it splits between the two lines), both lines near.
    corner = corner_reversal(bd, gaps, tol, prm.cushion_far_ball * r)
    if corner:
        return [(k, True) for k in corner]
    for x, y, k in jaws:
        rel = bd.position - (x, y)
        dist = float(np.linalg.norm(rel))
        if abs(dist - r) <= tol and dv @ rel > 0.5 * np.linalg.norm(dv) * dist:
            return [(int(k), False)]
    return []


def way_out(m: BallMotion, bd: Boundary) -> Optional[Boundary]:
    """The jump that ends a start's piece when that piece is short (within WAY_OUT_FRAMES): a
    ball struck and off a cushion between two frames shows one blurred sample in between, and
    the piece through it has neither the push's velocity nor the rebound's; the piece after the
    jump is the way the ball left. None otherwise."""
    b = next(i for i, x in enumerate(m.boundaries) if x is bd)
    if b + 1 >= len(m.boundaries):
        return None
    nxt = m.boundaries[b + 1]
    if nxt.label != JUMP or nxt.tau - bd.tau > WAY_OUT_FRAMES or not (bd.short or nxt.short):
        return None
    return nxt
