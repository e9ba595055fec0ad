"""The bench's sessions section: whole sessions played through the real daemon and scored.

Rendered club sessions (``simulate_session(..., style="club")``, behaviours drawn per seed) and
the independent renderer's session clips (``../shared/synthdata/independent-renders/*_session*/``:
``video.avi`` and ``gt_shots.json``) go through ``appliance.daemon.Daemon`` from a ``file:``
source paced at the clip's frame rate (``realtime``: frames dropped, not queued, when the box
falls behind, as with a camera), with no HTTP. What the box stored is scored by
``appliance.bench.sessions.score_session``; per stored shot the seconds from its end being
declared (``ShotMeta.declared_monotonic``) to its listing in the store (``ShotSaved.latency_s``,
as ``TrackingWorker.latencies``) and the analysis wait (``reconstructed_s - tracked_s`` of
``ShotMeta.timings``: from the last frame tracked to the reconstruction with its insights ready,
the finisher thread's queue included; when the reconstruction begun as the balls stopped is used,
that is what remains of it).

Nothing is cached: each rendered session is written to a temporary MJPG AVI and removed.
"""
import json
import os
import queue
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Callable, Dict, Iterator, List, Optional, Sequence

from appliance.bench.sessions import score_session, summarise_sessions

ROOT = Path(__file__).resolve().parents[2]
MODALITIES = ("blackball", "carom", "snooker")
FULL_SESSIONS = 20
QUICK_SESSIONS = 3
SHOTS = 3
SEED_BASE = 0


def default_independent() -> Path:
    """$MOLT_INDEPENDENT_RENDERS, else ../shared/synthdata/independent-renders beside the repository."""
    return Path(os.environ.get("MOLT_INDEPENDENT_RENDERS", ROOT.parent / "shared" / "synthdata" / "independent-renders"))


class _RecordingResults(queue.Queue):
    """The tracking worker's results queue, also keeping every ShotSaved / ShotFailed put on it."""

    def __init__(self) -> None:
        super().__init__()
        self.saved: List[Any] = []
        self.failed: List[Any] = []

    def put(self, item: Any, block: bool = True, timeout: Optional[float] = None) -> None:
        from appliance.daemon.tracking import ShotFailed, ShotSaved
        if isinstance(item, ShotSaved):
            self.saved.append(item)
        elif isinstance(item, ShotFailed):
            self.failed.append(item)
        super().put(item, block, timeout)


def play_session(video: Path, modality: str, realtime: bool = True, insights: bool = True,
                 timeout_s: float = 900.0, settle_s: float = 300.0) -> Dict[str, Any]:
    """Play ``file:<video>`` through a Daemon (no HTTP) until the file has ended and the tracking
    and finisher threads are idle (every shot stored or failed), for at most settle_s after the
    end of the file (a live box would go on storing: the daemon's own end-of-file wait is
    shorter) and timeout_s in all. Returns ``stored`` ([start_frame, end_frame] per stored
    shot, by start), ``latency_s`` and ``analysis_s`` (per stored shot, None when unknown),
    ``failed`` (reasons), ``frames_captured``, ``frames_dropped`` (capture ring + tracking
    ring), ``wall_s``, ``after_end_s`` (from the end of the file to idle) and ``error`` when a
    limit was reached."""
    from appliance.config import parse_config
    from appliance.daemon import Daemon
    from appliance.daemon.sdnotify import Notifier
    with tempfile.TemporaryDirectory(prefix="molt-bench-session-") as state:
        cfg = parse_config({"game": {"modality": modality},
                            "source": {"url": f"file:{video}", "realtime": bool(realtime)},
                            "shot": {"insights": bool(insights)},
                            "store": {"state_dir": state, "min_free_bytes": 0}}, "bench sessions")
        d = Daemon(cfg, notifier=Notifier(""), exit_at_end=False, install_signals=False, serve_http=False)
        rec = _RecordingResults()
        d.tracker.results = rec
        t0 = time.monotonic()
        th = threading.Thread(target=d.run, name="molt-bench-session", daemon=True)
        th.start()
        error, t_end, idle_seen = None, None, 0
        while th.is_alive():
            now = time.monotonic()
            if d.ended and t_end is None:
                t_end = now
            if t_end is not None:
                idle_seen = idle_seen + 1 if d.tracker.idle else 0
                if idle_seen >= 5:
                    break
                if now - t_end > settle_s:
                    error = f"shots still being tracked or analysed {settle_s:.0f} s after the end of the file"
                    break
            if now - t0 > timeout_s:
                error = f"the daemon did not finish the session within {timeout_s:.0f} s"
                break
            time.sleep(0.1)
        after_end = None if t_end is None else round(time.monotonic() - t_end, 2)
        d.request_stop("bench: session played")
        th.join(120)
        out: Dict[str, Any] = {"stored": [], "latency_s": [], "analysis_s": [], "failed": [f.reason for f in rec.failed],
                               "frames_captured": d.capture.frames_read,
                               "frames_dropped": d.ring.dropped + d.tracker.ring.dropped,
                               "wall_s": round(time.monotonic() - t0, 2), "after_end_s": after_end}
        for s in sorted(rec.saved, key=lambda r: r.meta.start_frame):
            out["stored"].append([int(s.meta.start_frame), int(s.meta.end_frame)])
            out["latency_s"].append(None if s.latency_s is None else round(float(s.latency_s), 4))
            tm = s.meta.timings
            a, b = tm.get("tracked_s"), tm.get("reconstructed_s")
            out["analysis_s"].append(None if a is None or b is None else round(float(b) - float(a), 4))
        if error is not None:
            out["error"] = error
        return out


