"""Tracks whose motion nothing explains (for ``molt_core.insights.events``).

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
keeps its events; so does one that moved as a ball does (``_rolled_to_rest``): for at least
ROLL_MIN_S, never faster than at the start of each stretch (friction only slows it; a hit is
a jump between stretches), to rest on the cloth for at least REST_MIN_S to the end of the shot.
The real clips' hands and sleeves leave the table moving.
"""
from typing import Any, Dict, List, Optional

import numpy as np

from molt_core.insights.ball_motion import START, STOP, BallMotion, Boundary
from molt_core.insights.smooth import MOVING, STILL

__all__ = ["unexplained_movers"]

ROLL_MIN_S = 0.5
REST_MIN_S = 0.25
SPEED_UP_TOL = 1.1   # a stretch's fitted speed may end this much above its start (noise)


def unexplained_movers(motions: Dict[str, BallMotion], infos: Dict[str, Any], cue: Optional[str], used: set,
                       events: List[dict], reach: float, fps: float = 20.0) -> List[str]:
    """Ids (sorted) of the tracks, not the cue ball, whose first start has no cause (not in
    ``used``, the starts the events explained; no collision of theirs before it), no moving
    ball within ``reach`` sums of the radii of where they started, and no ball set off at about
    the same time that was heading for them fast enough to get there (``_set_off_towards``: a
    striker the tracker lost in its first frames). Such tracks do not count as movers for the
    others until they are found explained themselves (a chain of hits is followed, one link at
    a time), nor those that rolled to rest like a ball (``_rolled_to_rest``). infos: per id,
    ``molt_core.insights.events.BallInfo`` (``radius_mm``, ``gone_frame``). fps: frames per second."""
    pending = {a: bd for a in motions if a != cue for bd in [_moved_by_nothing(motions[a], a, used, events)]
               if bd is not None and not _rolled_to_rest(motions[a], infos[a], bd, fps)}
    while True:
        skip = set(pending)
        cleared = [a for a, bd in pending.items()
                   if _nearest_mover(motions, infos, a, bd, skip) <= reach or _set_off_towards(motions, infos, a, bd, skip)]
        if not cleared:
            return sorted(pending)
        for a in cleared:
            del pending[a]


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


# A ball set going by a striker the tracker lost: the striker's start is seen within these many
# frames of the ball's own (either side), heading for it (cosine of its first velocity with the
# direction of the ball at least SET_OFF_COS), at a speed that covers the gap in that time.
SET_OFF_FRAMES = 2.0
SET_OFF_COS = 0.8
SET_OFF_LOOK_FRAMES = 4.0


def _set_off_towards(motions: Dict[str, BallMotion], infos: Dict[str, Any], bid: str, start: Boundary,
                     skip: set) -> bool:
    """Another ball (not in ``skip``) left rest within SET_OFF_FRAMES of ``bid``'s start, heading
    for where ``bid`` stood, and was fast enough (its top speed over its first SET_OFF_LOOK_FRAMES
    frames of motion) to cover the gap between them, less the sum of the radii, by
    ``bid``'s start plus SET_OFF_FRAMES. A hand lifted off the cloth as the cue ball leaves is
    behind the cue ball, which heads away from it."""
    for o, mo in motions.items():
        if o == bid or o in skip:
            continue
        for bd in mo.boundaries:
            if bd.label != START or abs(bd.tau - start.tau) > SET_OFF_FRAMES:
                continue
            gap = start.position - bd.position
            dist = float(np.linalg.norm(gap))
            rsum = infos[o].radius_mm + infos[bid].radius_mm
            v = bd.v_right
            if dist < 1e-6 or float(v @ gap) < SET_OFF_COS * float(np.linalg.norm(v)) * dist:
                continue
            ts = np.linspace(bd.tau, bd.tau + SET_OFF_LOOK_FRAMES, 17)
            ts = ts[ts <= mo.t[-1]]
            top = float(np.max(np.linalg.norm(mo.motion.velocity(ts)[:, :2], axis=1))) if len(ts) else 0.0
            if dist - rsum <= top * max(start.tau + SET_OFF_FRAMES - bd.tau, 0.0):
                return True
    return False


def _rolled_to_rest(m: BallMotion, info: Any, start: Boundary, fps: float) -> bool:
    """From ``start`` on, the track moved for at least ROLL_MIN_S, each moving stretch ending no
    faster than it began (SPEED_UP_TOL), stopped (a stop, not a vanishing) and rests on the cloth
    (never left the table) for at least REST_MIN_S up to its last sample."""
    mot = m.motion
    if getattr(info, "gone_frame", None) is not None or mot.kinds[-1] != STILL or not len(mot.taus):
        return False
    last_stop = m.boundaries[-1] if m.boundaries else None
    if last_stop is None or last_stop.label != STOP or m.t[-1] - last_stop.tau < REST_MIN_S * fps:
        return False
    if last_stop.tau - start.tau < ROLL_MIN_S * fps:
        return False
    lo = np.concatenate([[m.t[0]], mot.taus])
    hi = np.concatenate([mot.taus, [m.t[-1]]])
    for p in np.flatnonzero(mot.kinds == MOVING):
        a, b = max(lo[p], start.tau), hi[p]
        if b <= a:
            continue
        va = float(np.linalg.norm(mot.velocity(np.array([a]), side="right")[0, :2]))
        vb = float(np.linalg.norm(mot.velocity(np.array([b]), side="left")[0, :2]))
        if vb > SPEED_UP_TOL * va + 1e-6:
            return False
    return True
