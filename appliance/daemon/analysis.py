"""The shot analysis on its own thread, with a time budget (the daemon's finisher side).

``analyse(shot, modality)`` is what ``ShotPipeline`` does at the end of a shot when its insights
are on (``molt_core.insights.analyse_shot``: the smoothed track, events, figures, pots marked),
as a function of the reconstructed shot. ``AnalysisJob`` runs it on a thread of its own, so a
slow analysis holds up no other shot: the finisher waits for it at most the budget
(``[shot] analysis_budget_s``), stores the shot as it is (raw tracks, marked partial in the shot
file's ``analysis`` block) when the budget is spent, and the job completes the stored shot in
place when it finishes. ``resume_partial`` does the same at start-up for shots a crash or a stop
left partial (their raw tracks are in their shot file).
"""
import copy
import logging
import threading
import time
from typing import Any, Callable, Optional, Tuple

from molt_core.shot import ShotTrack
from molt_core.table import Modality

log = logging.getLogger(__name__)

Analyse = Callable[[ShotTrack, Modality], Tuple[ShotTrack, Optional[ShotTrack]]]


def analyse(shot: ShotTrack, modality: Modality,
            progress: Optional[Callable[..., None]] = None) -> Tuple[ShotTrack, Optional[ShotTrack]]:
    """(the shot with its events, summary and pots, the smoothed track the replay shows).
    progress: ``molt_core.insights.analyse_shot``'s, called as each ball is analysed."""
    from molt_core.insights import analyse_shot, mark_pots
    smoothed, events, summary = analyse_shot(shot, modality, progress=progress)
    out = copy.copy(shot)
    out.extra = dict(shot.extra, events=events, summary=summary)
    out.balls = mark_pots(shot, events, modality).balls
    return out, smoothed


analyse.reports_progress = True  # type: ignore[attr-defined]  # AnalysisJob passes it a progress


def mark_analysis(shot: ShotTrack, state: str, revision: int, seconds: Optional[float] = None,
                  error: Optional[str] = None, events: Optional[list] = None) -> ShotTrack:
    """A copy of ``shot`` whose shot file says how far its analysis got: ``analysis`` =
    {"state": "partial" | "complete" | "failed", "revision": n, "seconds": s, "error": text};
    events: a partial version's events found so far (stored as ``events``)."""
    out = copy.copy(shot)
    block = {"state": state, "revision": int(revision)}
    if seconds is not None:
        block["seconds"] = round(float(seconds), 3)
    if error:
        block["error"] = error
    out.extra = dict(shot.extra, analysis=block)
    if events:
        out.extra["events"] = list(events)
    return out


class AnalysisJob:
    """``analyse(shot, modality)`` on a thread of its own (started at once). ``wait(timeout)``
    says whether it finished; ``result`` is (shot, smoothed) or None with ``error`` set;
    ``then(callback)`` runs callback(job) on the job's thread when it finishes (at once if done);
    ``events_so_far()`` the events among the balls analysed so far, when the function reports
    its progress (an attribute ``reports_progress``: it takes ``progress=`` as ``analyse``)."""

    def __init__(self, fn: Analyse, shot: ShotTrack, modality: Modality, name: str = "molt-analysis") -> None:
        self.shot = shot
        self.modality = modality
        self._motions: dict = {}
        self._infos: dict = {}
        self.result: Optional[Tuple[ShotTrack, Optional[ShotTrack]]] = None
        self.error: Optional[str] = None
        self.seconds: Optional[float] = None
        self._done = threading.Event()
        self._lock = threading.Lock()
        self._callback: Optional[Callable[["AnalysisJob"], None]] = None
        self._thread = threading.Thread(target=self._run, args=(fn, shot, modality), name=name, daemon=True)
        self._thread.start()

    def _run(self, fn: Analyse, shot: ShotTrack, modality: Modality) -> None:
        t0 = time.monotonic()
        try:
            if getattr(fn, "reports_progress", False):
                self.result = fn(shot, modality, progress=self._progress)
            else:
                self.result = fn(shot, modality)
        except Exception as exc:  # a failed analysis leaves the shot stored raw, never lost
            log.exception("shot analysis failed")
            self.error = f"{type(exc).__name__}: {exc}"
        self.seconds = time.monotonic() - t0
        with self._lock:
            self._done.set()
            callback = self._callback
        if callback is not None:
            self._call(callback)

    def _progress(self, ball_id: str, motion: Any, info: Any) -> None:
        with self._lock:
            self._motions[ball_id] = motion
            self._infos[ball_id] = info

    def events_so_far(self) -> list:
        """The events among the balls analysed so far ([] when none, or on any error)."""
        from molt_core.insights import events_so_far
        with self._lock:
            motions, infos = dict(self._motions), dict(self._infos)
        try:
            return events_so_far(self.shot, self.modality, motions, infos)
        except Exception:  # a partial answer is a courtesy: never worth losing the shot over
            log.exception("events of the balls analysed so far")
            return []

    def _call(self, callback: Callable[["AnalysisJob"], None]) -> None:
        try:
            callback(self)
        except Exception:
            log.exception("completing the analysed shot failed")

    @property
    def done(self) -> bool:
        return self._done.is_set()

    def wait(self, timeout: Optional[float]) -> bool:
        return self._done.wait(timeout)

    def then(self, callback: Callable[["AnalysisJob"], None]) -> None:
        with self._lock:
            if not self._done.is_set():
                self._callback = callback
                return
        self._call(callback)


