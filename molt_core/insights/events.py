"""What happened in a shot: strike, collisions, cushions, pots and rests from the balls' motions.

Each ball's analysed motion (``molt_core.insights.smooth.BallMotion``) offers boundaries: a start from
rest, a velocity jump, a stop. A boundary becomes an event only when the table explains it:

- collision: another ball's centre passes at about the sum of the radii and that ball has a
  boundary of its own within two frames, and the velocity change pushes the ball away from it;
- cushion: the centre is about one radius from a cushion line with the velocity towards it
  before and away after (or near a pocket mouth, pushed away from a jaw);
- strike: the first start of the shot that no other ball explains (its ball is the cue ball);
- rest: a stop followed by a still piece;
- pot: the ball is reported potted (or vanishes) near a pocket; the time is when its centre
  crosses the pocket's circle on its fitted path, not before its last sample on the cloth
  (inside the cushion lines, outside the pockets' circles: ``pockets.on_cloth``).

Everything is in table millimetres and frames (frame ``i`` centred on ``i / fps``).
"""
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from molt_core.insights.ball_motion import JUMP, KINK, START, STOP, BallMotion, Boundary
from molt_core.insights.bounces import jump_cushions, way_out
from molt_core.insights.cushions import (
    SLOW_TWIN_FRAMES,
    blurred_bounce,
    in_mouth,
    pushed_along,
    sample_bounce,
    slow_cushions,
)
from molt_core.insights.pockets import jaw_points as _jaw_points
from molt_core.insights.pockets import last_inside, sunk_at
from molt_core.insights.smooth import MOVING
from molt_core.insights.unexplained import unexplained_movers

CUSHION_NAMES = ("top", "right", "bottom", "left")
# Outward normals of the cushion lines in table mm (y grows downwards across the table).
_NORMALS = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
# A striker's start may be seen this many frames after the start of the ball it hit (a fast ball
# blurred out of its first frames of motion): an unseen hit still (``_unseen_hits``).
UNSEEN_LATE_FRAMES = 1.5
TYPE_ORDER = {"strike": 0, "collision": 1, "cushion": 2, "pot": 3, "rest": 4}


@dataclass(frozen=True)
class TableFrame:
    """The playing area in mm: size and pockets (P, 3) = centre x, y and radius of the hole.
    pocket_line_mm (P, 2): each pocket's point on the cushion lines (its corner, or the middle
    of its long side), where the jaws are measured from; None: the centres (pockets centred on
    the lines, ``TableSpec``'s default)."""

    length_mm: float
    width_mm: float
    pockets_mm: np.ndarray
    pocket_line_mm: Optional[np.ndarray] = None

    def cushion_gaps(self, p: np.ndarray, r: float) -> np.ndarray:
        """(4,) distances of a centre from the lines it touches a cushion on (top, right, bottom, left)."""
        return np.array([p[1] - r, self.length_mm - r - p[0], self.width_mm - r - p[1], p[0] - r])


@dataclass
class BallInfo:
    """What the events need besides the motion: radius (mm), the last on-table sample and, when
    the ball left the table, the first frame it was seen off it (None when it never left)."""

    radius_mm: float
    last_on_frame: float
    gone_frame: Optional[float]


@dataclass(frozen=True)
class EventParams:
    """Tolerances. contact_tol_ball: |closest approach - (ra + rb)| allowed, as a fraction of
    ra + rb; cushion_tol_ball: distance from a cushion line as a fraction of the radius; both at
    least ``sigmas`` noise sigmas; cushion_far_ball: how far (radii) a clean reversal of the
    motion towards a cushion may be from its line. pair_frames: how close in time two balls'
    boundaries must be. unexplained_reach: a track that starts with nothing to start it makes no
    events only when no moving ball came within this many sums of the radii of where it started
    (over the 4 frames before its start and the one after); nearer, it is a ball whose hit was
    missed, and keeps its events. turn_min_mm_s: the speed towards and then away from a cushion
    line that makes a slow ball's smooth turn there a contact (``molt_core.insights.cushions``)."""

    contact_tol_ball: float = 0.35
    cushion_tol_ball: float = 0.6
    sigmas: float = 4.0
    pair_frames: float = 2.0
    pocket_reach_ball: float = 3.0
    cushion_far_ball: float = 1.5
    unexplained_reach: float = 3.0
    turn_min_mm_s: float = 20.0

    def __post_init__(self) -> None:
        for name, lo, hi in (("contact_tol_ball", 0.01, 2.0), ("cushion_tol_ball", 0.01, 5.0), ("sigmas", 0.0, 50.0),
                             ("cushion_far_ball", 0.0, 10.0), ("unexplained_reach", 0.0, 50.0), ("turn_min_mm_s", 1.0, 1000.0),
                             ("pair_frames", 0.1, 20.0), ("pocket_reach_ball", 0.0, 50.0)):
            value = getattr(self, name)
            if not (lo <= value <= hi):
                raise ValueError(f"EventParams.{name}={value} must be in [{lo}, {hi}]")


