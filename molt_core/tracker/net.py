"""The safety net under MOLT's local trackers: a global detection finds lost balls again.

The local trackers search about where each ball was and where its motion or a hit could have
sent it; a ball they lose in a break (sent off faster than a search reaches, or hidden by the
arm while it rolled) can stay lost for the rest of the shot. Every few frames while a ball is
lost, the caller runs the detector over the whole table (``molt_core.detect.detect_balls``)
and hands the detections here:

- a detection within EXPLAIN radii of a ball reported seen this frame is that ball;
- a detection whose window hardly differs from the empty table (``cloth_only``: a spot, a
  line of the cloth, the rail's wood) is no ball;
- the others may be a lost ball of their colour (or of a colour they voted for with at least
  half their winning share): lost balls and such detections are matched by colour, one to one,
  nearest to where each ball was last seen first (continuity; ``match_lost``);
- a matched ball is put there, seen, unlocked, moving at its mean velocity since it was last
  seen (``ShippedCore`` then tracks it on);
- a ball potted in the last UNPOT_FRAMES frames and seen again so on two checks in a row near
  each other was not potted (it rattled in the jaws, or came back off the cushion in front of the
  mouth): it is back on the table. A ball of a colour others have too is taken back only when the
  first sighting lies within UNPOT_NEAR radii of where it was last seen (any ball of its colour
  would do as well for the identity; one seen far away may be an arm or a hand).

Private to the tracker: ``MoltTracker.recover`` is the public door.
"""
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
from numba import njit

from molt_core.metrics import linear_assignment
from molt_core.tracker.layout import FOUND_FF
from molt_core.tracker.priors import frame_light
from molt_core.tracker.search import N_SV, foreground_fraction

EXPLAIN = 1.5       # radii: a detection this near a ball reported seen is that ball
NET_MIN_LOST = 2    # frames a ball has been lost before the net may place it (its own search first)
VOTE_SHARE = 0.5    # a detection may be a ball of a colour it voted for with this share of its best
UNPOT_FRAMES = 40   # frames after a pot in which a unique ball seen again is taken off the pocket
UNPOT_REACH = 6.0   # radii: its two sightings (NET_EVERY frames apart) no further apart than this
UNPOT_NEAR = 12.0   # radii: a potted ball of a shared colour first seen again this near its last sighting
_BIG = 1e12

# (colour, x_px, y_px, ((colour, share), ...)) as the caller passes detections
NetDetection = Tuple[str, float, float, Tuple[Tuple[str, float], ...]]


@njit(cache=True, nogil=True)
def _window_ff(frame, memo, params, ball_f, ball_i, xy, half, out):
    """out[k]: the share of the window (half-size half) about xy[k] differing from the empty table."""
    sv = np.zeros(N_SV)
    frame_light(frame, memo, params, ball_f, ball_i, sv)
    for k in range(xy.shape[0]):
        out[k] = foreground_fraction(frame, memo, int(round(xy[k, 0])), int(round(xy[k, 1])), half, sv)


def window_ff(frame: np.ndarray, memo: np.ndarray, params: np.ndarray, ball_f: np.ndarray, ball_i: np.ndarray,
              xy: np.ndarray, half: int) -> np.ndarray:
    """(K,) float64: for each (K, 2) point, the share of its window differing from the empty table
    (the tracker's memo background and light, as its bare-cloth tests measure it)."""
    pts = np.ascontiguousarray(np.asarray(xy, np.float64).reshape(-1, 2))
    out = np.zeros(len(pts))
    if len(pts):
        _window_ff(frame, memo, params, ball_f, ball_i, pts, max(int(half), 1), out)
    return out


def colour_ok(det: NetDetection, colour: str) -> bool:
    """Whether a detection may be a ball of ``colour``: its colour, or one it voted for with at
    least VOTE_SHARE of its winning share."""
    if det[0] == colour:
        return True
    votes = det[3]
    top = max([v for _, v in votes], default=0.0)
    return any(c == colour and v >= VOTE_SHARE * top and v > 0.0 for c, v in votes)


