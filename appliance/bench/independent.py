"""The accuracy section's "independent" block: molt on renders it was not built on.

``../shared/synthdata/independent-renders/`` (beside the project; ``$MOLT_INDEPENDENT`` or
``--independent`` elsewhere) holds clips of another renderer and physics engine with exact
truth (its README): ``<modality>_<tier>_shot0N_s1/`` and ``..._session0N_s1/``, each with
``video.avi`` and ``gt.json`` (molt-shot/1 plus ``events``, ``shots``, ...). Each clip is tracked
as ``molt track video.avi --modality M`` does (the raw clip, the modality from the truth file's
``modality``, nothing else from the truth), with the insights (events) on, and scored:

- ``idf1``, ``mota``, ``motp_px``, ``jaccard``, ``id_switches``, ``fp``, ``fn``: ``evaluate_tracks``;
- ``events``: ``molt_core.metrics_events.score_events`` (collision, cushion, pot within
  EVENT_TOL_FRAMES frames, the balls under the IDF1 identity map);
- ``uncertain_share``: the share of reported on-table positions marked uncertain;
  ``false_seen``: the share of positions reported as seen (not uncertain) of a tracked ball more
  than its radius from the true centre (the quality block claiming more than the tracker saw);
- ``fps``: frames tracked per CPU second (tracking and insights, one thread).

Nothing here, nor anywhere in molt, knows these clips: they are a second truth.
"""
import json
import os
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence

import cv2
import numpy as np

from molt_core.metrics import evaluate_tracks
from molt_core.metrics_events import score_events
from molt_core.shot import ShotTrack, shot_from_dict
from molt_core.table import modality_preset

DEFAULT_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "synthdata" / "independent-renders"
TIERS = ("realistic", "hard")
KINDS = ("shot", "session")
EVENT_TOL_FRAMES = 2
METRICS = ("idf1", "mota", "motp_px", "jaccard")


def default_folder() -> Path:
    """``$MOLT_INDEPENDENT`` if set, else ``../shared/synthdata/independent-renders`` beside the project."""
    env = os.environ.get("MOLT_INDEPENDENT")
    return Path(env) if env else DEFAULT_DIR


def clip_names(folder: Path, kinds: Sequence[str] = ("shot",), tiers: Sequence[str] = TIERS,
               modalities: Optional[Sequence[str]] = None) -> List[str]:
    """The clip folders of ``folder`` (each with video.avi and gt.json) of those kinds, tiers and
    modalities, sorted. The name's parts only select; the modality tracked is the truth's."""
    out = []
    if not Path(folder).is_dir():
        return out
    for d in sorted(Path(folder).iterdir()):
        parts = d.name.split("_")
        if len(parts) < 3 or not (d / "video.avi").is_file() or not (d / "gt.json").is_file():
            continue
        mod, tier, kind = parts[0], parts[1], parts[2].rstrip("0123456789")
        if tier in tiers and kind in kinds and (modalities is None or mod in modalities):
            out.append(d.name)
    return out


def read_truth(clip_dir: Path) -> ShotTrack:
    """The clip's gt.json as a ShotTrack (its extra keys kept); ValueError naming the file."""
    path = Path(clip_dir) / "gt.json"
    try:
        return shot_from_dict(json.loads(path.read_text(encoding="utf-8")))
    except (OSError, ValueError, TypeError, KeyError) as exc:
        raise ValueError(f"{path}: not a readable molt-shot/1 truth: {exc}") from None


def read_frames(video: Path) -> List[np.ndarray]:
    """Every frame of a video file as (h, w, 3) uint8 BGR; ValueError when none can be read."""
    cap = cv2.VideoCapture(str(video))
    frames = []
    try:
        while True:
            ok, f = cap.read()
            if not ok:
                break
            frames.append(f)
    finally:
        cap.release()
    if not frames:
        raise ValueError(f"{video}: no frames could be read")
    return frames