def _event(kind: str, tau: float, fps: float, balls: Sequence[str], p: np.ndarray, **extra) -> dict:
    out = {"type": kind, "frame": int(round(tau)), "t_s": round(float(tau) / fps, 4), "balls": [str(b) for b in balls],
           "x_mm": round(float(p[0]), 1), "y_mm": round(float(p[1]), 1)}
    out.update(extra)
    return out


def _on_table(info: BallInfo, tau: float) -> bool:
    return info.gone_frame is None or tau < info.gone_frame


def _piece_position(m: BallMotion, piece: int, ts: np.ndarray) -> np.ndarray:
    """(k, 2) mm: one piece's polynomial at times ts (extrapolated beyond the piece)."""
    c = m.motion.coef[piece, :, :2]
    u = (ts - m.motion.mids[piece])[:, None]
    return c[0] + c[1] * u + c[2] * u * u


def _incoming(m: BallMotion, bd: Boundary, ts: np.ndarray) -> np.ndarray:
    """Where the ball would have been, at times ts, had nothing happened at boundary bd."""
    b = next(i for i, x in enumerate(m.boundaries) if x is bd)
    return _piece_position(m, b, ts)


def _contact_time(ma: BallMotion, ba: Boundary, mb: BallMotion, bb: Boundary, rsum: float, tol: float,
                  span: float, b_fitted: bool = False) -> Optional[float]:
    """First time the two balls' incoming paths come within rsum, if they come within rsum + tol
    around the boundaries, else None. b_fitted: the second ball's fitted path instead of its
    incoming piece (its change of course came first, and the contact is on its way out)."""
    lo, hi = min(ba.tau, bb.tau) - span, max(ba.tau, bb.tau) + 0.5
    ts = np.arange(lo, hi + 1e-9, 0.02)
    pb = mb.motion.position(ts)[:, :2] if b_fitted else _incoming(mb, bb, ts)
    d = np.linalg.norm(_incoming(ma, ba, ts) - pb, axis=1)
    if d[0] < rsum - tol or np.min(d) > rsum + tol:
        return None
    k = np.flatnonzero(d <= rsum)
    j = int(k[0]) if len(k) else int(np.argmin(d))
    # They must be closing in, at a speed a contact would show (two balls drifting side by side
    # after touching are not colliding again).
    closing = (d[max(j - 25, 0)] - d[j]) / max(ts[j] - ts[max(j - 25, 0)], 1e-9)
    if closing < 1.0:
        return None
    return float(ts[j])


def _near_boundary(m: BallMotion, tau: float, frames: float) -> Optional[Boundary]:
    best = None
    for bd in m.boundaries:
        if bd.label in (START, STOP, JUMP) and abs(bd.tau - tau) <= frames:
            if best is None or abs(bd.tau - tau) < abs(best.tau - tau):
                best = bd
    return best


