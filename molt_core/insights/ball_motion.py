"""One ball's motion: a chain of still and moving pieces, its boundaries and their times.

``analyse_motion`` turns a ball's on-table samples into a fitted ``molt_core.insights.smooth``
chain: an optimal partition into quadratic segments, still/moving classification (with the
physics a ball obeys: it does not start by itself, it only slows down after a start, it cannot
go through a cushion line), boundaries placed in continuous time and labelled (start, stop,
velocity jump, kink), short pieces and spurious kinks removed, stops timed on the whole creep to
rest, and one robust constrained fit. Times in frames, positions in mm (the first two columns;
further columns, e.g. source px, follow the same pieces), velocities per frame.
"""
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np

from molt_core.insights.segments import (
    Chain,
    classify_segments,
    median5,
    merge_stills,
    suppress_small_motion,
)
from molt_core.insights.smooth import (
    C0,
    C1,
    FREE,
    MOVING,
    STILL,
    BoundaryFit,
    PiecewiseMotion,
    SmoothParams,
    accel_ridge,
    fit_piecewise,
    local_sigma,
    partition,
    profile_time,
    robust_weights,
    weighted_rss,
)
from molt_core.insights.smooth_memo import FitMemo as _Memo

# Boundary labels (what the two sides are, before any cross-ball interpretation).
START = "start"    # still -> moving
STOP = "stop"      # moving -> still
JUMP = "jump"      # moving -> moving with a velocity discontinuity
KINK = "kink"      # moving -> moving, velocity continuous (slide -> roll)
SHIFT = "shift"    # still -> still at another place (a tracker jump)
UNSEEN_SIGMAS = 6.0       # a start whose join drags its rest this far off its samples is unseen
UNSEEN_BALL = 0.25
UNSEEN_GAP_FRAMES = 1.5


@dataclass
class Boundary:
    """A boundary of a ball's motion: label (START/STOP/JUMP/KINK/SHIFT), time in frames,
    velocities either side (mm/frame, (2,)), significance of the velocity jump, position (mm)."""

    label: str
    tau: float
    v_left: np.ndarray
    v_right: np.ndarray
    chi2: float
    position: np.ndarray
    smooth: bool = False     # a stop where the ball rolls to rest (velocity continuous, C1)
    short: bool = False      # next to a piece of one or two samples: placed by the whole fit
    bounce: bool = False     # a weak jump kept because it reverses the motion at a cushion line
    unseen: bool = False     # a start the samples do not show (in a gap): no continuity across it


@dataclass
class BallMotion:
    """One ball's analysed motion: the fitted chain (all columns given: mm first, then px),
    its boundaries in order, the noise sigma (mm), the final robust weights (n,) and the
    samples' table mm (n, 2)."""

    t: np.ndarray
    motion: PiecewiseMotion
    boundaries: List[Boundary] = field(default_factory=list)
    sigma: float = 0.0
    weights: Optional[np.ndarray] = None
    y: Optional[np.ndarray] = None

    @property
    def moved(self) -> bool:
        return bool(np.any(self.motion.kinds == MOVING))


def _is_jump(v_left: np.ndarray, v_right: np.ndarray, chi2: float, fps: float, params: SmoothParams) -> bool:
    """A velocity change big and significant enough to be a contact. A ball only speeds up when
    hit from behind, so a change that raises the speed needs the stronger evidence."""
    if np.linalg.norm(v_right - v_left) <= params.jump_min_mm_s / fps:
        return False
    faster = float(np.linalg.norm(v_right)) > float(np.linalg.norm(v_left))
    return chi2 > (params.speedup_chi2 if faster else params.jump_chi2)


def _bounces(fit: BoundaryFit, box: Optional[Tuple[float, float, float, float]], sigma: float,
             params: SmoothParams) -> bool:
    """A weak velocity change is still a jump when it reverses the motion across a cushion line
    the centre is touching (a slow ball cannot go through a cushion). box: the centre's range
    (x_min, y_min, x_max, y_max) in mm, or None."""
    if box is None or fit.position is None or fit.chi2 < params.bounce_chi2:
        return False
    x, y = fit.position[0], fit.position[1]
    tol = max(params.bounce_tol_mm, 4.0 * sigma)
    for axis, edge, sign in ((0, box[0], -1.0), (1, box[1], -1.0), (0, box[2], 1.0), (1, box[3], 1.0)):
        if abs((x, y)[axis] - edge) <= tol and sign * fit.v_left[axis] > 0.0 and sign * fit.v_right[axis] < 0.0:
            return True
    return False


