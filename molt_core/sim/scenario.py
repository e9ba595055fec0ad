"""Ball layouts and cue strikes for each modality, seeded and legal-looking.

A layout is an (n, 2) float64 array of ball centres in table mm, in the order of
``modality.balls``, plus an (n,) bool ``on_table`` mask. Racks follow the games' set-ups on
the preset table (snooker spots and reds triangle, a blackball rack of 7 red, 7 yellow and the
black, carom's three spots), each ball nudged by a seeded fraction of a millimetre; mid-game
layouts spread the balls that are still in play over the table.
"""
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

from molt_core.table import CUE_BALL_ID, Modality

SNOOKER_COLOUR_ORDER = ("yellow", "green", "brown", "blue", "pink", "black")


@dataclass(frozen=True)
class Strike:
    """The cue's hit on the cue ball.

    ball: index of the struck ball. direction: unit (2,) vector in table mm. speed_mm_s: cue
    ball speed just after the hit. roll: rolling velocity / speed (0 stun, > 0 top spin,
    < 0 screw). target: index of the aimed-at object ball or -1; pocket: the intended pocket
    index or -1.
    """

    ball: int
    direction: Tuple[float, float]
    speed_mm_s: float
    roll: float
    target: int
    pocket: int

    def velocities(self, n: int) -> Tuple[np.ndarray, np.ndarray]:
        """(n, 2) centre velocities and (n, 2) rolling velocities right after the strike."""
        vel = np.zeros((n, 2))
        roll = np.zeros((n, 2))
        d = np.asarray(self.direction, dtype=np.float64)
        vel[self.ball] = d * self.speed_mm_s
        roll[self.ball] = d * self.speed_mm_s * self.roll
        return vel, roll


def _index(modality: Modality) -> dict:
    return {b.id: i for i, b in enumerate(modality.balls)}


def _radius(modality: Modality) -> np.ndarray:
    return np.array([b.radius_mm for b in modality.balls], dtype=np.float64)


def _triangle(apex: Tuple[float, float], r: float, rows: int, gap_mm: float) -> List[Tuple[float, float]]:
    """Centres of a touching triangle (row k has k + 1 balls) growing along +x from apex."""
    d = 2.0 * r + gap_mm
    out = []
    for k in range(rows):
        for j in range(k + 1):
            out.append((apex[0] + k * d * np.sqrt(3.0) / 2.0, apex[1] + (j - k / 2.0) * d))
    return out


def _relax(pos: np.ndarray, on: np.ndarray, rad: np.ndarray, min_gap_mm: float, length: float, width: float) -> np.ndarray:
    """Push overlapping balls apart (and inside the cushions) until every gap >= min_gap_mm."""
    p = pos.copy()
    idx = np.flatnonzero(on)
    for _ in range(200):
        moved = False
        for a in range(len(idx)):
            i = idx[a]
            for b in range(a + 1, len(idx)):
                j = idx[b]
                d = p[j] - p[i]
                dist = float(np.hypot(d[0], d[1]))
                need = rad[i] + rad[j] + min_gap_mm
                if dist < need - 1e-9:
                    n = d / dist if dist > 1e-9 else np.array([1.0, 0.0])
                    push = 0.5 * (need - dist) + 1e-6
                    p[i] -= n * push
                    p[j] += n * push
                    moved = True
        for i in idx:
            p[i, 0] = min(max(p[i, 0], rad[i] + 0.5), length - rad[i] - 0.5)
            p[i, 1] = min(max(p[i, 1], rad[i] + 0.5), width - rad[i] - 0.5)
        if not moved:
            break
    return p


def snooker_spots(length_mm: float, width_mm: float) -> dict:
    """Snooker spot positions scaled to the table (baulk at the x = 0 end): name -> (x, y) mm,
    plus ``baulk_x`` and ``d_radius`` (the D's radius)."""
    bx = 0.2065 * length_mm
    rd = 0.164 * width_mm
    cy = width_mm / 2.0
    return {"yellow": (bx, cy + rd), "green": (bx, cy - rd), "brown": (bx, cy), "blue": (length_mm / 2.0, cy),
            "pink": (0.75 * length_mm, cy), "black": (0.909 * length_mm, cy), "baulk_x": bx, "d_radius": rd}