def _pot_of(bid: str, m: BallMotion, info: BallInfo, table: TableFrame, fps: float, prm: EventParams) -> Optional[dict]:
    """The pot event of a ball that left the table (or sank: ``pockets.sunk_at``), or
    None when it vanished away from the pockets."""
    if info.gone_frame is None:
        t_sunk = sunk_at(m, table)
        if t_sunk is None:
            return None
        info = BallInfo(info.radius_mm, t_sunk, t_sunk + 1.0)
    elif len(table.pockets_mm) == 0 or m.motion.kinds[-1] != MOVING:
        # A ball only drops while rolling: one that vanishes from rest was a false detection.
        return None
    t0, t1 = info.last_on_frame, max(info.gone_frame, info.last_on_frame + 1.0)
    # The last sight of its centre on the cloth (inside the cushion lines, outside every pocket's
    # circle): samples over the pocket itself are the ball already dropping (a tracker may hold
    # it there a few frames before it is marked potted).
    t_in = min(t0, last_inside(m, table))
    ts = np.arange(t_in - 1.0, t1 + 1e-9, 0.05)
    p = m.motion.position(np.clip(ts, None, None))[:, :2]
    # The fitted path beyond the last sample is an extrapolation of the last piece.
    c = table.pockets_mm
    d = np.linalg.norm(p[:, None, :] - c[None, :, :2], axis=2) - c[None, :, 2]
    inside = np.argwhere(d <= 0.0)
    if len(inside):
        k, pk = inside[0]
        # Not before that last sight (a lagging path crosses the mouth early).
        tp = max(float(ts[k]), t_in)
        return _event("pot", tp, fps, [bid], m.motion.position(np.array([tp]), side="left")[0, :2], pocket=int(pk))
    last = m.motion.position(np.array([t0]))[0, :2]
    dl = np.linalg.norm(c[:, :2] - last, axis=1) - c[:, 2]
    pk = int(np.argmin(dl))
    if dl[pk] <= prm.pocket_reach_ball * info.radius_mm:
        return _event("pot", 0.5 * (t0 + t1), fps, [bid], last, pocket=pk)
    return None


def _add_collision(out: List[dict], seen: List[Tuple[str, str, float]], pair: Tuple[str, str], tau: float,
                   pos: Dict[str, np.ndarray], speed_in: Dict[str, float], infos: Dict[str, BallInfo],
                   fps: float, window: float, **extra) -> None:
    a, b = pair
    if any({a, b} == {x, y} and abs(tau - t) <= window for x, y, t in seen):
        return
    seen.append((a, b, tau))
    first, second = (a, b) if speed_in[a] >= speed_in[b] else (b, a)
    pa, pb = pos[first], pos[second]
    rf = infos[first].radius_mm
    contact = pa + (pb - pa) * rf / (rf + infos[second].radius_mm)
    out.append(_event("collision", tau, fps, [first, second], contact, **extra))


