"""Scoring a session: the shots the box stored against the true shots.

A shot, true or stored, is its frames ``[start_frame, end_frame)``: start_frame the first frame
any ball moves, end_frame the first frame after every ball is still (both as the simulator's
truth, ``gt_shots.json`` and ``shot.json`` give them).

The rule: a stored shot **matches** a true shot when the two share at least one frame
(``max(starts) < min(ends)``; a zero-length shot ``[s, s)`` is taken as the frame s). Then
- a true shot matched by no stored shot is **missed**;
- a stored shot matching no true shot is **invented**;
- a stored shot matching two or more true shots is a **merge**: each of those true shots counts
  as **merged** (``merges`` counts the stored shots);
- a true shot matched by two or more stored shots, none of them a merge, is **split**
  (``split_parts`` counts the stored shots);
- a true shot matched by exactly one stored shot that matches only it is **found**; its start
  and end errors are stored minus true (frames, positive: late). A found shot is **within**
  tolerance when ``|start error| <= start_tol`` and ``|end error| <= end_tol`` (issue 13's
  done-when: 3 and 10 frames).

Every true shot is exactly one of found, merged, split or missed.
"""
from typing import Any, Dict, Optional, Sequence, Tuple

START_TOL = 3
END_TOL = 10
COUNTS = ("truth", "stored", "found", "within", "merged", "merges", "split", "split_parts", "missed", "invented")


def _span(shot: Sequence[int], what: str, k: int) -> Tuple[int, int]:
    try:
        s, e = int(shot[0]), int(shot[1])
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"{what} shot {k}: {shot!r} is not a (start_frame, end_frame) pair") from None
    if e < s:
        raise ValueError(f"{what} shot {k}: end_frame {e} is before start_frame {s}")
    return s, max(e, s + 1)


def _overlap(a: Tuple[int, int], b: Tuple[int, int]) -> bool:
    return max(a[0], b[0]) < min(a[1], b[1])


def score_session(truth: Sequence[Sequence[int]], stored: Sequence[Sequence[int]], start_tol: int = START_TOL,
                  end_tol: int = END_TOL) -> Dict[str, Any]:
    """Score stored shots against true ones (module docstring). truth, stored: sequences of
    (start_frame, end_frame) in the same frame numbering. Returns the COUNTS, ``start_errors``
    and ``end_errors`` (frames, one per found shot, in truth order), ``outcome`` (per true
    shot: found, merged, split or missed) and ``stored_outcome`` (per stored shot: matched,
    merge, split_part (one of several over a true shot) or invented). ValueError naming a
    malformed shot."""
    t = [_span(x, "true", k) for k, x in enumerate(truth)]
    g = [_span(x, "stored", k) for k, x in enumerate(stored)]
    hits_g = [[i for i, ti in enumerate(t) if _overlap(gj, ti)] for gj in g]
    hits_t = [[j for j, gj in enumerate(g) if _overlap(gj, ti)] for ti in t]
    merges = [j for j, h in enumerate(hits_g) if len(h) >= 2]
    out: Dict[str, Any] = {k: 0 for k in COUNTS}
    out.update(truth=len(t), stored=len(g), merges=len(merges), invented=sum(1 for h in hits_g if not h),
               start_errors=[], end_errors=[], outcome=[],
               stored_outcome=["invented" if not h else "merge" if len(h) >= 2 else
                               "split_part" if len(hits_t[h[0]]) >= 2 else "matched" for h in hits_g])
    for i, ti in enumerate(t):
        hs = hits_t[i]
        if not hs:
            kind = "missed"
        elif any(j in merges for j in hs):
            kind = "merged"
        elif len(hs) >= 2:
            kind = "split"
            out["split_parts"] += len(hs)
        else:
            kind = "found"
            gj = g[hs[0]]
            ds, de = gj[0] - ti[0], int(stored[hs[0]][1]) - int(truth[i][1])
            out["start_errors"].append(ds)
            out["end_errors"].append(de)
            if abs(ds) <= start_tol and abs(de) <= end_tol:
                out["within"] += 1
        out[kind] += 1
        out["outcome"].append(kind)
    return out


def _stats(values: Sequence[float]) -> Dict[str, Optional[float]]:
    v = sorted(float(x) for x in values)
    if not v:
        return {"n": 0, "mean_abs": None, "median": None, "worst": None}
    n = len(v)
    med = v[n // 2] if n % 2 else 0.5 * (v[n // 2 - 1] + v[n // 2])
    return {"n": n, "mean_abs": sum(abs(x) for x in v) / n, "median": med, "worst": max(v, key=abs)}


def summarise_sessions(scores: Sequence[Dict[str, Any]], latencies_s: Sequence[float] = ()) -> Dict[str, Any]:
    """Sum the COUNTS of several ``score_session`` results; the start and end errors'
    mean |error|, median and worst (largest |error|, with its sign) in frames; latencies_s
    (shot end declared to listed, seconds): median and worst."""
    out: Dict[str, Any] = {k: sum(int(s[k]) for s in scores) for k in COUNTS}
    out["sessions"] = len(scores)
    out["start_error"] = _stats([e for s in scores for e in s["start_errors"]])
    out["end_error"] = _stats([e for s in scores for e in s["end_errors"]])
    lat = sorted(float(x) for x in latencies_s)
    out["latency_s"] = {"n": len(lat), "median": _stats(lat)["median"], "worst": lat[-1] if lat else None}
    return out
