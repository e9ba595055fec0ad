"""Tracks whose motion nothing explains (for ``molt_core.events``).

Nothing sets a ball at rest moving but the cue (the cue ball's strike) or another ball. A track
that sets off with no strike, no collision, no unseen hit and no moving ball anywhere near where
it started is something else: a hand, a sleeve or the cue taken for a ball at detection (on the
real clips a bridge hand reads as the pink, a sleeve as the black, and they leave with the arm),
or a tracker glitch on a real ball (a still ball's track jumping, a ball whose hitter was lost).
Its motion makes no events, and the summary names it. The motion alone does not tell a hand
from a real ball whose hitter the analysis lost: on rendered shots such balls, tracked to a
fraction of a pixel, set off as far from any mover and as fast as the real clips' hands do; so
the track is kept as it is. A ball whose hit the events missed but whose hitter was beside it
(within about one sum of the radii; the real clips' hands and sleeves start 8 or more away)
keeps its events.
"""
from typing import Any, Dict, List, Optional

import numpy as np

from molt_core.smooth_motion import START, BallMotion, Boundary

__all__ = ["unexplained_movers"]


def unexplained_movers(motions: Dict[str, BallMotion], infos: Dict[str, Any], cue: Optional[str], used: set,
                       events: List[dict], reach: float) -> List[str]:
    """Ids (sorted) of the tracks, not the cue ball, whose first start has no cause (not in
    ``used``, the starts the events explained; no collision of theirs before it) and no moving
    ball within ``reach`` sums of the radii of where they started (other such tracks do not
    count as movers). infos: per id, with ``radius_mm``."""
    unexplained = {a: bd for a in motions if a != cue for bd in [_moved_by_nothing(motions[a], a, used, events)]
                   if bd is not None}
    return sorted(a for a, bd in unexplained.items()
                  if _nearest_mover(motions, infos, a, bd, set(unexplained)) > reach)


def _moved_by_nothing(m: BallMotion, bid: str, used: set, events: List[dict]) -> Optional[Boundary]:
    """The ball's first motion has no cause: it starts from rest where no collision explains
    it (nor an unseen hit), and no collision involves it before that start. Returns that start."""
    first = next((bd for bd in m.boundaries if bd.label == START), None)
    if first is None or (bid, first.tau) in used:
        return None
    if any(e["type"] == "collision" and bid in e["balls"] and e["frame"] <= first.tau + 2.0 for e in events):
        return None
    return first


def _nearest_mover(motions: Dict[str, BallMotion], infos: Dict[str, Any], bid: str, start: Boundary,
                   skip: set) -> float:
    """How near (in sums of the radii) a moving ball came to where ``bid`` started, over the 4
    frames before its start and the one after; balls in ``skip`` do not count; inf if none moved."""
    ts = np.linspace(start.tau - 4.0, start.tau + 1.0, 21)
    best = np.inf
    for o, mo in motions.items():
        if o == bid or o in skip:
            continue
        t = ts[(ts >= mo.t[0]) & (ts <= mo.t[-1])]
        if not len(t):
            continue
        moving = np.linalg.norm(mo.motion.velocity(t)[:, :2], axis=1) > 0.5
        if not moving.any():
            continue
        d = np.linalg.norm(mo.motion.position(t[moving])[:, :2] - start.position, axis=1)
        best = min(best, float(d.min()) / (infos[o].radius_mm + infos[bid].radius_mm))
    return best