def rendered_sessions(modality: str, count: int, tier: str = "realistic", shots: int = SHOTS,
                      seed_base: int = SEED_BASE) -> Iterator[Dict[str, Any]]:
    """Render club sessions seed_base .. seed_base + count - 1 one at a time; each item has
    ``name``, ``modality``, ``video`` (a temporary AVI, removed when the next item is asked
    for), ``truth`` ([start, end] per shot), ``disturbances`` (type and frames), ``happened``
    (the club behaviours) and ``render_s``."""
    from appliance.bench.system import write_session_video
    from molt_core.sim import simulate_session
    for k in range(count):
        seed = seed_base + k
        t0 = time.perf_counter()
        ses = simulate_session(modality, seed, shots=shots, tier=tier, style="club")
        render_s = time.perf_counter() - t0
        with tempfile.TemporaryDirectory(prefix="molt-bench-club-") as tmp:
            video = Path(tmp) / "session.avi"
            write_session_video(ses.frames, ses.fps, video)
            item = {"name": f"{modality}_{tier}_club_s{seed}", "modality": modality, "video": video,
                    "frames": len(ses.frames), "fps": ses.fps,
                    "truth": [[int(s.extra["start_frame"]), int(s.extra["end_frame"])] for s in ses.shots],
                    "disturbances": [[d["type"], d["frame_start"], d["frame_end"]] for d in ses.disturbances],
                    "happened": {k2: v for k2, v in ses.extra["club"]["happened"].items() if v},
                    "render_s": round(render_s, 2)}
            del ses
            yield item


def independent_sessions(folder: Path) -> List[Dict[str, Any]]:
    """The independent renderer's session clips in folder: name, modality (the folder name's
    first word), video, truth. ValueError naming a clip whose gt_shots.json is unreadable."""
    out = []
    for clip in sorted(folder.glob("*_session*")):
        video, gt = clip / "video.avi", clip / "gt_shots.json"
        if not (video.is_file() and gt.is_file()):
            continue
        try:
            doc = json.loads(gt.read_text(encoding="utf-8"))
            truth = [[int(s["start_frame"]), int(s["end_frame"])] for s in doc["shots"]]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{gt}: not a gt_shots.json with shots[].start_frame/end_frame ({exc})") from None
        modality = clip.name.split("_", 1)[0]
        if modality not in MODALITIES:
            continue
        out.append({"name": clip.name, "modality": modality, "video": video, "truth": truth,
                    "frames": int(doc.get("n_frames") or 0), "fps": float(doc.get("fps") or 20.0)})
    return out


