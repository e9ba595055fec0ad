"""The tracking thread: table detection between shots, MOLT during them, the save at the end.

The frame loop talks to it through one bounded ``FrameRing``: control messages (configure,
detect the table, start, end, settling) are never dropped; frames are, oldest first, when tracking
falls behind a live camera (counted per shot in the quality block). The heavy numeric work runs
in Numba kernels compiled with ``nogil=True``, so capture, the frame loop and HTTP keep running.

At the end of a shot its pipeline goes to a second, finisher thread (reconstruction, insights,
the save), and a fresh pipeline takes the next table detection, so a slow reconstruction never
makes the box miss the next strike. With an ``analyse`` function (the daemon's: insights on) the
pipelines reconstruct only, and the analysis runs on a thread of its own per shot
(``appliance.daemon.analysis``): the finisher waits for it until ``analysis_budget_s`` after the
end was declared less the time a save takes (the longest of the last few), then stores the
shot partial (raw tracks, ``analysis.state`` "partial" in the shot file) and the
analysis completes it in place when done (``ShotCompleted``). Results come back on ``results`` (a queue the frame loop polls): ``TableFound`` after a table
detection, ``TableFailed``, ``ShotSaved``, ``ShotCompleted`` or ``ShotFailed``.
"""
import collections
import copy
import logging
import queue
import threading
import time
from typing import Any, Callable, List, Optional, Tuple

from appliance.daemon.analysis import Analyse, AnalysisJob, mark_analysis
from appliance.daemon.capture import FrameRing

# the results are re-exported: the daemon, the frame loop and the tests take them from here
from appliance.daemon.messages import (  # noqa: F401
    _NO_MOTION,
    HandMoved,
    OverrunEnded,
    ShotCompleted,
    ShotFailed,
    ShotSaved,
    TableFailed,
    TableFound,
    WarmedUp,
    _Configure,
    _End,
    _Settling,
    _Start,
    _Table,
    table_found_from,
)
from appliance.store.record import ShotMeta, save_shot, update_shot
from molt_core.table import CUE_BALL_ID, Modality

log = logging.getLogger(__name__)

FREE_ROLL_FRAMES = 3  # a shot's picture shows a ball rolling clear of any arm on this many frames running
MOTIONS_KEPT = 256  # per-frame ball motions kept for the frame loop (which may lag the tracker)
SAVES_KEPT = 8      # saves the save-time estimate is taken over
SAVE_GUESS_S = 0.4   # a save's time before one was measured (0.35 s seen here on a loaded machine)