def warm_up() -> float:
    """Load (or compile) everything the analysis runs (its kernels, the events code) on a short
    simulated break, so that the first shot's analysis does not pay for it. Returns seconds."""
    t0 = time.monotonic()
    shot = sample_break(0, seconds=4.0)
    from molt_core.table import modality_preset
    analyse(shot, modality_preset("snooker"))
    return time.monotonic() - t0


def sample_break(seed: int = 0, seconds: float = 30.0, fps: float = 20.0, noise_px: float = 0.3) -> ShotTrack:
    """A snooker break from the full rack, ``seconds`` long from frame 0 (the strike after 1 s;
    the balls still once they stopped): the simulator's true track of every ball (22) with
    Gaussian noise of ``noise_px`` px per coordinate (and the same displacement in mm).
    Returns a ShotTrack as the tracker makes it (no events, no truth)."""
    from dataclasses import replace

    import numpy as np

    from molt_core.shot import BallTrack
    from molt_core.sim.session import build_scene
    from molt_core.sim.truth import build_truth
    if not (1.0 <= seconds <= 600.0):
        raise ValueError(f"sample_break: seconds={seconds} must be in [1, 600]")
    m, _, world, renderer = build_scene("snooker", seed, "realistic", (640, 480), fps, "rack")
    plan = world.plan_shot(still_before_s=1.0, lead_s=1.0, fps=fps)
    n = int(round(seconds * fps))
    truth = build_truth(world, renderer, plan, fps, 0, n - 1, {"seed": int(seed)})
    rng = np.random.default_rng([int(seed), 13])
    balls = []
    for b in truth.balls:
        e = rng.normal(0.0, noise_px, b.xy_px.shape)
        px_per_mm = b.radius_px / m.ball(b.id).radius_mm
        balls.append(BallTrack(b.id, b.colour, b.radius_px, b.frames, b.xy_px + e, b.xy_mm + e / px_per_mm,
                               b.z_mm, b.potted))
    return replace(truth, balls=balls, extra={})


def completed_record(record: dict, shot: ShotTrack) -> dict:
    """The shot.json dict of a stored record's analysed version: the box's own keys kept (start
    and end frames, wall times, quality, source), the tracks, events, summary and analysis block
    taken from ``shot``."""
    from molt_core.shot import shot_to_dict
    out = dict(record)
    out.pop("events", None)
    out.pop("summary", None)
    out.update(shot_to_dict(shot))
    return out


def resume_partial(store: Any, fn: Analyse, modality_of: Callable[[str], Modality],
                   limit: int = 500) -> int:
    """Analyse and complete in place every stored shot still marked partial (a crash or a stop
    came before its analysis ended), newest first; a shot that cannot be read or analysed stays
    as it is (logged). Returns how many were completed. modality_of: modality name -> Modality."""
    import json

    from appliance.store.thumbnail import render_thumbnail
    from molt_core.shot import ShotFormatError, shot_from_dict
    from molt_core.x3d import shot_to_x3d
    done = 0
    for meta in store.list(limit):
        if meta.get("analysis") != "partial":
            continue
        sid = meta["id"]
        try:
            record = json.loads(store.file_path(sid, "shot.json").read_text(encoding="utf-8"))
            raw = shot_from_dict(record)
            modality = modality_of(raw.modality)
            t0 = time.monotonic()
            shot, smoothed = fn(raw, modality)
            revision = int((record.get("analysis") or {}).get("revision") or 1) + 1
            shot = mark_analysis(shot, "complete", revision, time.monotonic() - t0)
            new = completed_record(record, shot)
            store.update(sid, new, shot_to_x3d(smoothed if smoothed is not None else shot, modality),
                         render_thumbnail(new))
        except KeyError:
            continue  # deleted meanwhile
        except (OSError, ValueError, ShotFormatError) as exc:
            log.warning("shot %s stays partial: %s", sid, exc)
            continue
        except Exception:
            log.exception("shot %s stays partial", sid)
            continue
        log.info("shot %s, left partial, completed in place", sid)
        done += 1
    return done