def _start_partner(motions: Dict[str, BallMotion], infos: Dict[str, BallInfo], bid: str, bd: Boundary,
                   table: TableFrame, prm: EventParams
                   ) -> Optional[Tuple[str, float, np.ndarray, Optional[int], np.ndarray, float]]:
    """The moving ball that set a still ball going: its fitted path reaches the still ball's
    rest position at about the sum of the radii around the start. (id, contact time, its centre,
    the cushion the ball was pushed straight into or None, the velocity it left that cushion
    with (mm/frame) and the latest time the cushion contact can be)."""
    rest = bd.position
    best = None
    out_jump = way_out(motions[bid], bd)
    ts = np.arange(bd.tau - prm.pair_frames - 1.0, bd.tau + 1.0 + 1e-9, 0.02)
    rb = infos[bid].radius_mm
    cushion_tol = max(prm.cushion_tol_ball * rb, prm.sigmas * motions[bid].sigma)
    later = motions[bid].t[motions[bid].t > bd.tau]
    t_seen = float(later[0]) if len(later) else bd.tau
    for a, ma in motions.items():
        if a == bid or not _on_table(infos[a], bd.tau):
            continue
        rsum = infos[a].radius_mm + rb
        tol = max(prm.contact_tol_ball * rsum, prm.sigmas * max(ma.sigma, motions[bid].sigma))
        # Candidate paths of the other ball: as fitted, and, at each change of course it made
        # about then, its incoming piece (the fitted path after the change bends away before
        # reaching the rest position). The contact is best timed where it coincides with a change.
        cands = [(ma.motion.position(ts)[:, :2], None)]
        for turn in ma.boundaries:
            if turn.label in (JUMP, STOP, KINK) and bd.tau - prm.pair_frames - 1.0 <= turn.tau <= bd.tau + 1.0:
                cands.append((_incoming(ma, turn, ts), turn.tau))
        for path, t_turn in cands:
            d = np.linalg.norm(path - rest, axis=1)
            if d[0] <= rsum:
                continue
            inside = np.flatnonzero(d <= rsum + tol)
            if not len(inside):
                continue
            k0 = inside[0]
            cross = np.flatnonzero(d <= rsum)
            k = cross[0] if len(cross) else k0 + int(np.argmin(d[k0:]))
            if t_turn is not None and ts[k] > t_turn + 1.0:
                continue  # an extrapolation well past the change it belongs to
            # The other ball must be coming in: moving at the contact and closing the distance
            # (a still neighbour the ball was resting against did not set it going).
            k1, k2 = max(k - 1, 0), min(k + 1, len(ts) - 1)
            v_in = (path[k2] - path[k1]) / max(ts[k2] - ts[k1], 1e-9)
            j0 = max(k - 50, 0)
            if np.linalg.norm(v_in) < 1.0 or (d[j0] - d[k]) / max(ts[k] - ts[j0], 1e-9) < 1.0:
                continue
            pa = path[k]
            # how far it can have gone from the contact to its first sample in motion
            travel = float(np.linalg.norm(bd.v_right)) * max(t_seen - float(ts[k]), 0.0)
            ok, bounce = pushed_along(bd.v_right, rest - pa, rest, rb, table, cushion_tol, travel)
            v_off, t_off = bd.v_right, max(bd.tau, float(ts[k]))
            if bounce is None and out_jump is not None:
                # the short piece hides the bounce: the way out is the piece after its jump
                far = float(np.linalg.norm(out_jump.v_right)) * max(out_jump.tau - float(ts[k]), 0.0)
                ok2, bounce2 = pushed_along(out_jump.v_right, rest - pa, rest, rb, table, cushion_tol, far)
                if ok2 and bounce2 is not None:
                    ok, bounce, v_off, t_off = True, bounce2, out_jump.v_right, out_jump.tau
            if not ok:
                continue
            score = (abs(float(np.min(d[k0:])) - rsum) if not len(cross) else 0.0) + \
                (abs(ts[k] - t_turn) if t_turn is not None else 0.5)
            if best is None or score < best[0]:
                best = (score, a, float(ts[k]), pa, bounce, v_off, t_off)
    return None if best is None else best[1:]