def _place_boundaries(t, y, w, chain: Chain, sigma, fps, params, box=None, memo: Optional[_Memo] = None) -> List[Boundary]:
    memo = memo if memo is not None else _Memo()
    out = []
    rng = chain.ranges()
    W = params.local_samples
    for b in range(len(chain.kinds) - 1):
        (a0, a1), (b0, b1) = rng[b], rng[b + 1]
        lm, rm = chain.kinds[b] == MOVING, chain.kinds[b + 1] == MOVING
        label = JUMP if (lm and rm) else START if rm else STOP if lm else SHIFT
        if label == SHIFT or min(a1 - a0, b1 - b0) < 3:
            # Between the two samples; a short piece's boundaries are then placed by the whole fit.
            tau = 0.5 * (t[a1 - 1] + t[b0])
            out.append(Boundary(label, tau, np.zeros(2), np.zeros(2), 0.0, np.zeros(2), short=label != SHIFT))
            continue
        # Starts and stops of slow balls are ill-defined in time (the partition may cut a slow
        # start early, where a flat-then-rising quadratic still fits): search wider.
        back, fwd = {START: (2, 8), STOP: (6, 6)}.get(label, (2, 2))
        lo = t[max(a1 - 1 - back, a0)]
        hi = t[min(b0 + fwd, b1 - 1)]
        la, ra = max(a0, min(a1 - W, a1 - 1 - back)), min(b1, b0 + fwd + W)
        fit = memo.boundary(t, y, w, la, ra, lm, rm, lo, hi, sigma, params, accel_ridge(sigma, fps, params))
        bounce = False
        if label == JUMP and not _is_jump(fit.v_left, fit.v_right, fit.chi2, fps, params):
            bounce = _bounces(fit, box, sigma, params)
            label = JUMP if bounce else KINK
        out.append(Boundary(label, fit.tau, fit.v_left, fit.v_right, fit.chi2, np.zeros(2),
                            smooth=label == STOP and fit.stop_c1, bounce=bounce))
    return out


def _conts(boundaries: List[Boundary]) -> np.ndarray:
    c = []
    for bd in boundaries:
        if bd.label == SHIFT or (bd.label == START and bd.unseen):
            c.append(FREE)
        elif bd.label == KINK or (bd.label == STOP and bd.smooth):
            c.append(C1)
        else:
            c.append(C0)
    return np.asarray(c, dtype=np.int64)


def _fit_chain(t, y, w, chain: Chain, sigma, fps, params, box=None, memo: Optional[_Memo] = None):
    """Place the chain's boundaries in time (merging pieces left empty) and fit it robustly."""
    n = len(t)
    ymm = y[:, :2]
    memo = memo if memo is not None else _Memo()
    for _ in range(len(chain.kinds) + 1):
        bds = _place_boundaries(t, ymm, w, chain, sigma, fps, params, box, memo)
        taus = np.array([b.tau for b in bds])
        counts = np.bincount(np.searchsorted(taus, t, side="right"), minlength=len(chain.kinds)) if len(taus) else np.array([n])
        bad = [p for p in range(len(chain.kinds)) if counts[p] == 0]
        if len(taus) > 1 and np.any(np.diff(taus) <= 0):
            bad += [int(np.argmax(np.diff(taus) <= 0)) + 1]
        if not bad:
            break
        chain.merge(max(bad[0] - 1, 0))
    kinds = np.asarray(chain.kinds, dtype=np.int64)
    rng = chain.ranges()
    ridge = accel_ridge(sigma, fps, params)
    for it in range(params.irls_iterations):
        if it == 0:
            shorts = [b for b, bd in enumerate(bds) if bd.short]
            conts = _conts(bds)
            if shorts:
                # Neighbouring short boundaries depend on each other: a second pass then.
                passes = 2 if any(b + 1 in shorts for b in shorts) else 1
                taus = np.asarray(taus, dtype=np.float64).copy()
                for _pass in range(passes):
                    for b in shorts:
                        # Keep the partition's samples on each side: search only the gap between them.
                        taus[b] = memo.search(t, y, w, kinds, taus, conts, b, t[rng[b][1] - 1] + 0.025, t[rng[b + 1][0]],
                                              0.25, ridge, 2)
                m = fit_piecewise(t, y, w, kinds, taus, conts, ridge)
                at = taus[shorts]
                v_left, v_right = m.velocity(at, side="left")[:, :2], m.velocity(at, side="right")[:, :2]
                for k, b in enumerate(shorts):
                    bd = bds[b]
                    bd.tau = float(taus[b])
                    bd.v_left, bd.v_right = v_left[k].copy(), v_right[k].copy()
                    dv = float(np.linalg.norm(bd.v_right - bd.v_left))
                    bd.chi2 = dv * dv / (2.0 * sigma * sigma)
                    if bd.label == JUMP and not _is_jump(bd.v_left, bd.v_right, bd.chi2, fps, params):
                        bd.label = KINK
        m = fit_piecewise(t, y, w, kinds, taus, _conts(bds), ridge)
        w = robust_weights(ymm - m.position(t)[:, :2], sigma, params.robust_c, t, m.taus)
    return m, bds, w