def _free_spot(rng: np.random.Generator, pos: np.ndarray, on: np.ndarray, rad: np.ndarray, r: float, box, pockets, tries: int = 400):
    """A uniformly drawn centre in box (x0, y0, x1, y1) clear of placed balls and pocket mouths."""
    x0, y0, x1, y1 = box
    for _ in range(tries):
        p = np.array([rng.uniform(x0, x1), rng.uniform(y0, y1)])
        if on.any():
            d = np.hypot(*(pos[on] - p).T)
            if np.any(d < rad[on] + r + 4.0):
                continue
        if any(np.hypot(p[0] - pc[0], p[1] - pc[1]) < pr + r + 15.0 for pc, pr in pockets):
            continue
        return p
    raise RuntimeError("scenario: could not place a ball (table too crowded)")


def rack_layout(modality: Modality, rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
    """The game's opening layout, seeded perturbation. Returns (n, 2) centres, (n,) on_table."""
    t = modality.table
    L, W = t.length_mm, t.width_mm
    idx = _index(modality)
    rad = _radius(modality)
    n = len(modality.balls)
    pos = np.zeros((n, 2))
    on = np.ones(n, dtype=bool)
    r = float(rad.max())
    if modality.name == "snooker":
        sp = snooker_spots(L, W)
        for c in SNOOKER_COLOUR_ORDER:
            if c in idx:
                pos[idx[c]] = sp[c]
        apex = (sp["pink"][0] + 2.0 * r + rng.uniform(1.0, 4.0), W / 2.0)
        tri = _triangle(apex, r, 5, 0.3)
        reds = [b.id for b in modality.balls if b.colour == "red"]
        for k, rid in enumerate(reds):
            pos[idx[rid]] = tri[k % len(tri)]
        ang = rng.uniform(np.pi / 2, 3 * np.pi / 2)
        rr = sp["d_radius"] * np.sqrt(rng.uniform(0.05, 0.9))
        pos[idx[CUE_BALL_ID]] = (sp["baulk_x"] + rr * np.cos(ang), W / 2.0 + rr * np.sin(ang))
    elif modality.name == "blackball":
        tri = _triangle((0.75 * L, W / 2.0), r, 5, 0.3)
        others = [b.id for b in modality.balls if b.id not in (CUE_BALL_ID, "black")]
        order = list(rng.permutation(len(others)))
        slots = [k for k in range(15) if k != 4]  # slot 4 is the middle of the third row
        pos[idx["black"]] = tri[4]
        for s, o in zip(slots, order):
            pos[idx[others[o]]] = tri[s]
        pos[idx[CUE_BALL_ID]] = (rng.uniform(0.08, 0.19) * L, W / 2.0 + rng.uniform(-0.3, 0.3) * W)
    else:
        spots = {"red": (0.75 * L, W / 2.0), "yellow": (0.25 * L, W / 2.0), "white": (0.25 * L, W / 2.0 + rng.choice([-1.0, 1.0]) * 150.0)}
        for b in modality.balls:
            pos[idx[b.id]] = spots.get(b.colour, (rng.uniform(0.2, 0.8) * L, rng.uniform(0.2, 0.8) * W))
    pos += rng.normal(0.0, 0.4, size=pos.shape)
    return _relax(pos, on, rad, 0.1, L, W), on


def midgame_layout(modality: Modality, rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
    """A layout from the middle of a frame: some balls already potted, the rest spread out."""
    t = modality.table
    L, W = t.length_mm, t.width_mm
    rad = _radius(modality)
    n = len(modality.balls)
    pos = np.zeros((n, 2))
    on = np.zeros(n, dtype=bool)
    pockets = [(p.centre_mm, p.radius_mm) for p in t.pockets()]
    ids = [b.id for b in modality.balls]
    keep = np.ones(n, dtype=bool)
    if modality.name == "snooker":
        reds = [i for i, b in enumerate(modality.balls) if b.colour == "red"]
        n_red = int(rng.integers(0, len(reds) + 1))
        for i in reds[n_red:]:
            keep[i] = False
    elif modality.name == "blackball":
        for colour in ("red", "yellow"):
            group = [i for i, b in enumerate(modality.balls) if b.colour == colour]
            k = int(rng.integers(1, len(group) + 1))
            for i in group[k:]:
                keep[i] = False
    sp = snooker_spots(L, W) if modality.name == "snooker" else {}
    order = np.argsort([0 if ids[i] in sp else 1 for i in range(n)], kind="stable")
    for i in order:
        if not keep[i]:
            continue
        r = rad[i]
        if ids[i] in sp and rng.uniform() < 0.7:
            p = np.asarray(sp[ids[i]], dtype=np.float64) + rng.normal(0.0, 0.3, 2)
            if on.any() and np.any(np.hypot(*(pos[on] - p).T) < rad[on] + r + 2.0):
                p = _free_spot(rng, pos, on, rad, r, (r + 5, r + 5, L - r - 5, W - r - 5), pockets)
        else:
            p = _free_spot(rng, pos, on, rad, r, (r + 5, r + 5, L - r - 5, W - r - 5), pockets)
        pos[i] = p
        on[i] = True
    return pos, on


def _clear(a: np.ndarray, b: np.ndarray, pos: np.ndarray, on: np.ndarray, skip, width: float) -> bool:
    """True when no on-table ball (except ``skip``) comes within ``width`` of segment a-b."""
    ab = b - a
    ln2 = float(ab @ ab)
    for k in np.flatnonzero(on):
        if k in skip:
            continue
        s = 0.0 if ln2 == 0.0 else float(np.clip((pos[k] - a) @ ab / ln2, 0.0, 1.0))
        if np.hypot(*(a + s * ab - pos[k])) < width:
            return False
    return True


def _legal_targets(modality: Modality, on: np.ndarray, cue: int) -> List[int]:
    ids = [b.id for b in modality.balls]
    cand = [i for i in np.flatnonzero(on) if i != cue]
    if modality.name == "snooker":
        reds = [i for i in cand if modality.balls[i].colour == "red"]
        if reds:
            return reds
        for c in SNOOKER_COLOUR_ORDER:
            if c in ids and on[ids.index(c)]:
                return [ids.index(c)]
    if modality.name == "blackball":
        non_black = [i for i in cand if ids[i] != "black"]
        return non_black or cand
    return cand


def _break_target(modality: Modality, pos: np.ndarray, on: np.ndarray, targets: List[int], cue: int, rad: np.ndarray,
                  rng: np.random.Generator) -> Tuple[int, float]:
    """(object ball, cut fraction) of a break-off. Snooker: thin on an end red of the back row,
    on the cue ball's side; blackball: full on the apex ball; carom: a half-ball hit."""
    w = pos[cue]
    if modality.name == "snooker":
        back_x = max(pos[i, 0] for i in targets)
        row = [i for i in targets if pos[i, 0] > back_x - rad[i]]
        side = 1.0 if w[1] >= modality.table.width_mm / 2.0 else -1.0
        end = max(row, key=lambda i: side * pos[i, 1])
        # the thin contact on the outside of that red: positive cut fraction is to the left of
        # the line of aim, so pick the sign that keeps the cue ball outside the pack
        aim = pos[end] - w
        left = np.array([-aim[1], aim[0]])
        sign = 1.0 if left[1] * side > 0 else -1.0
        return int(end), float(sign * rng.uniform(0.75, 0.9))
    d = [float(np.hypot(*(pos[i] - w))) for i in targets]
    nearest = int(targets[int(np.argmin(d))])
    if modality.name == "blackball":
        return nearest, float(rng.uniform(-0.08, 0.08))
    reds = [i for i in targets if modality.balls[i].colour == "red"]
    first = reds[0] if reds else nearest  # carom's opening is played onto the red
    return int(first), float(rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.6))


def choose_strike(modality: Modality, pos: np.ndarray, on: np.ndarray, rng: np.random.Generator,
                  speed_mps: Tuple[float, float], is_break: bool = False) -> Strike:
    """Aim the cue ball at an object ball (a pot when one is on, else a cut or a break-off).

    speed_mps: (lo, hi) range the speed is drawn from (m/s). Raises ValueError when the cue
    ball is not on the table or no object ball is.
    """
    ids = [b.id for b in modality.balls]
    if CUE_BALL_ID not in ids or not on[ids.index(CUE_BALL_ID)]:
        raise ValueError("choose_strike: the cue ball is not on the table")
    cue = ids.index(CUE_BALL_ID)
    targets = _legal_targets(modality, on, cue)
    if not targets:
        raise ValueError("choose_strike: no object ball on the table")
    rad = _radius(modality)
    w = pos[cue]
    lo, hi = speed_mps
    speed = 1000.0 * (lo + (hi - lo) * rng.uniform() ** 1.3)
    roll = float(rng.uniform(-0.6, 1.0))
    pockets = modality.table.pockets()
    options = []
    for ti in targets:
        o = pos[ti]
        for k, pk in enumerate(pockets):
            pc = np.asarray(pk.centre_mm)
            to_p = pc - o
            dist_p = float(np.hypot(*to_p))
            if dist_p < 1e-6:
                continue
            ghost = o - to_p / dist_p * (rad[ti] + rad[cue])
            aim = ghost - w
            da = float(np.hypot(*aim))
            if da < 2.0 * rad[cue]:
                continue
            cosc = float(aim @ to_p / (da * dist_p))
            if cosc < np.cos(np.deg2rad(65.0)):
                continue
            if not _clear(w, ghost, pos, on, (cue, ti), rad[cue] * 2.0) or not _clear(o, pc, pos, on, (cue, ti), rad[ti] * 2.0):
                continue
            options.append((cosc, ti, k, aim / da))
    if is_break or not options:
        ti = int(targets[int(rng.integers(len(targets)))])
        cut = rng.uniform(-0.6, 0.6)
        if is_break:
            ti, cut = _break_target(modality, pos, on, targets, cue, rad, rng)
            roll = float(rng.uniform(-0.2, 0.3))
        o = pos[ti]
        aim = o - w
        da = float(np.hypot(*aim))
        off = cut * (rad[ti] + rad[cue])
        perp = np.array([-aim[1], aim[0]]) / da
        aim_pt = o + perp * off
        direction = (aim_pt - w) / float(np.hypot(*(aim_pt - w)))
        return Strike(cue, (float(direction[0]), float(direction[1])), speed, roll, ti, -1)
    weights = np.array([c ** 4 for c, _, _, _ in options])
    pick = options[int(rng.choice(len(options), p=weights / weights.sum()))]
    _, ti, k, direction = pick
    err = np.deg2rad(rng.normal(0.0, 0.6))
    c, s = np.cos(err), np.sin(err)
    d = np.array([c * direction[0] - s * direction[1], s * direction[0] + c * direction[1]])
    return Strike(cue, (float(d[0]), float(d[1])), speed, roll, int(ti), int(k))


def initial_layout(modality: Modality, rng: np.random.Generator, kind: Optional[str] = None) -> Tuple[np.ndarray, np.ndarray, str]:
    """A rack or a mid-game layout (kind ``rack``, ``midgame`` or None for a seeded choice)."""
    if kind is None:
        kind = "rack" if rng.uniform() < 0.35 else "midgame"
    if kind == "rack":
        pos, on = rack_layout(modality, rng)
    elif kind == "midgame":
        pos, on = midgame_layout(modality, rng)
    else:
        raise ValueError(f"layout kind {kind!r}; allowed: rack, midgame")
    return pos, on, kind


def respot_cue_ball(modality: Modality, pos: np.ndarray, on: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(2,) a free place for a potted cue ball: in the D (snooker), in baulk (blackball),
    anywhere clear (carom)."""
    t = modality.table
    L, W = t.length_mm, t.width_mm
    rad = _radius(modality)
    r = float(rad.max())
    pockets = [(p.centre_mm, p.radius_mm) for p in t.pockets()]
    if modality.name == "snooker":
        sp = snooker_spots(L, W)
        box = (sp["baulk_x"] - sp["d_radius"], W / 2 - sp["d_radius"], sp["baulk_x"], W / 2 + sp["d_radius"])
    elif modality.name == "blackball":
        box = (r + 5, r + 5, 0.2 * L, W - r - 5)
    else:
        box = (r + 5, r + 5, L - r - 5, W - r - 5)
    return _free_spot(rng, pos, on, rad, r, box, pockets)
