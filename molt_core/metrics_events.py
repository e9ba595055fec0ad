"""Event metrics: a shot's predicted events (``molt_core.insights.events``) against true contacts.

The truth is a list of contacts ``{"frame", "type", "agents"}`` as an independent physics logs
them (``gt.json`` of ``../shared/synthdata/independent-renders``): ``type`` one of
``ball_ball``, ``ball_linear_cushion``, ``ball_circular_cushion`` (a pocket's curved jaw),
``ball_pocket``; ``agents`` the ball ids first (a cushion's or pocket's id after them, which is
not a ball). The predicted events are molt's ``collision`` (two balls), ``cushion`` and ``pot``
(one ball); ``strike`` and ``rest`` have no contact in the truth and are not scored.

Counting (the truth's README): the physics logs a ball squeezed between a cushion and a ball as
several contacts milliseconds apart, so true contacts of the same class and the same balls
within ``merge_frames`` frames of the previous one are one event; the predicted events are
counted the same way (molt reports a ball into a corner as a cushion on each line). The two cushion types are one
class, ``cushion`` (molt does not tell a jaw from a rail).

A predicted event matches a true one of its class when its balls are the true balls under the
identity map (true id -> predicted id, e.g. ``evaluate_tracks``'s ``identity``) and its frame is
within ``tol_frames``; matches are one-to-one, nearest in time first (a minimum-cost
assignment). precision = matched / predicted, recall = matched / true (None when there are none).
"""
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from molt_core.metrics import linear_assignment

__all__ = ["TRUE_CLASS", "PRED_CLASS", "true_events", "score_events"]

TRUE_CLASS = {"ball_ball": "collision", "ball_linear_cushion": "cushion", "ball_circular_cushion": "cushion",
              "ball_pocket": "pot"}
PRED_CLASS = {"collision": "collision", "cushion": "cushion", "pot": "pot"}
CLASSES = ("collision", "cushion", "pot")
_BIG = 1e9


def _n_balls(cls: str) -> int:
    return 2 if cls == "collision" else 1


def true_events(contacts: Sequence[Mapping[str, Any]], merge_frames: int = 2) -> List[Dict[str, Any]]:
    """The true events of a contact log: {"class", "frame" (the first contact's), "balls"
    (sorted true ids as strings), "contacts" (how many were merged)}, by frame.

    contacts: the truth's ``events``; entries of other types are ignored. ValueError names an
    entry without a frame or with too few agents."""
    if merge_frames < 0:
        raise ValueError(f"merge_frames={merge_frames} must be >= 0")
    rows: List[Tuple[int, str, Tuple[str, ...]]] = []
    for k, e in enumerate(contacts):
        cls = TRUE_CLASS.get(str(e.get("type")))
        if cls is None:
            continue
        agents = e.get("agents")
        if "frame" not in e or not isinstance(agents, (list, tuple)) or len(agents) < _n_balls(cls):
            raise ValueError(f"events[{k}]={dict(e)!r}: needs a frame and at least {_n_balls(cls)} agents for {e.get('type')}")
        rows.append((int(e["frame"]), cls, tuple(sorted(str(a) for a in agents[:_n_balls(cls)]))))
    rows.sort(key=lambda r: r[0])
    out: List[Dict[str, Any]] = []
    last: Dict[Tuple[str, Tuple[str, ...]], Dict[str, Any]] = {}
    for frame, cls, balls in rows:
        key = (cls, balls)
        ev = last.get(key)
        if ev is not None and frame - ev["_last"] <= merge_frames:
            ev["_last"] = frame
            ev["contacts"] += 1
            continue
        ev = {"class": cls, "frame": frame, "balls": list(balls), "contacts": 1, "_last": frame}
        last[key] = ev
        out.append(ev)
    for ev in out:
        del ev["_last"]
    return out