def _row(item: Dict[str, Any], played: Dict[str, Any]) -> Dict[str, Any]:
    score = score_session(item["truth"], played["stored"])
    row = {k: v for k, v in item.items() if k != "video"}
    row.update(played)
    row["score"] = score
    # what each invented shot was, when the session says: the disturbances it overlaps (a hand
    # putting a ball back, a passer-by...), else "nothing listed"
    why = []
    for (s0, s1), kind in zip(played["stored"], score["stored_outcome"]):
        if kind == "invented":
            hit = sorted({d[0] for d in item.get("disturbances", []) if d[1] < max(s1, s0 + 1) and d[2] > s0})
            why.append("+".join(hit) or "nothing listed")
    row["invented_during"] = why
    return row


def summary(rows: Sequence[Dict[str, Any]]) -> Dict[str, Any]:
    """summarise_sessions over rows (their score and latencies) plus the analysis times."""
    ok = [r for r in rows if "score" in r]
    out = summarise_sessions([r["score"] for r in ok], [x for r in ok for x in r["latency_s"] if x is not None])
    an = sorted(x for r in ok for x in r["analysis_s"] if x is not None)
    out["analysis_s"] = {"n": len(an), "median": an[len(an) // 2] if an else None, "worst": an[-1] if an else None}
    out["frames_dropped"] = sum(int(r.get("frames_dropped") or 0) for r in ok)
    during: Dict[str, int] = {}
    for r in ok:
        for w in r.get("invented_during", []):
            during[w] = during.get(w, 0) + 1
    out["invented_during"] = during
    rs = [float(r["render_s"]) for r in ok if r.get("render_s") is not None]
    out["render_s_mean"] = sum(rs) / len(rs) if rs else None
    out["frames_mean"] = sum(int(r.get("frames") or 0) for r in ok) / len(ok) if ok else None
    out["errors"] = sorted({r["error"] for r in rows if "error" in r})
    return out


def run_sessions(modalities: Sequence[str] = MODALITIES, count: int = FULL_SESSIONS, tier: str = "realistic",
                 shots: int = SHOTS, realtime: bool = True, independent: Optional[Path] = None,
                 on_row: Optional[Callable[[Dict[str, Any]], None]] = None,
                 log: Optional[Callable[[str], None]] = None) -> Dict[str, Any]:
    """Play ``count`` rendered club sessions per modality and every independent session clip
    (independent: their folder, default ``default_independent()``; skipped with the reason
    when absent). on_row(row) after each session (the bench saves its file there). Returns
    {"rows", "independent_rows", "by_modality": {m: summary}, "independent": summary or
    {"skipped": why}, "settings"}."""
    say = log or (lambda msg: None)
    res: Dict[str, Any] = {"rows": [], "independent_rows": [], "by_modality": {},
                           "settings": {"count": count, "tier": tier, "shots": shots, "realtime": realtime,
                                        "style": "club", "seeds": [SEED_BASE, SEED_BASE + count - 1]}}

    def play(item: Dict[str, Any], into: List[Dict[str, Any]]) -> None:
        try:
            played = play_session(item["video"], item["modality"], realtime=realtime)
        except (RuntimeError, ValueError, OSError) as exc:
            into.append(dict({k: v for k, v in item.items() if k != "video"}, error=str(exc)))
            return
        row = _row(item, played)
        into.append(row)
        s = row["score"]
        say(f"sessions: {item['name']}: {s['found']}/{s['truth']} found ({s['within']} within 3/10 frames), "
            f"{s['merged']} merged, {s['split']} split, {s['missed']} missed, {s['invented']} invented; stored "
            f"{played['stored']} truth {item['truth']}; latency {played['latency_s']} s")
        if on_row is not None:
            on_row(res)

    # the independent clips first: they are short and the done-when is judged on them
    folder = Path(independent) if independent is not None else default_independent()
    clips = independent_sessions(folder) if folder.is_dir() else []
    if not clips:
        res["independent"] = {"skipped": f"no *_session*/video.avi + gt_shots.json under {folder}"}
    else:
        for item in clips:
            if item["modality"] in modalities:
                play(item, res["independent_rows"])
        res["independent"] = summary(res["independent_rows"])
    # seed by seed, every modality in turn: a run stopped early has as many sessions of each
    for k in range(count):
        for m in modalities:
            for item in rendered_sessions(m, 1, tier, shots, seed_base=SEED_BASE + k):
                play(item, res["rows"])
            res["by_modality"][m] = summary([r for r in res["rows"] if r["modality"] == m])
    return res