def _quad_rss(t, y, w) -> float:
    u = t - np.mean(t)
    a = np.column_stack([np.ones_like(u), u, u * u])[:, : min(3, len(t))]
    sw = np.sqrt(w)[:, None]
    th, *_ = np.linalg.lstsq(sw * a, sw * y, rcond=None)
    return float(np.sum(w[:, None] * (y - a @ th) ** 2))


def _merge_kinks(t, y, w, chain: Chain, bds: List[Boundary], sigma: float, penalty: float) -> bool:
    """Join moving pieces across kinks where one quadratic fits both (the partition's length limit
    and noise leave spurious kinks; fewer pieces give better velocities). Returns True if any."""
    merged = False
    while True:
        rng = chain.ranges()
        best, where = penalty, -1
        for b, bd in enumerate(bds):
            if bd.label != KINK or b + 1 >= len(rng):
                continue
            (a0, a1), (b0, b1) = rng[b], rng[b + 1]
            sep = _quad_rss(t[a0:a1], y[a0:a1], w[a0:a1]) + _quad_rss(t[b0:b1], y[b0:b1], w[b0:b1])
            cost = (_quad_rss(t[a0:b1], y[a0:b1], w[a0:b1]) - sep) / (sigma * sigma)
            if cost < best:
                best, where = cost, b
        if where < 0:
            return merged
        chain.merge(where)
        del bds[where]
        merged = True


def _unseen_starts(t, y, w, m: PiecewiseMotion, bds: List[Boundary], sigma: float, radius_mm: float,
                   ridge: float, params: SmoothParams) -> Tuple[PiecewiseMotion, np.ndarray]:
    """A ball that left its rest in a gap of the samples (the tracker did not see it: a fast
    start blurred, a hit into a cushion and back) cannot be joined to its rest by one moving
    piece: the join drags the still piece off its samples. Where the still piece's value is more
    than UNSEEN_SIGMAS sigmas (or UNSEEN_BALL radii) from the median of its last samples and at
    least UNSEEN_GAP_FRAMES pass between its last sample and the first moving one, the start is
    unseen: placed half way through the gap, with no continuity (the still piece keeps its
    rest). Returns the refitted chain and robust weights (unchanged when there is none)."""
    piece = m.piece_of(t)
    taus = m.taus.copy()
    changed = False
    for b, bd in enumerate(bds):
        if bd.label != START or b + 1 >= len(m.kinds) or m.kinds[b] != STILL:
            continue
        idx = np.flatnonzero(piece == b)
        if len(idx) < 3 or idx[-1] + 1 >= len(t):
            continue
        far = max(UNSEEN_SIGMAS * sigma, UNSEEN_BALL * radius_mm)
        rest = np.median(y[idx, :2], axis=0)
        at_rest = idx[np.linalg.norm(y[idx, :2] - rest, axis=1) <= far]
        if len(at_rest) < 3 or float(np.linalg.norm(m.coef[b, 0, :2] - rest)) <= far:
            continue
        last = int(at_rest[-1])                  # the last sample at rest; the next one moves
        gap = float(t[last + 1] - t[last])
        if gap < UNSEEN_GAP_FRAMES:
            continue
        bd.unseen = True
        bd.tau = taus[b] = float(t[last] + 0.5 * gap)
        changed = True
    if not changed:
        return m, w
    w = np.ones(len(t))
    for _ in range(params.irls_iterations):
        m = fit_piecewise(t, y, w, m.kinds, taus, _conts(bds), ridge)
        w = robust_weights(y[:, :2] - m.position(t)[:, :2], sigma, params.robust_c, t, m.taus)
    return m, w