class TrackingWorker(threading.Thread):
    """Owns the ShotPipeline; driven by messages from the frame loop (see module docstring).

    make_pipeline(modality, fps, frame_size, corners_px) -> a ShotPipeline. store: the ShotStore.
    lossless: the ring makes the frame loop wait instead of dropping (finite file sources).
    """

    def __init__(self, make_pipeline: Callable[..., Any], store: Any, ring_frames: int = 64, lossless: bool = False,
                 status: Any = None, name: str = "molt-tracking", analyse: Optional[Analyse] = None,
                 analysis_budget_s: float = 0.8) -> None:
        super().__init__(name=name, daemon=True)
        if not (0.0 <= float(analysis_budget_s) <= 600.0):
            raise ValueError(f"TrackingWorker: analysis_budget_s={analysis_budget_s} must be in [0, 600]")
        self._analyse = analyse
        self.analysis_budget_s = float(analysis_budget_s)
        self.shots_partial = 0
        self.shots_completed = 0
        self.shots_resumed = 0
        self._resuming: Optional[threading.Thread] = None
        self._analyses: List[AnalysisJob] = []
        self._make_pipeline = make_pipeline
        self.store = store
        self.status = status
        self.ring = FrameRing(ring_frames, block_when_full=lossless)
        self.results: "queue.Queue[Any]" = queue.Queue()
        self.pipeline: Any = None
        self.modality: Optional[Modality] = None
        self.last_alive = time.monotonic()
        self.busy_since: Optional[float] = None
        self._table_ready = False
        self._active = False
        self._failed: Optional[str] = None
        self._tracked = 0
        self._gaps = 0   # source frames of the shot never tracked (dropped by the capture or tracking ring)
        self._dropped_at_start = 0
        self._last_index = -1
        self._fps_count = 0
        self._fps_t = time.monotonic()
        self.tracking_fps = 0.0
        self.shots_saved = 0
        self.latencies: List[float] = []
        self._save_s: "collections.deque[float]" = collections.deque(maxlen=SAVES_KEPT)
        self._pipeline_args: Tuple[Any, ...] = ()
        self._finish_jobs: "queue.Queue[Any]" = queue.Queue()
        self._spec: Optional[Tuple[int, int]] = None  # (speculation id, frames tracked when it was taken)
        self._spec_id = 0
        self._spec_stale = 0  # speculations up to this id are stale (skipped if not started yet)
        self._spec_results: dict = {}
        self.speculations = 0
        self.warmed = False
        self.speculations_used = 0
        self.finishing_since: Optional[float] = None
        self._detected_start: Optional[int] = None
        self.motion_lag_frames = 3   # the frame loop's comparison lag (ball_motion's span)
        self._geom: Any = None       # the baize once found (undistorted px): the camera does not move
        # The frame loop decides on each shot frame once its ball motion is here (motion_at):
        # the index of the last shot frame handled and the motion figures by frame.
        self._progress = threading.Condition()
        self._done_index = -1
        self._motions: "collections.OrderedDict[int, Any]" = collections.OrderedDict()
        self._open = False
        self._finish_thread = threading.Thread(target=self._finisher, name=name + "-finish", daemon=True)

    # -- the frame loop's side ---------------------------------------------------------------

    def configure(self, modality: Modality, fps: float, frame_size: Tuple[int, int], corners_px: Any = None) -> None:
        self.ring.put(_Configure(modality, fps, tuple(frame_size), corners_px), droppable=False)

    def request_table(self, frame: Any, refind_baize: bool = False, still: bool = True) -> None:
        """Detect the table on ``frame`` (``still``: the table was still on it; otherwise it
        is a median of frames with someone moving at the table)."""
        self.ring.put(_Table(frame, refind_baize, still), droppable=False)

    def start_shot(self, frames: List[Any], start_frame: Optional[int] = None) -> None:
        """frames: the reset frame (a still one before the start) first, then any later frames
        already seen; start_frame: the detected start (None: the frame after the reset one)."""
        with self._progress:
            self._open = True
            self._done_index = -1
            self._motions.clear()
        self.ring.put(_Start(list(frames), start_frame), droppable=False)

    def motion_at(self, frame_index: int, timeout: float = 0.0) -> Tuple[bool, Any]:
        """(ready, motion): the tracked balls' motion on shot frame ``frame_index``
        (``ShotPipeline.ball_motions``: speeds in radii a frame, centres in source px, radii;
        on the next frame tracked when this one was dropped), once the tracker has got that far,
        waiting up to ``timeout`` seconds; (True, None) when the shot is not being tracked;
        (False, None) when the tracker is not there yet."""
        deadline = time.monotonic() + max(0.0, float(timeout))
        with self._progress:
            while self._open and self._done_index < frame_index:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False, None
                self._progress.wait(left)
            if not self._open:
                return True, None
            return True, next((m for i, m in self._motions.items() if i >= frame_index), None)

    def _handled(self, index: int, motion: Any, tracking: bool) -> None:
        with self._progress:
            self._done_index = max(self._done_index, int(index))
            if tracking:
                self._motions[int(index)] = motion
                while len(self._motions) > MOTIONS_KEPT:
                    self._motions.popitem(last=False)
            else:
                self._open = False
            self._progress.notify_all()

    def feed(self, frame: Any) -> bool:
        """A frame of the shot in progress; may drop the oldest queued frame when behind."""
        return self.ring.put(frame, droppable=True, timeout=None)

    def settling(self, end_frame: int) -> None:
        """Every ball has just stopped (at ``end_frame``): reconstruct the shot up to there while
        the box waits for the still time to pass. If the shot then ends at that frame, that
        reconstruction is the shot's, so only the save remains when the end is declared."""
        self.ring.put(_Settling(int(end_frame)), droppable=False)

    def moving_again(self) -> None:
        """The balls rolled on after ``settling``: its reconstruction is stale."""
        self.ring.put(_Settling(-1), droppable=False)

    def end_shot(self, meta: ShotMeta, frame: Any = None) -> None:
        """The shot ended at ``meta.end_frame``; frame: the frame of that moment (the next table
        state is checked on it), or None. Results: the carried ``TableFound`` (or
        ``TableFailed``) first, then ``ShotSaved``, ``ShotFailed`` or ``HandMoved``."""
        with self._progress:
            self._open = False
            self._progress.notify_all()
        self.ring.put(_End(meta, frame), droppable=False)

    def stop(self) -> None:
        self.ring.close()
        self._finish_jobs.put(None)

    @property
    def idle(self) -> bool:
        return (len(self.ring) == 0 and self.busy_since is None and self.finishing_since is None
                and self._finish_jobs.unfinished_tasks == 0 and not self.analysing)

    @property
    def analysing(self) -> int:
        """Analyses still running for shots already stored partial (and the start-up's
        completion of shots left partial, counted as one)."""
        self._analyses = [j for j in self._analyses if not j.done]
        resuming = self._resuming is not None and self._resuming.is_alive()
        return len(self._analyses) + int(resuming)

    def _resume(self, resume_partial: Callable[..., int]) -> None:
        try:
            self.shots_resumed += resume_partial(self.store, self._analyse, self._modality_of)
        except Exception:  # the store may be closing under it; the shots stay partial, not lost
            log.exception("completing the shots left partial failed")

    def start(self) -> None:
        super().start()
        if self._analyse is not None:
            self._finish_jobs.put(("warm",))
        self._finish_thread.start()

    def join(self, timeout: Optional[float] = None) -> None:
        if self.ident is not None:
            super().join(timeout)
        if self._finish_thread.ident is not None:
            self._finish_thread.join(timeout)

    # -- the thread ---------------------------------------------------------------------------

    def run(self) -> None:
        while True:
            self.last_alive = time.monotonic()
            item = self.ring.get(timeout=0.25)
            if item is None:
                if self.ring.closed:
                    return
                continue
            self.busy_since = time.monotonic()
            try:
                self._handle(item)
            except Exception:  # the worker must outlive any one bad frame or shot
                log.exception("tracking thread: unexpected error handling %s", type(item).__name__)
                if self._active:
                    self._active = False
                    self._failed = "internal error"
            finally:
                self.busy_since = None

    def _handle(self, item: Any) -> None:
        if isinstance(item, _Configure):
            self.modality = item.modality
            self._pipeline_args = (item.modality, item.fps, item.frame_size, item.corners_px)
            self.pipeline = self._make_pipeline(*self._pipeline_args)
            self._table_ready = False
            self._active = False
        elif isinstance(item, _Table):
            self._prepare(item)
        elif isinstance(item, _Start):
            self._detected_start = item.start_frame
            self._start(item.frames)
        elif isinstance(item, _End):
            self._end(item.meta, item.frame)
        elif isinstance(item, _Settling):
            self._spec_stale = self._spec_id  # a still run that broke off: its reconstruction is stale
            self._spec = None
            if self._active and self._tracked and item.end_frame >= 0:
                self._spec_id += 1
                first = self._first_frame()
                self._spec = (self._spec_id, item.end_frame, first)
                self.speculations += 1
                self._finish_jobs.put(("speculate", copy.deepcopy(self.pipeline), self._spec_id, item.end_frame, first))
        else:
            self._feed(item)

    def _prepare(self, item: _Table) -> None:
        if self.pipeline is None:
            self.results.put(TableFailed(int(item.frame.index), "not configured"))
            return
        t0 = time.monotonic()
        if item.refind_baize:
            self._geom = None
        before = getattr(self.pipeline, "state", None) if self._table_ready else None
        try:
            prepared = self.pipeline.prepare(item.frame.image, geom=self._geom)
            self._geom = getattr(prepared, "geom", self._geom)
            if before is not None and not item.refind_baize:
                # confirming a carried state: the tracker's identities stay, the detection
                # corrects the centres and adds balls put back on the table; on a still table
                # a lone ball found far from its place was moved there, and a place that is
                # bare cloth has no ball
                prepared = self._merged(before, prepared, moves=item.still)
                if item.still and hasattr(self.pipeline, "without_vanished"):
                    prepared = self.pipeline.without_vanished(prepared, item.frame.image)
            state = table_found_from(self.pipeline, prepared, item.frame, time.monotonic() - t0)
        except ValueError as exc:  # BaizeNotFound, TooFewBalls: the table is not ready (yet)
            if before is not None and not item.refind_baize:
                self.pipeline.state = before  # the carried state stands
            else:
                self._table_ready = False
            self.results.put(TableFailed(int(item.frame.index), f"{type(exc).__name__}: {exc}"))
            return
        self._table_ready = True
        self.results.put(state)
        if not self.warmed:
            self._warm_up(item.frame)

    def _warm_up(self, frame: Any) -> None:
        """A dry shot on a copy of the prepared pipeline (the still frame, four times): every
        tracking and reconstruction kernel is loaded now, between shots, not in the first shot
        (loading a cached kernel runs LLVM, whose pages the daemon then releases again)."""
        self.warmed = True
        t0 = time.monotonic()
        try:
            dry = copy.deepcopy(self.pipeline)
            idx = int(frame.index)
            dry.start(frame.image, idx)
            for k in range(1, 5):
                dry.feed(frame.image, idx + k)
            dry.finish()
        except ValueError as exc:
            log.info("warm-up shot failed (%s); kernels load in the first shot", exc)
            return
        self.results.put(WarmedUp(time.monotonic() - t0))

    def _start(self, frames: List[Any]) -> None:
        self._failed = None
        self._tracked = 0
        self._dropped_at_start = self.ring.dropped
        if not frames:
            self._active, self._failed = False, "no frames"
            self._handled(-1, None, False)
            return
        if self.pipeline is None or not self._table_ready:
            self._active, self._failed = False, "no table state when the shot started"
            self._handled(int(frames[-1].index), None, False)
            return
        first = frames[0]
        self._refresh_table(first)
        try:
            self.pipeline.start(first.image, int(first.index))
        except ValueError as exc:
            self._active, self._failed = False, f"cannot start tracking: {exc}"
            self._handled(int(frames[-1].index), None, False)
            return
        self._table_ready = False  # a pipeline is prepared for one shot
        self._active = True
        self._fps_count, self._fps_t = 0, time.monotonic()
        self._last_index = int(first.index)
        self._tracked = 1
        self._gaps = 0
        self._handled(int(first.index), _NO_MOTION, True)
        for f in frames[1:]:
            self._feed(f)

    def _refresh_table(self, frame: Any) -> None:
        """Detect the balls again on the last still frame before the strike, checked against
        the table state (``molt_core.carry.carry_over``): a ball the detection finds near its
        place takes the fresh centre, one it misses (the player is usually over the table by
        now) keeps its place, and balls put on the table since (a re-spotted colour, the cue
        ball after a foul) are tracked too."""
        old = getattr(self.pipeline, "state", None)
        try:
            new = self.pipeline.prepare(frame.image, geom=self._geom if old is None else old.geom)
        except ValueError:
            new = None
        if old is not None:
            self.pipeline.state = old if new is None else self._merged(old, new, moves=False)

    def _merged(self, old: Any, new: Any, moves: bool = True) -> Any:
        """The pipeline TableState ``old`` checked against the detected ``new`` (same pixels);
        moves: a lone ball of its colour found far from its place was moved there by hand."""
        from molt_core.carry import carry_over
        return type(old)(old.geom, carry_over(old.balls, new.balls, self.modality, moves=moves), old.baize_source)

    def _feed(self, frame: Any) -> None:
        if not self._active:
            self._handled(int(frame.index), None, False)
            return
        if int(frame.index) <= self._last_index:
            return
        try:
            self.pipeline.feed(frame.image, int(frame.index))
        except ValueError as exc:
            log.warning("tracking failed at frame %d: %s", frame.index, exc)
            self._active, self._failed = False, f"tracking failed at frame {frame.index}: {exc}"
            self._handled(int(frame.index), None, False)
            return
        self._gaps += max(0, int(frame.index) - self._last_index - 1)
        self._last_index = int(frame.index)
        self._tracked += 1
        self._handled(int(frame.index), self.pipeline.ball_motions(self.motion_lag_frames), True)
        self._fps_count += 1
        now = time.monotonic()
        if now - self._fps_t >= 1.0:
            self.tracking_fps = self._fps_count / (now - self._fps_t)
            self._fps_count, self._fps_t = 0, now
            if self.status is not None:
                self.status.update(tracking_fps=round(self.tracking_fps, 2))

    def _end(self, meta: ShotMeta, frame: Any = None) -> None:
        if not self._active:
            self._spec = None
            self._table_ready = False
            self.pipeline = self._make_pipeline(*self._pipeline_args)
            if frame is not None:  # the frame loop waits for a table state: none is carried
                self.results.put(TableFailed(int(frame.index), "the shot was not tracked: no table state to carry"))
            self.results.put(ShotFailed(meta, self._failed or "the shot was not tracked"))
            return
        self._active = False
        meta.frames_tracked = self._tracked
        # every frame missing from the shot, wherever it was dropped (the capture ring when the
        # frame loop waits for a slow tracker, this thread's ring otherwise)
        meta.frames_dropped = max(self._gaps, self.ring.dropped - self._dropped_at_start)
        meta.timings["tracked_s"] = self._since_declared(meta)
        shot_pipeline = self.pipeline
        if meta.overrun:  # the motion after a cut: only where the balls are now matters
            self.pipeline = self._make_pipeline(*self._pipeline_args)
            self._carry(shot_pipeline, frame)
            self._spec_stale = self._spec_id
            self._spec = None
            self.results.put(OverrunEnded(meta))
            return
        rolled = True
        if meta.end_reason == "still":  # a shot cut short (stop, camera lost) is kept as it is
            rolled = shot_pipeline.rolled_freely() if hasattr(shot_pipeline, "rolled_freely") else True
            if meta.free_roll_frames is not None and meta.free_roll_frames < FREE_ROLL_FRAMES:
                rolled = False  # the tracker followed a ball, but it never rolled clear of a hand
        first = self._first_frame()
        if first is not None and first + 1 <= meta.end_frame:
            # tracking began a few frames before the detected start: the shot starts where the
            # tracker saw the first ball leave its place, its track on the still frame before
            meta.start_frame = first + 1
            meta.first_tracked_frame = first
        self.pipeline = self._make_pipeline(*self._pipeline_args)
        self._carry(shot_pipeline, frame)
        if not rolled:
            self._spec_stale = self._spec_id
            self._spec = None
            self.results.put(HandMoved(meta))
            return
        # The reconstruction (and its insights) runs on the finisher thread with this shot's
        # pipeline, unless the one taken when the balls stopped covers the same frames; the
        # fresh pipeline starts from where the balls stopped.
        spec = self._spec[0] if self._spec is not None and self._spec[1:] == (meta.end_frame, first) else None
        if spec is None:
            self._spec_stale = self._spec_id
        self._spec = None
        self._finish_jobs.put(("end", shot_pipeline, self.modality, meta, spec))

    def _first_frame(self) -> Optional[int]:
        """The still frame before the shot: before the first ball moved as the tracker saw it
        (``ShotPipeline.motion_onset``) or as the shot detector did, whichever came first (a ball
        the tracker loses at the strike is found leaving late; a cue over the cue ball's spot
        hides from the detector that it left); None when the pipeline cannot tell."""
        if not hasattr(self.pipeline, "motion_onset"):
            return None
        # the stroke sends a cue ball off first (carom: either player's)
        carom = self.modality is not None and self.modality.name == "carom"
        onset = self.pipeline.motion_onset(movers=("white", "yellow") if carom else (CUE_BALL_ID,))
        if onset is None:
            return None
        if self._detected_start is not None:
            onset = min(int(onset), int(self._detected_start))
        return int(onset) - 1

    def _carry(self, shot_pipeline: Any, frame: Any) -> None:
        """The next shot's table state: where the tracker left the balls, checked against a
        detection on ``frame`` (the balls had stopped on it); given to the fresh pipeline and
        sent to the frame loop (``TableFound`` with carried=True)."""
        if frame is None or not hasattr(shot_pipeline, "table_now"):
            self._table_ready = False
            if frame is not None:
                self.results.put(TableFailed(int(frame.index), "the pipeline cannot carry a table state"))
            return
        t0 = time.monotonic()
        carried = shot_pipeline.table_now()
        try:
            found = self.pipeline.prepare(frame.image, geom=carried.geom)
            carried = self._merged(carried, found)
        except ValueError:  # the player hides too much of the table: the tracker's state stands
            pass
        if hasattr(self.pipeline, "without_vanished"):
            carried = self.pipeline.without_vanished(carried, frame.image)
        self.pipeline.state = carried
        self._table_ready = True
        self.results.put(table_found_from(self.pipeline, carried, frame, time.monotonic() - t0, carried=True))

    def _finisher(self) -> None:
        while True:
            job = self._finish_jobs.get()
            if job is None:
                return
            self.finishing_since = time.monotonic()
            try:
                if job[0] == "speculate":
                    self._speculate(job[1], job[2], job[3], job[4])
                elif job[0] == "warm":
                    from appliance.daemon.analysis import resume_partial, warm_up
                    warm_up()
                    # shots a crash or a stop left partial are completed beside, on their own thread
                    self._resuming = threading.Thread(target=self._resume, args=(resume_partial,),
                                                      name=self.name + "-resume", daemon=True)
                    self._resuming.start()
                else:
                    self._finish(*job[1:])
            except Exception:  # one bad shot must not stop the next ones being stored
                log.exception("finishing a shot failed")
                if job[0] == "end":
                    self.results.put(ShotFailed(job[3], "internal error while finishing the shot"))
            finally:
                self.finishing_since = None
                self._finish_jobs.task_done()

    @staticmethod
    def _since_declared(meta: ShotMeta) -> Optional[float]:
        return None if meta.declared_monotonic is None else round(time.monotonic() - meta.declared_monotonic, 4)

    def _speculate(self, pipeline: Any, spec_id: int, end_frame: int, first_frame: Optional[int]) -> None:
        """Reconstruct a copy of the shot's pipeline (taken when the balls stopped) from
        ``first_frame`` to ``end_frame``, unless the balls moved on before the finisher got to it."""
        self._spec_results = {k: v for k, v in self._spec_results.items() if k > spec_id - 2}
        if spec_id <= self._spec_stale:
            return
        try:
            shot = pipeline.finish(last_frame=end_frame, first_frame=first_frame)
        except ValueError:  # the end will reconstruct (and report) it again
            return
        # the analysis starts now, on its own thread: the end finds it done, or nearly
        job = AnalysisJob(self._analyse, shot, pipeline.modality) if self._analyse is not None else None
        self._spec_results[spec_id] = (shot, getattr(pipeline, "smoothed", None), job)

    def _finish(self, pipeline: Any, modality: Modality, meta: ShotMeta, spec_id: Optional[int] = None) -> None:
        meta.timings["finish_started_s"] = self._since_declared(meta)
        done = self._spec_results.pop(spec_id, None) if spec_id is not None else None
        job: Optional[AnalysisJob] = None
        if done is not None:
            shot, smoothed, job = done
            self.speculations_used += 1
        else:
            try:
                shot = pipeline.finish(last_frame=meta.end_frame, first_frame=meta.first_tracked_frame)
            except ValueError as exc:
                self.results.put(ShotFailed(meta, f"reconstruction failed: {exc}"))
                return
            smoothed = getattr(pipeline, "smoothed", None)
        meta.timings["reconstructed_s"] = self._since_declared(meta)
        partial = False
        if self._analyse is not None:
            if job is None:
                job = AnalysisJob(self._analyse, shot, modality)
            # the budget runs from the end decision and holds the save too: the analysis gets
            # what is left of it once the save (as long as the recent ones took) is set aside, so
            # the shot is listed within the budget on a loaded box as well
            spent = 0.0 if meta.declared_monotonic is None else time.monotonic() - meta.declared_monotonic
            if job.wait(max(0.0, self.analysis_budget_s - spent - self.save_estimate_s)):
                shot, smoothed = self._analysed(job, shot, 1)
            else:
                # over budget: the shot is stored now as tracked, with the events among the balls
                # analysed so far, and completed when the analysis ends
                shot, smoothed, partial = mark_analysis(shot, "partial", 1, events=job.events_so_far()), None, True
            meta.timings["analysed_s"] = self._since_declared(meta)
        shot_id = self._save(shot, modality, meta, smoothed)
        if shot_id is None:
            return
        latency = None if meta.declared_monotonic is None else time.monotonic() - meta.declared_monotonic
        if latency is not None:
            self.latencies.append(latency)
        self.shots_saved += 1
        if partial:
            self.shots_partial += 1
            self._analyses.append(job)
        self.results.put(ShotSaved(shot_id, meta, latency, len(shot.balls), partial))
        if partial:
            job.then(lambda j: self._complete(shot_id, j, modality, meta))

    def _modality_of(self, name: str) -> Modality:
        """The configured modality when the name is its, else the preset of that name."""
        if self.modality is not None and self.modality.name == name:
            return self.modality
        from molt_core.table import modality_preset
        return modality_preset(name)

    def _analysed(self, job: AnalysisJob, raw: Any, revision: int) -> Tuple[Any, Any]:
        """(shot, smoothed) from a finished analysis, marked complete (or failed: kept raw)."""
        if job.result is None:
            return mark_analysis(raw, "failed", revision, job.seconds, job.error), None
        shot, smoothed = job.result
        return mark_analysis(shot, "complete", revision, job.seconds), smoothed

    @property
    def save_estimate_s(self) -> float:
        """How long a save takes here now: the longest of the last SAVES_KEPT (X3D, thumbnail,
        shot.json, fsyncs; SAVE_GUESS_S before the first)."""
        return max(self._save_s) if self._save_s else SAVE_GUESS_S

    def _save(self, shot: Any, modality: Modality, meta: ShotMeta, smoothed: Any) -> Optional[str]:
        from appliance.store import StoreError, StoreFullError
        try:
            t0 = time.monotonic()
            shot_id = save_shot(self.store, shot, modality, meta, smoothed)
            self._save_s.append(time.monotonic() - t0)
            return shot_id
        except StoreFullError as exc:
            log.error("shot not stored: %s", exc)
            self.results.put(ShotFailed(meta, str(exc), disk_full=True))
        except (StoreError, OSError, ValueError) as exc:
            log.error("shot not stored: %s", exc)
            self.results.put(ShotFailed(meta, str(exc)))
        return None

    def _complete(self, shot_id: str, job: AnalysisJob, modality: Modality, meta: ShotMeta) -> None:
        """On the analysis' thread: replace the partial shot by the analysed one, in place."""
        from appliance.store import StoreError
        shot, smoothed = self._analysed(job, job.shot, 2)
        try:
            update_shot(self.store, shot_id, shot, modality, meta, smoothed)
        except KeyError:
            log.info("shot %s was deleted before its analysis finished", shot_id)
            return
        except (StoreError, OSError, ValueError) as exc:
            log.error("shot %s stays partial: %s", shot_id, exc)
            return
        self.shots_completed += 1
        log.info("shot %s completed in place (analysis %.2f s)", shot_id, job.seconds or 0.0)
        self.results.put(ShotCompleted(shot_id, shot.extra["analysis"]["state"], job.seconds))