def match_lost(colours: Sequence[str], last_xy: np.ndarray, lost: np.ndarray, seen_xy: np.ndarray,
               seen: np.ndarray, radii: np.ndarray, dets: Sequence[NetDetection],
               usable: np.ndarray, anywhere: Optional[np.ndarray] = None,
               on_table: Optional[np.ndarray] = None) -> List[Tuple[int, int]]:
    """(ball index, detection index) pairs: lost balls put on unexplained detections.

    colours (B,): each ball's colour; last_xy (B, 2): where each was last seen; lost (B,) bool:
    lost (and allowed to be placed); seen_xy (B, 2) and seen (B,) bool: this frame's reported
    positions of the balls (seen or not); radii (B,) px; dets: the detections; usable (D,) bool: not a
    cloth marking; anywhere (B,) bool or None: balls that may be placed near their last sighting
    too (a ball taken for potted there). Each detection within EXPLAIN radii of a seen ball is explained; the rest are
    matched to the lost balls whose colour they may be and whose last sighting is over EXPLAIN
    radii away and that no other ball on the table (on_table (B,) bool; None: the seen and the
    lost) is reported within EXPLAIN radii of, seen or not (a red unseen for a frame beside its
    place is still that red: blackball hard session02, a lost red put on one ended a shot 20
    frames early), minimising the summed distance from the last sightings (a minimum-cost
    assignment over all colours at once)."""
    nb, nd = len(colours), len(dets)
    if nb == 0 or nd == 0 or not np.any(lost):
        return []
    dxy = np.array([(d[1], d[2]) for d in dets], np.float64).reshape(-1, 2)
    free = np.asarray(usable, bool).copy()
    for b in np.flatnonzero(seen):
        near = np.hypot(dxy[:, 0] - seen_xy[b, 0], dxy[:, 1] - seen_xy[b, 1]) <= EXPLAIN * radii[b]
        free &= ~near
    balls = np.flatnonzero(lost)
    cand = np.flatnonzero(free)
    if len(cand) == 0:
        return []
    on = np.asarray(on_table, bool) if on_table is not None else np.asarray(seen, bool) | np.asarray(lost, bool)
    near_other = np.zeros((nb, nd), bool)   # detection k lies on ball o's reported place (seen or not)
    for o in np.flatnonzero(on):
        near_other[o] = np.hypot(dxy[:, 0] - seen_xy[o, 0], dxy[:, 1] - seen_xy[o, 1]) <= EXPLAIN * radii[o]
    cost = np.full((len(balls), len(cand)), _BIG)
    for i, b in enumerate(balls):
        for j, k in enumerate(cand):
            if np.any(np.delete(near_other[:, k], b)):
                continue   # another ball is reported there (unseen this frame): not this one's
            # a detection where the ball was last seen is that ball resting there: nothing to place
            far = np.hypot(dxy[k, 0] - last_xy[b, 0], dxy[k, 1] - last_xy[b, 1]) > EXPLAIN * radii[b]
            if colour_ok(dets[k], colours[b]) and (far or (anywhere is not None and anywhere[b])):
                cost[i, j] = float(np.hypot(dxy[k, 0] - last_xy[b, 0], dxy[k, 1] - last_xy[b, 1]))
    if not np.any(cost < _BIG):
        return []
    rows, cols = linear_assignment(cost)
    return [(int(balls[r]), int(cand[c])) for r, c in zip(rows, cols) if cost[r, c] < _BIG]


