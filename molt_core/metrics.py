"""Tracking metrics of the paper (Section 4.2): IDF1, MOTA, MOTP and the Jaccard index of paths.

Everything is measured in source pixels on the frames the ground truth covers.

- A *target* is a ground-truth ball on the table at a frame (its potted frames are not targets);
  a *hypothesis* is a predicted ball on the table at a frame of the ground truth.
- A target and a hypothesis may be matched when their centres are at most ``match_px`` apart
  (by default the ground-truth ball's radius, so a match means "the prediction lies on the ball").
- MOTA/MOTP follow CLEAR-MOT (Bernardin and Stiefelhagen 2008): correspondences are kept from
  frame to frame while they stay within the threshold, the rest are assigned by the Hungarian
  method on distance, and a target matched to a different hypothesis than last time is an ID
  switch. MOTA = 1 - (FN + FP + IDSW) / targets; MOTP is the mean distance of matched pairs, px.
- IDF1 follows Ristani et al. 2016: one global one-to-one assignment of predicted to true
  identities maximising the frames matched; IDF1 = 2 IDTP / (targets + hypotheses).
- Jaccard: each ball's path is the union of discs of the ball's (ground-truth) radius at its
  on-table centres over the frame; the index is the intersection over union of the predicted
  and the true path, for the identity IDF1 assigned, averaged over the balls that move.

Identities are matched globally rather than by name, because numbered balls of one colour
(``red_1`` ... ``red_15``) may be numbered differently by the truth and by the detector.
"""
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

from molt_core.shot import ShotTrack

_BIG = 1e12