def _pred_events(events: Sequence[Mapping[str, Any]], merge_frames: int = 2) -> List[Dict[str, Any]]:
    """The predicted events counted as ``true_events`` counts the truth's contacts: those of the
    same class and balls within ``merge_frames`` of the previous one are one event (a ball into
    a corner meets two cushion lines within a frame; the truth logs it as one event), at the
    first one's frame, uncertain when any of them is."""
    rows = []
    for e in events:
        cls = PRED_CLASS.get(str(e.get("type")))
        if cls is None:
            continue
        balls = [str(b) for b in (e.get("balls") or [])][:_n_balls(cls)]
        if len(balls) < _n_balls(cls):
            continue
        rows.append({"class": cls, "frame": int(e["frame"]), "balls": sorted(balls),
                     "uncertain": bool(e.get("uncertain", False))})
    rows.sort(key=lambda r: r["frame"])
    out: List[Dict[str, Any]] = []
    last: Dict[Tuple[str, Tuple[str, ...]], Dict[str, Any]] = {}
    for r in rows:
        key = (r["class"], tuple(r["balls"]))
        ev = last.get(key)
        if ev is not None and r["frame"] - ev["_last"] <= merge_frames:
            ev["_last"] = r["frame"]
            ev["uncertain"] = ev["uncertain"] or r["uncertain"]
            continue
        r["_last"] = r["frame"]
        last[key] = r
        out.append(r)
    for r in out:
        del r["_last"]
    return out


def score_events(contacts: Sequence[Mapping[str, Any]], predicted: Sequence[Mapping[str, Any]],
                 identity: Mapping[str, Optional[str]], tol_frames: int = 2, merge_frames: int = 2,
                 frames: Optional[Tuple[int, int]] = None) -> Dict[str, Any]:
    """Precision and recall of predicted events against true contacts (see the module doc).

    identity: true ball id -> predicted ball id (None: the ball was never tracked). frames:
    (first, last) inclusive: score only events inside (both sides), e.g. one shot of a session.
    Returns {"precision", "recall", "true", "predicted", "matched", "offsets" (predicted minus
    true frame of each match), "uncertain_predicted", "uncertain_matched", "by_class": {class:
    {"true", "predicted", "matched"}}, "missed": [true events], "spurious": [predicted events]}.
    """
    if tol_frames < 0:
        raise ValueError(f"tol_frames={tol_frames} must be >= 0")
    truth = true_events(contacts, merge_frames)
    pred = _pred_events(predicted, merge_frames)
    if frames is not None:
        lo, hi = int(frames[0]), int(frames[1])
        truth = [t for t in truth if lo <= t["frame"] <= hi]
        pred = [p for p in pred if lo <= p["frame"] <= hi]
    mapped = [sorted(str(identity.get(b)) if identity.get(b) is not None else f"?{b}" for b in t["balls"])
              for t in truth]
    matched_t = np.zeros(len(truth), bool)
    matched_p = np.zeros(len(pred), bool)
    offsets: List[int] = []
    if truth and pred:
        cost = np.full((len(truth), len(pred)), _BIG)
        for i, t in enumerate(truth):
            for j, p in enumerate(pred):
                df = p["frame"] - t["frame"]
                if p["class"] == t["class"] and p["balls"] == mapped[i] and abs(df) <= tol_frames:
                    cost[i, j] = abs(df)
        rows, cols = linear_assignment(cost)
        for i, j in zip(rows, cols):
            if cost[i, j] < _BIG:
                matched_t[i] = matched_p[j] = True
                offsets.append(int(pred[j]["frame"] - truth[i]["frame"]))
    by_class = {}
    for cls in CLASSES:
        ti = [i for i, t in enumerate(truth) if t["class"] == cls]
        pj = [j for j, p in enumerate(pred) if p["class"] == cls]
        by_class[cls] = {"true": len(ti), "predicted": len(pj), "matched": int(matched_t[ti].sum()) if ti else 0}
    n_m = int(matched_t.sum())
    return {
        "precision": n_m / len(pred) if pred else None,
        "recall": n_m / len(truth) if truth else None,
        "true": len(truth), "predicted": len(pred), "matched": n_m, "offsets": offsets,
        "uncertain_predicted": int(sum(p["uncertain"] for p in pred)),
        "uncertain_matched": int(sum(p["uncertain"] for j, p in enumerate(pred) if matched_p[j])),
        "by_class": by_class,
        "missed": [t for i, t in enumerate(truth) if not matched_t[i]],
        "spurious": [p for j, p in enumerate(pred) if not matched_p[j]],
    }