def honesty(truth: ShotTrack, pred: ShotTrack, identity: Dict[str, Optional[str]]) -> Dict[str, Any]:
    """How far the uncertain flags can be believed: ``uncertain_share`` (uncertain / reported
    on-table positions) and ``false_seen`` (positions reported seen, of a ball with a true
    counterpart, farther than its radius from the true centre, over all reported seen ones)."""
    q = (pred.extra.get("quality") or {}).get("uncertain_frames") or {}
    reported = seen = wrong = unc = 0
    back = {p: g for g, p in identity.items() if p is not None}
    for b in pred.balls:
        on = ~b.potted
        flags = np.isin(b.frames, np.asarray(q.get(b.id, []), dtype=np.int64))
        reported += int(on.sum())
        unc += int((on & flags).sum())
        gid = back.get(b.id)
        if gid is None:
            continue
        g = truth.ball(gid)
        at = {int(f): k for k, f in enumerate(g.frames) if not g.potted[k]}
        for k in np.flatnonzero(on & ~flags):
            j = at.get(int(b.frames[k]))
            if j is None:
                continue
            seen += 1
            if float(np.hypot(*(b.xy_px[k] - g.xy_px[j]))) > g.radius_px:
                wrong += 1
    return {"uncertain_share": unc / reported if reported else None,
            "false_seen": wrong / seen if seen else None, "seen_positions": seen}


def run_clip(folder: Path, name: str, seed: int = 0, insights: bool = True) -> Dict[str, Any]:
    """Track one clip as ``molt track`` does and score it (see the module docstring); without
    ``insights`` no events are made (nor scored: ``events`` is None)."""
    from molt_core.pipeline import PipelineOptions, track_frames

    d = Path(folder) / name
    truth = read_truth(d)
    kinds = [s.get("kind") for s in truth.extra.get("shots", [])]
    row: Dict[str, Any] = {"clip": name, "modality": truth.modality, "tier": str(truth.extra.get("tier", "")),
                           "kind": str(truth.extra.get("kind", "")), "break": "break" in kinds,
                           "n_frames": int(truth.n_frames)}
    frames = read_frames(d / "video.avi")
    modality = modality_preset(truth.modality)
    t0 = time.process_time()
    try:
        pred = track_frames(frames, modality, truth.fps, PipelineOptions(seed=seed, insights=insights))
    except ValueError as exc:
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    row["fps"] = len(frames) / max(time.process_time() - t0, 1e-9)
    m = evaluate_tracks(truth, pred)
    row.update({k: m[k] for k in METRICS + ("id_switches", "fp", "fn", "targets", "n_moving")})
    row["confidence"] = (pred.extra.get("quality") or {}).get("confidence")
    row.update(honesty(truth, pred, m["identity"]))
    row["events"] = None
    if insights:
        ev = score_events(truth.extra.get("events", []), pred.extra.get("events", []), m["identity"],
                          tol_frames=EVENT_TOL_FRAMES)
        row["events"] = {k: ev[k] for k in ("precision", "recall", "true", "predicted", "matched", "offsets",
                                            "uncertain_predicted", "uncertain_matched", "by_class")}
    return row


# The regression gate (tests/appliance/bench/test_independent.py): a few short clips, one per modality,
# tracked without the insights, against tests/baselines/independent.json
GATE_CLIPS = ("carom_realistic_shot02_s1", "snooker_realistic_shot01_s1", "blackball_realistic_shot01_s1")
GATE_BASELINE = Path(__file__).resolve().parents[2] / "tests" / "baselines" / "independent.json"
GATE_FIGURES = ("idf1", "mota", "motp_px", "jaccard", "id_switches")
GATE_TOLERANCE = {"idf1": 0.01, "mota": 0.01, "jaccard": 0.02, "motp_px": 0.05, "id_switches": 1}


def gate_pass(folder: Optional[Path] = None) -> Dict[str, Dict[str, Any]]:
    """molt's figures on GATE_CLIPS: {clip: {figure: value}}; RuntimeError when one fails."""
    folder = Path(folder) if folder is not None else default_folder()
    out: Dict[str, Dict[str, Any]] = {}
    for name in GATE_CLIPS:
        r = run_clip(folder, name, insights=False)
        if "error" in r:
            raise RuntimeError(f"{name}: molt failed: {r['error']}")
        out[name] = {k: r[k] for k in GATE_FIGURES}
    return out