def _refine_stops(t, y, w, m: PiecewiseMotion, bds: List[Boundary], ridge: float) -> PiecewiseMotion:
    """Place each smooth stop (the ball rolling to rest: velocity 0 at tau) using the whole of the
    last moving piece and of the still piece: a local window sees too little of a slow creep."""
    piece = m.piece_of(t)
    taus = m.taus.copy()
    for b, bd in enumerate(bds):
        if bd.label != STOP or not bd.smooth:
            continue
        sel = (piece == b) | (piece == b + 1)
        lo = max(bd.tau - 6.0, m.taus[b - 1] + 0.5 if b > 0 else t[0] + 0.5)
        hi = min(bd.tau + 6.0, m.taus[b + 1] - 0.5 if b + 1 < len(m.taus) else t[-1])
        tau, _, _, _ = profile_time(t[sel], y[sel, :2], w[sel], lo, hi, 0.05, True, False, ridge, zero_left_v=True)
        taus[b] = bd.tau = tau
    return fit_piecewise(t, y, w, m.kinds, taus, m.conts, ridge)


def _drop_short(t, y, w, chain: Chain, m: PiecewiseMotion, sigma, fps, params, box=None,
                memo: Optional[_Memo] = None) -> bool:
    """A moving piece of one or two samples between two moving pieces is often a corner the
    partition cut in two (one cushion or collision seen as two): join its samples to the left or
    the right neighbour when one boundary explains the data within the segment penalty."""
    changed = False
    p = 1
    while p < len(chain.kinds) - 1:
        rng = chain.ranges()
        short = rng[p][1] - rng[p][0] < 3
        if not (short and chain.kinds[p - 1] == MOVING and chain.kinds[p] == MOVING and chain.kinds[p + 1] == MOVING):
            p += 1
            continue
        base = weighted_rss(t, y, w, m)
        best = None
        for join in (p - 1, p):
            cand = Chain(chain.starts, chain.kinds, chain.n)
            cand.merge(join)
            m2, _, _ = _fit_chain(t, y, w, cand, sigma, fps, params, box, memo)
            cost = (weighted_rss(t, y, w, m2) - base) / (sigma * sigma)
            if cost < params.penalty and (best is None or cost < best[0]):
                best = (cost, cand, m2)
        if best is None:
            p += 1
            continue
        chain.starts, chain.kinds, m = best[1].starts, best[1].kinds, best[2]
        changed = True
    return changed


def _bridge_pauses(chain: Chain, t: np.ndarray, max_frames: float) -> None:
    """A ball that stopped only starts again when something hits it: a still piece of a few
    frames between two moving ones is the tracker holding a moving ball (or the pause of a
    follow shot), not a rest and a new start."""
    rng = chain.ranges()
    for p in range(1, len(chain.kinds) - 1):
        s0, s1 = rng[p]
        if chain.kinds[p] == STILL and chain.kinds[p - 1] == MOVING and chain.kinds[p + 1] == MOVING \
                and t[s1 - 1] - t[s0] + 1.0 <= max_frames:
            chain.kinds[p] = MOVING