def potted_unique(core) -> np.ndarray:
    """(B,) bool: balls potted within the last UNPOT_FRAMES recorded frames whose colour no other
    ball of the set has (a white, a colour): such a ball seen again on the table was not potted
    (it rattled in the jaws and came back out); one of many reds cannot be told from the others."""
    from molt_core.tracker import layout as ml
    bi = core.ball_i
    pot = (bi[:, ml.I_STATE] == ml.POTTED) | (bi[:, ml.I_STATE] == ml.SINKING)
    if not pot.any() or not core._outs:
        return np.zeros(len(bi), bool)
    recent = np.stack(core._outs[-UNPOT_FRAMES:], axis=0)[:, :, 3] < 0.5     # on the table then
    unique = np.array([core.colours.count(c) == 1 for c in core.colours])
    return pot & unique & recent.any(axis=0)


def potted_recent(core) -> np.ndarray:
    """(B,) bool: balls potted within the last UNPOT_FRAMES recorded frames, whatever their colour
    (``recover`` asks more of one whose colour others share: see the module docstring)."""
    from molt_core.tracker import layout as ml
    bi = core.ball_i
    pot = (bi[:, ml.I_STATE] == ml.POTTED) | (bi[:, ml.I_STATE] == ml.SINKING)
    if not pot.any() or not core._outs:
        return np.zeros(len(bi), bool)
    recent = np.stack(core._outs[-UNPOT_FRAMES:], axis=0)[:, :, 3] < 0.5     # on the table then
    return pot & recent.any(axis=0)


def lost_balls(core) -> np.ndarray:
    """(B,) bool: the shipped core's balls the net may place: on the table, unseen this frame for
    at least NET_MIN_LOST frames, not in a pocket's mouth (a pot is decided from the path), not
    held at a lock (a still ball unseen where it rests, a green on green baize, is not lost: the
    lock is a better centre than a detection, measured on realistic snooker seed 0, where placing
    the held green on detections moved its mean error from 1.67 to 3.24 px)."""
    from molt_core.tracker import layout as ml
    bi, o = core.ball_i, core.out
    return ((bi[:, ml.I_STATE] == ml.ON_TABLE) & (o[:, ml.O_UNCERTAIN] > 0.5) & (bi[:, ml.I_LOST] >= NET_MIN_LOST)
            & (bi[:, ml.I_INPOCKET] == 0) & (bi[:, ml.I_LOCKED] == 0))


def take_back(pairs: List[Tuple[int, int]], back: np.ndarray, unique: np.ndarray, dxy: np.ndarray,
              last_xy: np.ndarray, radii: np.ndarray, pending: Dict[int, Tuple[float, float]]
              ) -> Tuple[List[Tuple[int, int]], Dict[int, Tuple[float, float]]]:
    """(pairs kept, sightings pending): of the (ball, detection) pairs ``match_lost`` made, those
    of potted balls (back (B,) bool) are kept only when seen again so on two checks in a row, the
    second within UNPOT_REACH radii of the first (``pending``, {ball: (x, y)} from the check
    before); a potted ball whose colour others share (unique (B,) bool false) starts pending only
    when the first sighting lies within UNPOT_NEAR radii of where it was last seen (last_xy (B, 2)).
    dxy (D, 2): the detections' centres; radii (B,) px."""
    new = {b: (float(dxy[k, 0]), float(dxy[k, 1])) for b, k in pairs if back[b] and (
        unique[b] or b in pending
        or np.hypot(dxy[k, 0] - last_xy[b, 0], dxy[k, 1] - last_xy[b, 1]) <= UNPOT_NEAR * radii[b])}
    kept = [(b, k) for b, k in pairs if not back[b] or (b in pending and np.hypot(
        dxy[k, 0] - pending[b][0], dxy[k, 1] - pending[b][1]) <= UNPOT_REACH * radii[b])]
    return kept, new


