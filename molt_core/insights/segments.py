"""A ball track cut into still and moving segments, the first stage of ``ball_motion``'s
analysis: ``classify_segments`` turns the candidate breaks into a ``Chain`` of pieces (still,
moving), ``merge_stills`` and ``suppress_small_motion`` tidy it; ``quad_chi(s)`` is the
evidence of motion in a segment (a quadratic against a constant), with its kernel."""
from typing import List, Tuple

import numpy as np

from molt_core.insights import partition_kernels as _partition_kernels
from molt_core.insights.smooth import MOVING, STILL


def median5(y: np.ndarray) -> np.ndarray:
    if len(y) < 5:
        return y.copy()
    pad = np.concatenate([y[:1], y[:1], y, y[-1:], y[-1:]])
    win = np.stack([pad[i: i + len(y)] for i in range(5)], axis=0)
    return np.median(win, axis=0)


def quad_chi(t: np.ndarray, y: np.ndarray, w: np.ndarray, sigma: float) -> float:
    """(RSS of a constant - RSS of a quadratic) / sigma^2 over one segment's samples."""
    sw = np.sqrt(w)[:, None]
    u = t - np.mean(t)
    a = np.column_stack([np.ones_like(u), u, u * u])
    if len(t) < 3 or np.sum(w > 0) < 3:
        return 0.0
    th, *_ = np.linalg.lstsq(sw * a, sw * y, rcond=None)
    rq = np.sum(w[:, None] * (y - a @ th) ** 2)
    mc = np.sum(w[:, None] * y, axis=0) / max(np.sum(w), 1e-12)
    rc = np.sum(w[:, None] * (y - mc) ** 2)
    return float((rc - rq) / (sigma * sigma))


def quad_chis(t: np.ndarray, y: np.ndarray, w: np.ndarray, starts, ends, sigma: float) -> np.ndarray:
    """``quad_chi`` of every segment [starts[s], ends[s]) at once (kernel; the reference where
    a segment's quadratic is singular). Returns (S,) float64."""
    st = np.ascontiguousarray(starts, dtype=np.int64)
    en = np.ascontiguousarray(ends, dtype=np.int64)
    out = np.empty(len(st))
    _partition_kernels._quad_gains(np.ascontiguousarray(t, dtype=np.float64), np.ascontiguousarray(y, dtype=np.float64),
                         np.ascontiguousarray(w, dtype=np.float64), st, en, out)
    out /= sigma * sigma
    for s in np.flatnonzero(~np.isfinite(out)):
        a, b = int(st[s]), int(en[s])
        out[s] = quad_chi(t[a:b], y[a:b], w[a:b], sigma)
    return out


def still_constant(y: np.ndarray, w: np.ndarray) -> np.ndarray:
    if np.sum(w) <= 0:
        return np.median(y, axis=0)
    return np.sum(w[:, None] * y, axis=0) / np.sum(w)


class Chain:
    """Pieces as sample index ranges during the analysis (internal)."""

    def __init__(self, starts: List[int], kinds: List[int], n: int):
        self.starts = list(starts)
        self.kinds = list(kinds)
        self.n = n

    def ranges(self) -> List[Tuple[int, int]]:
        ends = self.starts[1:] + [self.n]
        return list(zip(self.starts, ends))

    def merge(self, p: int) -> None:
        """Merge piece p + 1 into piece p (kind of p kept)."""
        del self.starts[p + 1]
        del self.kinds[p + 1]


def classify_segments(t, y, w, starts, sigma, params, tol: float) -> Chain:
    n = len(t)
    ends = list(starts[1:]) + [n]
    chis = quad_chis(t, y, w, starts, ends, sigma)
    kinds = [STILL if c < params.still_chi2 else MOVING for c in chis]
    # One or two samples cannot be tested: still only where they sit on a still neighbour.
    for i, (s0, s1) in enumerate(zip(starts, ends)):
        if s1 - s0 >= 3:
            continue
        here = np.mean(y[s0:s1], axis=0)
        still_nb = [j for j in (i - 1, i + 1) if 0 <= j < len(kinds) and ends[j] - starts[j] >= 3 and kinds[j] == STILL]
        near = [j for j in still_nb if np.linalg.norm(still_constant(y[starts[j]:ends[j]], w[starts[j]:ends[j]]) - here) <= tol]
        kinds[i] = STILL if near else MOVING
    return Chain([int(s) for s in starts], kinds, n)


def merge_stills(chain: Chain, y, w, tol: float) -> None:
    p = 0
    while p < len(chain.kinds) - 1:
        if chain.kinds[p] == STILL and chain.kinds[p + 1] == STILL:
            (a0, a1), (b0, b1) = chain.ranges()[p], chain.ranges()[p + 1]
            ca, cb = still_constant(y[a0:a1], w[a0:a1]), still_constant(y[b0:b1], w[b0:b1])
            if np.linalg.norm(ca - cb) <= tol:
                chain.merge(p)
                continue
        if chain.kinds[p] == MOVING and chain.kinds[p + 1] == MOVING:
            pass
        p += 1


def suppress_small_motion(chain: Chain, y, w, reach: float) -> None:
    """Moving runs that never leave their rest position by more than ``reach`` become still."""
    changed = True
    while changed:
        changed = False
        rng = chain.ranges()
        p = 0
        while p < len(chain.kinds):
            if chain.kinds[p] != MOVING:
                p += 1
                continue
            q = p
            while q + 1 < len(chain.kinds) and chain.kinds[q + 1] == MOVING:
                q += 1
            s0, s1 = rng[p][0], rng[q][1]
            if p > 0:
                a0, a1 = rng[p - 1]
                ref = still_constant(y[a0:a1], w[a0:a1])
            elif q + 1 < len(chain.kinds):
                a0, a1 = rng[q + 1]
                ref = still_constant(y[a0:a1], w[a0:a1])
            else:
                ref = np.median(y[s0:s1], axis=0)
            # Median of five including the neighbours' samples: one outlier is not a motion.
            e0, e1 = max(0, s0 - 2), min(len(y), s1 + 2)
            med = median5(y[e0:e1])[s0 - e0: s0 - e0 + (s1 - s0)]
            dev = np.max(np.linalg.norm(med - ref, axis=1)) if s1 > s0 else 0.0
            if dev <= reach:
                for k in range(p, q + 1):
                    chain.kinds[k] = STILL
                changed = True
                break
            p = q + 1
        if changed:
            merge_stills(chain, y, w, np.inf)