def _collisions(motions: Dict[str, BallMotion], infos: Dict[str, BallInfo], table: TableFrame, fps: float,
                prm: EventParams, used: set) -> Tuple[List[dict], List[Tuple[str, str, float]]]:
    out: List[dict] = []
    seen: List[Tuple[str, str, float]] = []
    ids = list(motions)
    # A still ball cannot start by itself: a start next to a moving ball's path is a collision.
    for b in ids:
        for bd in motions[b].boundaries:
            if bd.label != START or not _on_table(infos[b], bd.tau):
                continue
            hit = _start_partner(motions, infos, b, bd, table, prm)
            if hit is None:
                continue
            a, tc, pa, bounce, v_off, t_off = hit
            if bounce is not None:
                # Pushed into a cushion and back before a frame showed it: the cushion contact
                # lies between the collision and the start seen, where the push meets the line.
                rb = infos[b].radius_mm
                u = (bd.position - pa) / max(np.linalg.norm(bd.position - pa), 1e-9)
                gap = float(table.cushion_gaps(bd.position, rb)[bounce])
                along = gap / max(float(u @ _NORMALS[bounce]), 0.2)
                speed = max(float(np.linalg.norm(v_off)), 1e-6)
                t_c = min(tc + along / speed, t_off)
                out.append(_event("cushion", t_c, fps, [b], bd.position + u * along, cushion=CUSHION_NAMES[bounce],
                                  **({"inferred": True} if bd.unseen else {})))
            used.add((b, bd.tau))
            other = _near_boundary(motions[a], tc, prm.pair_frames)
            if other is not None and other.label != START:
                used.add((a, other.tau))   # (the hitting ball's own start stays a strike)
            va = float(np.linalg.norm(motions[a].motion.velocity(np.array([tc]), side="left")[0, :2]))
            # a start the samples do not show (ball_motion._unseen_starts): the hit is inferred
            _add_collision(out, seen, (a, b), tc, {a: pa, b: bd.position}, {a: va, b: 0.0}, infos, fps, prm.pair_frames,
                           **({"inferred": True} if bd.unseen else {}))
    # Two moving balls: both change velocity within a couple of frames, their incoming paths meet.
    for a in ids:
        ma, ra = motions[a], infos[a].radius_mm
        for bd in ma.boundaries:
            if bd.label not in (STOP, JUMP) or not _on_table(infos[a], bd.tau):
                continue
            dv = bd.v_right - bd.v_left
            for b in ids:
                if b == a or not _on_table(infos[b], bd.tau):
                    continue
                mb, rb = motions[b], infos[b].radius_mm
                other = _near_boundary(mb, bd.tau, prm.pair_frames)
                if other is None or other.label == START:
                    continue
                tol = max(prm.contact_tol_ball * (ra + rb), prm.sigmas * max(ma.sigma, mb.sigma))
                tau = _contact_time(ma, bd, mb, other, ra + rb, tol, prm.pair_frames)
                fitted = False
                if tau is None and other.tau < bd.tau and not (bd.short or other.short):
                    # b changed course first (off a cushion, say) and met a on its way out: the
                    # contact is on b's path after its change, which a hit barely moved (not
                    # read across short pieces: their paths are too loose to time a contact)
                    tau = _contact_time(ma, bd, mb, other, ra + rb, tol, prm.pair_frames, b_fitted=True)
                    fitted = tau is not None and tau > other.tau
                    if not fitted:
                        tau = None
                if tau is None:
                    continue
                pa = _incoming(ma, bd, np.array([tau]))[0]
                pb = mb.motion.position(np.array([tau]))[0, :2] if fitted else _incoming(mb, other, np.array([tau]))[0]
                rel = pa - pb
                if dv @ rel <= 0.3 * np.linalg.norm(dv) * np.linalg.norm(rel):
                    continue
                used.add((a, bd.tau))
                if not fitted:
                    used.add((b, other.tau))
                vb = other.v_right if fitted else other.v_left
                speed = {a: float(np.linalg.norm(bd.v_left)), b: float(np.linalg.norm(vb))}
                _add_collision(out, seen, (a, b), tau, {a: pa, b: pb}, speed, infos, fps, prm.pair_frames)
    return out, seen


def _unseen_hits(motions: Dict[str, BallMotion], infos: Dict[str, BallInfo], fps: float, prm: EventParams,
                 used: set, events: List[dict]) -> Dict[Tuple[str, float], Tuple[float, float]]:
    """A ball struck so close to another that it hit it before any frame showed it moving: both
    seem to start from rest within a frame or two. Equal masses, no spin at the contact: the
    struck ball leaves along the line of centres, the two velocities after add up to the one the
    striker came in with, which must point from its rest position to the contact (the ghost
    ball). Adds those collisions; returns {(striker, its start tau): (strike time, speed m/s)}."""
    out: Dict[Tuple[str, float], Tuple[float, float]] = {}
    starts = [(bd.tau, a, bd) for a in motions for bd in motions[a].boundaries
              if bd.label == START and (a, bd.tau) not in used]
    for tb, b, bdb in sorted(starts, key=lambda x: x[0]):
        if (b, tb) in used:
            continue
        for ta, a, bda in starts:
            if a == b or (a, ta) in used or (a, ta) in out or not (tb - 2.5 <= ta <= tb + UNSEEN_LATE_FRAMES):
                continue
            rsum = infos[a].radius_mm + infos[b].radius_mm
            vb = bdb.v_right
            if np.linalg.norm(vb) < 1e-6:
                continue
            ghost = bdb.position - rsum * vb / np.linalg.norm(vb)
            run = ghost - bda.position
            # The velocity it came in with: the sum of the two after the contact; or, when the
            # striker's start is seen after the other's (the tracker missed its first frames of
            # motion, the fast ball blurred), what the track shows may be its way in.
            cands = [bda.v_right + vb] + ([bda.v_right] if ta > tb + 0.5 else [])
            v_in = next((v for v in cands if np.linalg.norm(run) <= 4.0 * np.linalg.norm(v)
                         and v @ run >= 0.95 * np.linalg.norm(v) * np.linalg.norm(run)), None)
            if v_in is None or np.linalg.norm(run) < 1e-6:
                continue
            t_strike = tb - float(np.linalg.norm(run) / np.linalg.norm(v_in))
            used.add((b, tb))
            out[(a, ta)] = (t_strike, float(np.linalg.norm(v_in)) * fps / 1000.0)
            contact = ghost + (bdb.position - ghost) * infos[a].radius_mm / rsum
            events.append(_event("collision", tb, fps, [a, b], contact))
            break
    return out