def write_gate_baseline(folder: Optional[Path] = None, path: Path = GATE_BASELINE) -> Dict[str, Any]:
    """Run the gate's pass and write it as tests/baselines/independent.json; returns what was written."""
    data = {"about": "molt's accuracy on a few independent renders (appliance/bench/independent.py GATE_CLIPS); "
                     "tests/appliance/bench/test_independent.py fails when molt falls below it beyond the tolerance",
            "written": time.strftime("%Y-%m-%d"), "tolerance": GATE_TOLERANCE, "clips": gate_pass(folder)}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return data


def run_independent(folder: Optional[Path] = None, kinds: Sequence[str] = ("shot",), tiers: Sequence[str] = TIERS,
                    modalities: Optional[Sequence[str]] = None,
                    log: Optional[Callable[[str], None]] = None) -> Dict[str, Any]:
    """Every selected clip of ``folder``: {"folder", "rows", "summary"}, or {"skipped": reason}
    when the folder is absent."""
    folder = Path(folder) if folder is not None else default_folder()
    names = clip_names(folder, kinds, tiers, modalities)
    if not names:
        return {"skipped": f"{folder}: no independent-render clips there"}
    cv2.setNumThreads(1)
    rows = []
    for name in names:
        r = run_clip(folder, name)
        rows.append(r)
        if log is not None:
            log(f"independent {name}: " + (r["error"] if "error" in r else
                f"IDF1 {r['idf1']:.3f} MOTA {r['mota']:.3f} events P/R {_f(r['events']['precision'])}/"
                f"{_f(r['events']['recall'])}"))
    return {"folder": str(folder), "rows": rows, "summary": summarise(rows)}


def _f(v: Optional[float]) -> str:
    return "-" if v is None else f"{v:.2f}"


def _mean(vals: Sequence[Optional[float]]) -> Optional[float]:
    v = [float(x) for x in vals if x is not None]
    return sum(v) / len(v) if v else None


def summarise(rows: Sequence[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """One entry per tier and modality (and per tier over every modality, modality "all"):
    metric means over the clips, ID switches summed, events pooled (precision and recall of
    the summed counts) separately for breaks and other shots."""
    groups: Dict[tuple, List[Dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["tier"], r["modality"]), []).append(r)
        groups.setdefault((r["tier"], "all"), []).append(r)
    out = []
    order = {t: i for i, t in enumerate(TIERS)}
    for (tier, mod), rs in sorted(groups.items(), key=lambda kv: (order.get(kv[0][0], 9), kv[0][1] == "all", kv[0][1])):
        ok = [r for r in rs if "error" not in r]
        e: Dict[str, Any] = {"tier": tier, "modality": mod, "clips": len(ok)}
        for k in METRICS + ("false_seen", "uncertain_share", "confidence", "fps"):
            e[k] = _mean([r.get(k) for r in ok])
        e["id_switches"] = sum(int(r.get("id_switches") or 0) for r in ok)
        scored = [r for r in ok if r.get("events") is not None]
        for label, sel in (("events", [r for r in scored if not r["break"]]),
                           ("events_break", [r for r in scored if r["break"]])):
            t = sum(r["events"]["true"] for r in sel)
            p = sum(r["events"]["predicted"] for r in sel)
            mt = sum(r["events"]["matched"] for r in sel)
            e[label] = {"precision": mt / p if p else None, "recall": mt / t if t else None, "true": t,
                        "predicted": p, "matched": mt}
        errs = sorted({r["error"] for r in rs if "error" in r})
        if errs:
            e["errors"] = errs
        out.append(e)
    return out


def table_rows(summary: Sequence[Dict[str, Any]]) -> List[List[Any]]:
    """Rows for the report's table (see ``appliance.bench.report``)."""
    rows = []
    for e in summary:
        ev, evb = e["events"], e["events_break"]
        rows.append([e["tier"], e["modality"], "molt", e["clips"], e["idf1"], e["mota"], e["motp_px"], e["jaccard"],
                     e["id_switches"], ev["precision"], ev["recall"], evb["precision"], evb["recall"], e["false_seen"],
                     e["confidence"], e["fps"], "; ".join(e.get("errors", []))[:60]])
    return rows


TABLE_HEADERS = ["tier", "modality", "method", "clips", "IDF1", "MOTA", "MOTP px", "Jaccard", "IDSW", "ev P", "ev R",
                 "break P", "break R", "false seen", "conf", "fps", "note"]