def linear_assignment(cost: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Minimum-cost one-to-one assignment (Hungarian method, O(n^2 m)).

    cost: (n, m) finite float array. Returns (rows, cols), int64 arrays of length min(n, m),
    with rows increasing: row ``rows[k]`` is assigned column ``cols[k]``.
    """
    c = np.asarray(cost, dtype=np.float64)
    if c.ndim != 2:
        raise ValueError(f"cost must be a 2-D array, got shape {c.shape}")
    if not np.all(np.isfinite(c)):
        raise ValueError("cost must be finite (use a large value for forbidden pairs)")
    n, m = c.shape
    if n == 0 or m == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    if n > m:
        cols, rows = linear_assignment(c.T)
        order = np.argsort(rows)
        return rows[order], cols[order]
    # Shortest augmenting paths with potentials (the e-maxx formulation), 1-based with a
    # virtual column 0; the inner minimum over columns is vectorised.
    u = np.zeros(n + 1)
    v = np.zeros(m + 1)
    p = np.zeros(m + 1, np.int64)      # p[j]: row assigned to column j (0 = none)
    way = np.zeros(m + 1, np.int64)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(m + 1, np.inf)
        used = np.zeros(m + 1, bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            free = ~used[1:]
            cur = c[i0 - 1, :] - u[i0] - v[1:]
            better = free & (cur < minv[1:])
            minv[1:][better] = cur[better]
            way[1:][better] = j0
            cand = np.where(free, minv[1:], np.inf)
            j1 = int(np.argmin(cand)) + 1
            delta = cand[j1 - 1]
            used_idx = np.flatnonzero(used)
            u[p[used_idx]] += delta
            v[used_idx] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while True:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
            if j0 == 0:
                break
    cols = np.flatnonzero(p[1:]) 
    rows = p[1:][cols] - 1
    order = np.argsort(rows)
    return rows[order].astype(np.int64), cols[order].astype(np.int64)


def _positions(shot: ShotTrack, frames: np.ndarray) -> Tuple[List[str], np.ndarray, np.ndarray]:
    """Ball ids, (F, B, 2) float64 on-table positions (NaN where absent or potted), (B,) radii."""
    index = {int(f): k for k, f in enumerate(frames)}
    ids = [b.id for b in shot.balls]
    pos = np.full((len(frames), len(ids), 2), np.nan)
    radii = np.zeros(len(ids))
    for j, b in enumerate(shot.balls):
        radii[j] = b.radius_px
        for i in range(len(b.frames)):
            k = index.get(int(b.frames[i]))
            if k is not None and not b.potted[i]:
                pos[k, j] = b.xy_px[i]
    return ids, pos, radii


def rasterise_path(xy_px: np.ndarray, radius_px: float, frame_size: Tuple[int, int]) -> np.ndarray:
    """Union of discs of ``radius_px`` around each (N, 2) centre, as an (h, w) bool mask.

    A pixel belongs to a disc when its centre is within the radius (pixel (0, 0) is centred
    on coordinate (0, 0)). ``frame_size`` is (w, h). NaN rows are skipped.
    """
    w, h = int(frame_size[0]), int(frame_size[1])
    mask = np.zeros((h, w), bool)
    pts = np.asarray(xy_px, dtype=np.float64).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) == 0:
        return mask
    # Skip repeated centres (a ball at rest), which add nothing to the union.
    keep = np.ones(len(pts), bool)
    keep[1:] = np.any(np.abs(np.diff(pts, axis=0)) > 1e-9, axis=1)
    r = float(radius_px)
    r2 = r * r
    for x, y in pts[keep]:
        x0, x1 = max(int(np.floor(x - r)), 0), min(int(np.ceil(x + r)), w - 1)
        y0, y1 = max(int(np.floor(y - r)), 0), min(int(np.ceil(y + r)), h - 1)
        if x0 > x1 or y0 > y1:
            continue
        xs = np.arange(x0, x1 + 1) - x
        ys = np.arange(y0, y1 + 1) - y
        mask[y0:y1 + 1, x0:x1 + 1] |= (ys[:, None] ** 2 + xs[None, :] ** 2) <= r2
    return mask


def _clear_mot(gt_pos: np.ndarray, pr_pos: np.ndarray, thr: np.ndarray) -> Dict[str, Any]:
    """CLEAR-MOT counts over (F, G, 2) and (F, P, 2) positions with per-target thresholds (G,)."""
    n_frames, n_gt = gt_pos.shape[:2]
    n_pr = pr_pos.shape[1]
    last = np.full(n_gt, -1, np.int64)        # hypothesis last matched to each target
    current = np.full(n_gt, -1, np.int64)     # correspondence carried from the previous frame
    fn = fp = idsw = matches = 0
    dist_sum = 0.0
    for f in range(n_frames):
        g_ok = np.all(np.isfinite(gt_pos[f]), axis=1)
        p_ok = np.all(np.isfinite(pr_pos[f]), axis=1)
        d = np.linalg.norm(gt_pos[f][:, None, :] - pr_pos[f][None, :, :], axis=2) if n_pr else np.zeros((n_gt, 0))
        valid = g_ok[:, None] & p_ok[None, :] & (d <= thr[:, None])
        assigned = np.full(n_gt, -1, np.int64)
        taken = np.zeros(n_pr, bool)
        for g in range(n_gt):
            p = current[g]
            if p >= 0 and valid[g, p] and not taken[p]:
                assigned[g] = p
                taken[p] = True
        rest_g = np.flatnonzero(g_ok & (assigned < 0))
        rest_p = np.flatnonzero(p_ok & ~taken)
        if len(rest_g) and len(rest_p):
            sub_valid = valid[np.ix_(rest_g, rest_p)]
            if sub_valid.any():
                cost = np.where(sub_valid, d[np.ix_(rest_g, rest_p)], _BIG)
                rows, cols = linear_assignment(cost)
                for r, c in zip(rows, cols):
                    if sub_valid[r, c]:
                        g, p = rest_g[r], rest_p[c]
                        assigned[g] = p
                        taken[p] = True
                        if last[g] >= 0 and last[g] != p:
                            idsw += 1
        hit = assigned >= 0
        matches += int(hit.sum())
        dist_sum += float(d[np.flatnonzero(hit), assigned[hit]].sum()) if hit.any() else 0.0
        fn += int((g_ok & ~hit).sum())
        fp += int((p_ok & ~taken).sum())
        last[hit] = assigned[hit]
        current = assigned
    return {"fn": fn, "fp": fp, "id_switches": idsw, "matches": matches, "dist_sum": dist_sum}


def evaluate_tracks(gt: ShotTrack, pred: ShotTrack, match_px: Optional[float] = None,
                    moving_px: Optional[float] = None) -> Dict[str, Any]:
    """Compare a predicted shot with its ground truth; see the module docstring for definitions.

    gt, pred: ShotTracks over the same source frames (pixel coordinates in the same frames).
    match_px: match threshold in px (> 0); None means each true ball's own ``radius_px``.
    moving_px: a true ball "moves" when some on-table centre is farther than this from its
    first one, or when it is potted; None means half the ball's radius.

    Returns a JSON-ready dict: ``idf1``, ``idp``, ``idr``, ``mota``, ``motp_px``, ``jaccard``
    (mean over moving balls, None when none moves), ``id_switches``, ``fp``, ``fn``,
    ``targets``, ``hypotheses``, ``matches``, ``n_frames``, ``n_moving``, ``match_px``,
    ``identity`` (true id -> predicted id or None) and ``per_ball`` (per true ball: ``pred_id``,
    ``moving``, ``frames`` on table, ``matched_frames``, ``mean_px``, ``max_px``, ``jaccard``).
    """
    if match_px is not None and not (match_px > 0):
        raise ValueError(f"match_px={match_px} must be > 0 (or None for the ball radius)")
    if tuple(gt.frame_size) != tuple(pred.frame_size):
        raise ValueError(f"frame sizes differ: ground truth {tuple(gt.frame_size)}, prediction {tuple(pred.frame_size)}")
    frames = np.unique(np.concatenate([b.frames for b in gt.balls] + [np.zeros(0, np.int64)]))
    gt_ids, gt_pos, gt_r = _positions(gt, frames)
    pr_ids, pr_pos, _ = _positions(pred, frames)
    thr = np.full(len(gt_ids), float(match_px)) if match_px is not None else gt_r.copy()
    if np.any(thr <= 0):
        raise ValueError("ground-truth radius_px must be > 0 when match_px is None")
    mot = _clear_mot(gt_pos, pr_pos, thr)
    g_ok = np.all(np.isfinite(gt_pos), axis=2)          # (F, G)
    p_ok = np.all(np.isfinite(pr_pos), axis=2)          # (F, P)
    targets = int(g_ok.sum())
    hyps = int(p_ok.sum())

    # Identity-level assignment for IDF1 (and for the per-ball figures and Jaccard).
    if len(gt_ids) and len(pr_ids):
        d = np.linalg.norm(gt_pos[:, :, None, :] - pr_pos[:, None, :, :], axis=3)   # (F, G, P)
        within = np.nan_to_num(d, nan=np.inf) <= thr[None, :, None]
        counts = within.sum(axis=0).astype(np.float64)                                  # (G, P)
        rows, cols = linear_assignment(-counts)
    else:
        d = np.zeros((len(frames), len(gt_ids), len(pr_ids)))
        counts = np.zeros((len(gt_ids), len(pr_ids)))
        rows = cols = np.zeros(0, np.int64)
    identity: Dict[str, Optional[str]] = {g: None for g in gt_ids}
    idtp = 0
    for r, c in zip(rows, cols):
        if counts[r, c] > 0:
            identity[gt_ids[r]] = pr_ids[c]
            idtp += int(counts[r, c])
    idf1 = 2.0 * idtp / (targets + hyps) if (targets + hyps) else 1.0
    idp = idtp / hyps if hyps else (1.0 if targets == 0 else 0.0)
    idr = idtp / targets if targets else 1.0

    per_ball: Dict[str, Dict[str, Any]] = {}
    jaccards = []
    pr_index = {p: k for k, p in enumerate(pr_ids)}
    for g, gid in enumerate(gt_ids):
        on = g_ok[:, g]
        path = gt_pos[on, g]
        thr_move = float(moving_px) if moving_px is not None else 0.5 * gt_r[g]
        potted = bool(gt.ball(gid).potted.any())
        moving = potted or (len(path) > 0 and float(np.max(np.linalg.norm(path - path[0], axis=1))) > thr_move)
        entry: Dict[str, Any] = {"pred_id": identity[gid], "moving": bool(moving), "frames": int(on.sum()),
                                 "matched_frames": 0, "mean_px": None, "max_px": None, "jaccard": None}
        pid = identity[gid]
        if pid is not None:
            k = pr_index[pid]
            both = on & p_ok[:, k]
            if both.any():
                e = d[both, g, k]
                entry["mean_px"] = float(e.mean())
                entry["max_px"] = float(e.max())
            entry["matched_frames"] = int(counts[g, k])
        if moving:
            true_mask = rasterise_path(path, gt_r[g], gt.frame_size)
            if pid is not None:
                k = pr_index[pid]
                pred_mask = rasterise_path(pr_pos[p_ok[:, k], k], gt_r[g], gt.frame_size)
            else:
                pred_mask = np.zeros_like(true_mask)
            union = int((true_mask | pred_mask).sum())
            jac = float((true_mask & pred_mask).sum()) / union if union else 1.0
            entry["jaccard"] = jac
            jaccards.append(jac)
        per_ball[gid] = entry

    mota = 1.0 - (mot["fn"] + mot["fp"] + mot["id_switches"]) / targets if targets else 1.0
    motp = mot["dist_sum"] / mot["matches"] if mot["matches"] else None
    return {
        "idf1": float(idf1), "idp": float(idp), "idr": float(idr),
        "mota": float(mota), "motp_px": None if motp is None else float(motp),
        "jaccard": float(np.mean(jaccards)) if jaccards else None,
        "id_switches": int(mot["id_switches"]), "fp": int(mot["fp"]), "fn": int(mot["fn"]),
        "targets": targets, "hypotheses": hyps, "matches": int(mot["matches"]),
        "n_frames": int(len(frames)), "n_moving": int(len(jaccards)),
        "match_px": None if match_px is None else float(match_px),
        "identity": identity, "per_ball": per_ball,
    }