def recover(core, frame: np.ndarray, dets: Sequence[NetDetection]) -> List[Tuple[str, float, float]]:
    """Place the shipped core's lost balls on the detections of this frame (the frame the core
    has just stepped and recorded) that they match (``match_lost``); the recorded row of this
    frame is corrected to the sighting. Returns (ball id, x_px, y_px) of every ball placed."""
    from molt_core.tracker import layout as ml
    lost = lost_balls(core)
    back = potted_recent(core)
    unique = potted_unique(core)
    if not (lost.any() or back.any()) or not dets:
        return []
    f, bi, o = core.ball_f, core.ball_i, core.out
    dxy = np.array([(d[1], d[2]) for d in dets], np.float64).reshape(-1, 2)
    half = int(max(1, np.min(bi[:, ml.I_HALF])))
    usable = window_ff(frame, core.memo, core.cfg, f, bi, dxy, half) >= FOUND_FF
    on = bi[:, ml.I_STATE] == ml.ON_TABLE
    seen = on & (o[:, ml.O_UNCERTAIN] < 0.5)
    pairs = match_lost(core.colours, f[:, [ml.F_SX, ml.F_SY]], lost | back, o[:, [ml.O_X, ml.O_Y]], seen,
                       f[:, ml.F_R], dets, usable, back, on & ~back)
    pairs, core.net_pending = take_back(pairs, back, unique, dxy, f[:, [ml.F_SX, ml.F_SY]], f[:, ml.F_R],
                                        getattr(core, "net_pending", {}))
    placed = []
    for b, k in pairs:
        x, y = float(dxy[k, 0]), float(dxy[k, 1])
        # its mean velocity since it was last seen: a ball found again while it rolls is followed
        # on (placed at rest, the narrow search lost it again at once, and a shot whose last
        # roller is unseen ends early: blackball hard session02's third shot 20 frames early)
        n = max(int(bi[b, ml.I_LOST]), 1)
        v = (0.0, 0.0) if back[b] else ((x - f[b, ml.F_SX]) / n, (y - f[b, ml.F_SY]) / n)
        if back[b]:
            unpot(f[b], bi[b])
            o[b, ml.O_POTTED] = o[b, ml.O_Z] = o[b, ml.O_INPOCKET] = 0.0
            if core._outs:
                core._outs[-1][b, 2:4] = 0.0
                core._outs[-1][b, 5] = 0.0
        place(f[b], bi[b], x, y, v)
        o[b, ml.O_X], o[b, ml.O_Y] = x, y
        o[b, ml.O_UNCERTAIN] = 0.0
        o[b, ml.O_FOUND] = 1.0
        if core._outs:
            core._outs[-1][b, 0:2] = (x, y)
            core._outs[-1][b, 4] = 0.0
        placed.append((core.ids[b], x, y))
    return placed


def unpot(f: np.ndarray, bi: np.ndarray) -> None:
    """In place: a ball taken for potted is on the table again (``place`` puts it somewhere)."""
    from molt_core.tracker import layout as ml
    bi[ml.I_STATE] = ml.ON_TABLE
    bi[ml.I_POCKET] = -1
    bi[ml.I_INPOCKET] = 0
    f[ml.F_Z] = 0.0


def place(f: np.ndarray, bi: np.ndarray, x: float, y: float, v: Tuple[float, float] = (0.0, 0.0)) -> None:
    """In place: one ball's state (a ball_f and a ball_i row) found afresh at (x, y) px: seen
    there, moving at v (px/frame) for its motion prior, not locked (it locks again if it stays),
    nothing struck it lately."""
    from molt_core.tracker import layout as ml
    for a, b in ((ml.F_X, ml.F_Y), (ml.F_SX, ml.F_SY), (ml.F_OX, ml.F_OY), (ml.F_MX, ml.F_MY), (ml.F_LX, ml.F_LY)):
        f[a], f[b] = x, y
    for j in range(3):
        f[ml.F_B + 2 * j], f[ml.F_B + 2 * j + 1] = x, y
    f[ml.F_VX], f[ml.F_VY] = float(v[0]), float(v[1])
    f[ml.F_LN] = 0.0
    bi[ml.I_LOST] = 0
    bi[ml.I_SEEN] = 1
    bi[ml.I_LOCKED] = 0
    bi[ml.I_STRUCK] = 0
    bi[ml.I_BARE] = 0