def detect_events(motions: Dict[str, BallMotion], infos: Dict[str, BallInfo], table: TableFrame, fps: float,
                  prm: EventParams = EventParams(), cue_balls: Optional[Sequence[str]] = None
                  ) -> Tuple[List[dict], Optional[str], List[str]]:
    """All events of a shot, in time order, the cue ball's id (None when nothing moved), and the
    ids (sorted) of the tracks whose motion nothing explains (``molt_core.insights.unexplained``):
    they set off with no cause and no moving ball near, and make no events (an arm, a hand or
    the cue taken for a ball does that; so does a tracker glitch on a real ball).

    cue_balls: the balls a player may strike (the white in pocket games; white or yellow in
    carom). The strike is the earliest unexplained start among them; another ball's earlier
    unexplained start (a player's arm brushing it, a tracker glitch) is not taken for it. None:
    any ball.

    motions / infos: per ball id. Collision ``balls`` are [the ball that came in faster, the
    other]; collision x_mm, y_mm is the contact point; other events give the ball's centre.
    A strike the track does not show (the ball already moving at the first sample) is reported
    at that sample with ``"inferred": true``.
    """
    ids = list(motions)
    used: set = set()
    events, _ = _collisions(motions, infos, table, fps, prm, used)
    unseen = _unseen_hits(motions, infos, fps, prm, used, events)
    # The strike: the earliest start nobody explains; its ball is the cue ball.
    cue = None
    allowed = set(ids) if not cue_balls or not (set(cue_balls) & set(ids)) else set(cue_balls)
    starts = sorted((bd.tau, a) for a in ids for bd in motions[a].boundaries if bd.label == START and a in allowed)
    movers = sorted((motions[a].t[0], a) for a in ids if motions[a].motion.kinds[0] == MOVING and a in allowed)
    free = [(tau, a) for tau, a in starts if (a, tau) not in used]
    if movers and (not starts or movers[0][0] <= starts[0][0]):
        t0, cue = movers[0]
        p0 = motions[cue].motion.position(np.array([t0]))[0, :2]
        events.append(_event("strike", t0, fps, [cue], p0, inferred=True))
    elif free:
        tau, cue = free[0]
        bd = next(x for x in motions[cue].boundaries if x.tau == tau)
        used.add((cue, tau))
        if (cue, tau) in unseen:
            t_hit, speed = unseen[(cue, tau)]
            events.append(_event("strike", t_hit, fps, [cue], bd.position, speed_m_s=round(speed, 3)))
        else:
            events.append(_event("strike", tau, fps, [cue], bd.position))
    jaws = _jaw_points(table) if len(table.pockets_mm) else np.zeros((0, 3))
    unexplained = unexplained_movers(motions, infos, cue, used, events, prm.unexplained_reach, fps)
    for a in ids:
        m, info = motions[a], infos[a]
        if a in unexplained:
            continue
        cushions: List[Tuple[float, int, bool, np.ndarray]] = []
        sunk = sunk_at(m, table) if info.gone_frame is None else None
        for bd in m.boundaries:
            if not _on_table(info, bd.tau):
                continue
            if bd.label == JUMP:
                found = jump_cushions(bd, info.radius_mm, m.sigma, table, jaws, prm)
                for k, line in found:
                    # When the same velocity change also explained a collision, a cushion as well
                    # only when the ball clearly came in towards the cushion line and left it.
                    if (a, bd.tau) in used and not (line and bd.v_left @ _NORMALS[k] > 0.3 * np.linalg.norm(bd.v_left)):
                        continue
                    cushions.append((bd.tau, k, line, bd.position))
                if not found and (a, bd.tau) not in used and not any(
                        e["type"] == "collision" and a in e["balls"] and abs(e["t_s"] * fps - bd.tau) <= prm.pair_frames
                        for e in events):
                    # (a jump at a collision is that collision's, however its paths meet)
                    tol = max(prm.cushion_tol_ball * info.radius_mm, prm.sigmas * m.sigma)
                    b_ix = next(i for i, x in enumerate(m.boundaries) if x is bd)
                    for tau, k, p in blurred_bounce(m, b_ix, info.radius_mm, table.length_mm, table.width_mm, tol):
                        if not in_mouth(p, info.radius_mm, table):
                            cushions.append((tau, k, True, p))
                            found = [(k, True)]
                if not found and bd.short:
                    # a jump placed by short pieces may sit off the contact: the samples show it
                    tol = max(prm.cushion_tol_ball * info.radius_mm, prm.sigmas * m.sigma)
                    hit = sample_bounce(m, bd.tau, info.radius_mm, table.length_mm, table.width_mm, tol,
                                        prm.turn_min_mm_s / fps, fps)
                    if hit is not None and not in_mouth(hit[2], info.radius_mm, table):
                        cushions.append((hit[0], hit[1], True, hit[2]))
            elif bd.label == STOP:
                if sunk is not None and bd.tau > sunk:
                    continue  # it stopped in the pocket, not on the cloth
                rest = m.motion.position(np.array([bd.tau]), side="right")[0, :2]
                events.append(_event("rest", bd.tau, fps, [a], rest))
        # Slow balls' contacts, which no velocity jump shows (after the jump readings: a contact
        # both see is the jump's).
        tol = max(prm.cushion_tol_ball * info.radius_mm, prm.sigmas * m.sigma)
        jumped = [(c[0], c[1]) for c in cushions]
        for tau, k, p in slow_cushions(m, info.radius_mm, table.length_mm, table.width_mm, tol, prm.turn_min_mm_s / fps):
            # the fitted turn a jump reading's bounce leaves behind is that bounce
            if any(q == k and abs(tau - t) <= SLOW_TWIN_FRAMES for t, q in jumped):
                continue
            if _on_table(info, tau) and (sunk is None or tau < sunk) and not in_mouth(p, info.radius_mm, table):
                cushions.append((tau, k, True, p))
        # One cushion cannot be hit twice within a couple of frames: a corner the fit cut in two
        # (or a jaw next to the line) is one contact; the line reading wins over the jaw one.
        keep: List[Tuple[float, int, bool, np.ndarray]] = []
        for c in cushions:
            twin = next((i for i, q in enumerate(keep) if q[1] == c[1] and abs(c[0] - q[0]) <= prm.pair_frames), None)
            if twin is None:
                keep.append(c)
            elif c[2] and not keep[twin][2]:
                keep[twin] = c
        # A push into a cushion the collisions inferred (``_start_partner``) that the ball's own
        # jump also shows is that jump's reading.
        events[:] = [e for e in events if not (e["type"] == "cushion" and e["balls"] == [a] and any(
            CUSHION_NAMES[k] == e["cushion"] and abs(e["t_s"] * fps - tau) <= prm.pair_frames for tau, k, _, _ in keep))]
        for tau, k, _, p in sorted(keep, key=lambda c: c[0]):
            events.append(_event("cushion", tau, fps, [a], p, cushion=CUSHION_NAMES[k]))
        pot = _pot_of(a, m, info, table, fps, prm)
        if pot is not None:
            events.append(pot)
    events.sort(key=lambda e: (e["t_s"], TYPE_ORDER[e["type"]]))
    return events, cue, unexplained