def _split_at_cushion(t, m: PiecewiseMotion, chain: Chain, box, tol: float) -> bool:
    """A moving piece whose quadratic turns round at a cushion line (the normal velocity goes from
    towards it to away from it while the centre touches it) hides a slow bounce: split it there."""
    if box is None:
        return False
    rng = chain.ranges()
    for p in range(len(chain.kinds)):
        s0, s1 = rng[p]
        if chain.kinds[p] != MOVING or s1 - s0 < 5:
            continue
        ts = np.linspace(t[s0], t[s1 - 1], 8 * (s1 - s0))
        pos = m.position(ts)[:, :2]
        vel = m.velocity(ts)[:, :2]
        for axis, edge, sign in ((0, box[0], -1.0), (1, box[1], -1.0), (0, box[2], 1.0), (1, box[3], 1.0)):
            gap = np.abs(pos[:, axis] - edge)
            j = int(np.argmin(gap))
            vn = sign * vel[:, axis]
            if gap[j] <= tol and np.any(vn[:j + 1] > 0.0) and np.any(vn[j:] < 0.0) and vn[0] > 0.0 and vn[-1] < 0.0:
                k = int(np.searchsorted(t[s0:s1], ts[j])) + s0
                if s0 + 2 <= k <= s1 - 2:
                    chain.starts.insert(p + 1, k)
                    chain.kinds.insert(p + 1, MOVING)
                    return True
    return False


def _split_at_start(t, y, w, m: PiecewiseMotion, chain: Chain, sigma: float, fps: float,
                    params: SmoothParams) -> bool:
    """Every ball is still before the strike: a first piece that moves yet starts at about zero
    speed is a still spell and a slow start the partition could not cut; split it where a
    still-then-moving fit puts the start."""
    if not chain.kinds or chain.kinds[0] != MOVING:
        return False
    s0, s1 = chain.ranges()[0]
    if s1 - s0 < 10 or np.linalg.norm(m.velocity(t[s0:s0 + 1])[0, :2]) >= params.jump_min_mm_s / fps:
        return False
    tau, _, _, _ = profile_time(t[s0:s1], y[s0:s1], w[s0:s1], t[s0 + 3], t[s1 - 4], 0.05, False, True,
                                accel_ridge(sigma, fps, params))
    k = int(np.searchsorted(t, tau))
    if not (s0 + 3 <= k <= s1 - 3):
        return False
    chain.starts.insert(1, k)
    chain.kinds.insert(0, STILL)
    return True


def _split_at_rest(t, m: PiecewiseMotion, chain: Chain, v_small: float) -> bool:
    """A moving piece whose fitted speed reaches ~0 inside it (a ball rolling to rest with too
    short a still tail for the partition to cut) is split there into moving + still."""
    rng = chain.ranges()
    for p in range(len(chain.kinds) - 1, -1, -1):
        if chain.kinds[p] != MOVING or (p + 1 < len(chain.kinds) and chain.kinds[p + 1] == STILL):
            continue
        c = m.coef[p, :, :2]
        acc = 2.0 * c[2]
        if float(acc @ acc) < 1e-12:
            continue
        ts = m.mids[p] - float(c[1] @ acc) / float(acc @ acc)
        s0, s1 = rng[p]
        k = int(np.searchsorted(t[s0:s1], ts)) + s0
        if not (s0 + 2 <= k <= s1 - 2):
            continue
        v_at = c[1] + acc * (ts - m.mids[p])
        if np.linalg.norm(v_at) < v_small:
            chain.starts.insert(p + 1, k)
            chain.kinds.insert(p + 1, STILL)
            return True
    return False


def analyse_motion(t: np.ndarray, y: np.ndarray, sigma: float, radius_mm: float, fps: float,
                   params: SmoothParams = SmoothParams(),
                   box: Optional[Tuple[float, float, float, float]] = None) -> BallMotion:
    """Segment, place boundaries and fit one ball's on-table samples.

    t: (n,) float64 frames, increasing; y: (n, d) float64 with table mm in columns 0-1 (used for
    every decision) and any further columns (source px) fitted with the same pieces and weights.
    sigma: noise of the mm columns (mm). box: where the ball's centre can be (x_min, y_min,
    x_max, y_max) mm, the cushion lines; a weak velocity change reversing the motion at one of
    them is kept as a jump. Returns a BallMotion (boundary positions in mm).
    """
    t = np.asarray(t, dtype=np.float64).ravel()
    n = len(t)
    if n == 0:
        raise ValueError("analyse_motion: no samples")
    y = np.asarray(y, dtype=np.float64).reshape(n, -1)
    if y.shape[1] < 2 or not (np.all(np.isfinite(y)) and np.all(np.isfinite(t))):
        raise ValueError(f"analyse_motion: y must be (n, >= 2) finite, got shape {y.shape}")
    if np.any(np.diff(t) <= 0):
        raise ValueError("analyse_motion: frame times must be strictly increasing")
    sigma = max(float(sigma), params.min_sigma_mm)
    ymm = y[:, :2]
    w = np.ones(n)
    still_r = max(params.still_radius_sigmas * sigma, params.still_radius_ball * radius_mm)
    reach = max(params.min_move_sigmas * sigma, params.min_move_ball * radius_mm)
    spread = np.max(np.linalg.norm(median5(ymm) - np.median(ymm, axis=0), axis=1))
    if n < 4 or spread <= still_r:
        for _ in range(params.irls_iterations):
            m = fit_piecewise(t, y, w, np.array([STILL]), np.zeros(0), np.zeros(0, np.int64))
            w = robust_weights(ymm - m.position(t)[:, :2], sigma, params.robust_c)
        return BallMotion(t, m, [], sigma, w, ymm.copy())
    memo = _Memo()
    for _round in range(2):
        starts = partition(t, ymm, w, sigma, params.penalty, params.max_segment_samples, accel_ridge(sigma, fps, params))
        tol = max(6.0 * sigma, 0.25 * radius_mm)
        chain = classify_segments(t, ymm, w, starts, sigma, params, tol)
        merge_stills(chain, ymm, w, tol)
        suppress_small_motion(chain, ymm, w, reach)
        _bridge_pauses(chain, t, max(3.0, params.max_pause_s * fps))
        m, bds, w = _fit_chain(t, y, w, chain, sigma, fps, params, box, memo)
        if _drop_short(t, y, w, chain, m, sigma, fps, params, box, memo):
            m, bds, w = _fit_chain(t, y, w, chain, sigma, fps, params, box, memo)
        if _merge_kinks(t, ymm, w, chain, bds, sigma, params.penalty):
            m, bds, w = _fit_chain(t, y, w, chain, sigma, fps, params, box, memo)
        for _ in range(4):
            if not _split_at_cushion(t, m, chain, box, max(params.bounce_tol_mm, 4.0 * sigma)):
                break
            m, bds, w = _fit_chain(t, y, w, chain, sigma, fps, params, box, memo)
        if _split_at_rest(t, m, chain, params.jump_min_mm_s / fps):
            m, bds, w = _fit_chain(t, y, w, chain, sigma, fps, params, box, memo)
        if _split_at_start(t, ymm, w, m, chain, sigma, fps, params):
            m, bds, w = _fit_chain(t, y, w, chain, sigma, fps, params, box, memo)
        if _round == 0:
            # The tracker's error on a moving ball (blur, lag, held positions) is often larger
            # than its jitter on a still one: measure it on the moving samples.
            moving = m.kinds[m.piece_of(t)] == MOVING
            s_move, count = local_sigma(t[moving], ymm[moving])
            if count >= 8 and s_move > sigma:
                sigma = s_move
    m, w = _unseen_starts(t, y, w, m, bds, sigma, radius_mm, accel_ridge(sigma, fps, params), params)
    m = _refine_stops(t, y, w, m, bds, accel_ridge(sigma, fps, params))
    # The speed-up rule once more on the final velocities (the local profile sees less).
    again = False
    for bd in bds:
        if bd.label == JUMP and not bd.bounce and not bd.short:
            vl = m.velocity(np.array([bd.tau]), side="left")[0, :2]
            vr = m.velocity(np.array([bd.tau]), side="right")[0, :2]
            if not _is_jump(vl, vr, bd.chi2, fps, params):
                bd.label = KINK
                again = True
    if again:
        m = fit_piecewise(t, y, w, m.kinds, m.taus, _conts(bds), accel_ridge(sigma, fps, params))
    for b, bd in enumerate(bds):
        bd.position = m.position(np.array([bd.tau]), side="left")[0, :2]
        if bd.label != SHIFT:
            # Velocities from the final fit, either side of the boundary.
            bd.v_left = m.velocity(np.array([bd.tau]), side="left")[0, :2]
            bd.v_right = m.velocity(np.array([bd.tau]), side="right")[0, :2]
    return BallMotion(t, m, bds, sigma, w, ymm.copy())
