"""The tracking thread: table detection between shots, MOLT during them, the save at the end.

The frame loop talks to it through one bounded ``FrameRing``: control messages (configure,
detect the table, start, end, abort) are never dropped; frames are, oldest first, when tracking
falls behind a live camera (counted per shot in the quality block). The heavy numeric work runs
in Numba kernels compiled with ``nogil=True``, so capture, the frame loop and HTTP keep running.

At the end of a shot its pipeline goes to a second, finisher thread (reconstruction, insights,
the save), and a fresh pipeline takes the next table detection, so a slow reconstruction never
makes the box miss the next strike. Results come back on ``results`` (a queue the frame loop polls): ``TableState`` after a table
detection, ``TableFailed``, ``ShotSaved`` or ``ShotFailed``.
"""
import copy
import logging
import queue
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, List, Optional, Tuple

import numpy as np

from appliance.capture import FrameRing
from appliance.shot_record import ShotMeta, save_shot
from molt_core.geometry import BaizeGeometry
from molt_core.table import Modality

log = logging.getLogger(__name__)


@dataclass
class TableState:
    """The settled table found on one still frame: the baize and every ball (source pixels)."""

    frame_index: int
    image: np.ndarray
    geometry: BaizeGeometry
    balls: List[Tuple[str, str, float, float, float]]  # (id, colour, x_px, y_px, radius_px)
    seconds: float = 0.0


@dataclass
class TableFailed:
    frame_index: int
    reason: str


@dataclass
class ShotSaved:
    shot_id: str
    meta: ShotMeta
    latency_s: Optional[float]  # from the end decision to the store listing it
    n_balls: int = 0


@dataclass
class WarmedUp:
    """The first table state was also run through a still dry shot (kernels loaded)."""

    seconds: float


@dataclass
class ShotFailed:
    meta: Optional[ShotMeta]
    reason: str
    disk_full: bool = False


@dataclass
class _Configure:
    modality: Modality
    fps: float
    frame_size: Tuple[int, int]
    corners_px: Optional[Any] = None


@dataclass
class _Table:
    frame: Any
    refind_baize: bool = False


@dataclass
class _Start:
    frames: List[Any] = field(default_factory=list)


@dataclass
class _End:
    meta: ShotMeta


@dataclass
class _Abort:
    reason: str


@dataclass
class _Settling:
    """Every ball looks still: the shot probably ends here (if the balls stay still)."""


def table_state_from(pipeline: Any, prepared: Any, frame: Any, seconds: float) -> TableState:
    """Read the baize and balls a ``ShotPipeline.prepare`` found (its return value or attributes)."""
    src = prepared if prepared is not None else pipeline
    geom = None
    for name in ("geometry", "geom", "baize"):
        geom = getattr(src, name, None) or getattr(pipeline, name, None)
        if isinstance(geom, BaizeGeometry):
            break
    if not isinstance(geom, BaizeGeometry):
        raise RuntimeError("ShotPipeline.prepare gave no BaizeGeometry (looked for geometry/geom/baize)")
    balls = getattr(src, "balls", None)
    if balls is None:
        balls = getattr(pipeline, "balls", None)
    if balls is None:
        raise RuntimeError("ShotPipeline.prepare gave no balls")
    lens = getattr(pipeline, "lens", None)
    if lens is not None:  # the pipeline works in undistorted pixels; the frame loop in source pixels
        geom = BaizeGeometry(tuple(map(tuple, lens.distort_points(geom.corners()).tolist())), geom.size_mm,
                             geom.confidence)
    out = []
    for b in balls:
        if isinstance(b, (tuple, list)):
            bid, colour, x, y, r = b[:5]
        else:
            bid, colour = getattr(b, "id", "?"), getattr(b, "colour", "?")
            x, y, r = b.x_px, b.y_px, b.radius_px
        if lens is not None:
            x, y = lens.distort_points(np.array([[x, y]], np.float64))[0]
        out.append((str(bid), str(colour), float(x), float(y), float(r)))
    return TableState(int(frame.index), frame.image, geom, out, seconds)


class TrackingWorker(threading.Thread):
    """Owns the ShotPipeline; driven by messages from the frame loop (see module docstring).

    make_pipeline(modality, fps, frame_size, corners_px) -> a ShotPipeline. store: the ShotStore.
    lossless: the ring makes the frame loop wait instead of dropping (finite file sources).
    """

    def __init__(self, make_pipeline: Callable[..., Any], store: Any, ring_frames: int = 64, lossless: bool = False,
                 status: Any = None, name: str = "molt-tracking") -> None:
        super().__init__(name=name, daemon=True)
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
        self._dropped_at_start = 0
        self._last_index = -1
        self._fps_count = 0
        self._fps_t = time.monotonic()
        self.tracking_fps = 0.0
        self.shots_saved = 0
        self.latencies: List[float] = []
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
        self._finish_thread = threading.Thread(target=self._finisher, name=name + "-finish", daemon=True)

    # -- the frame loop's side ---------------------------------------------------------------

    def configure(self, modality: Modality, fps: float, frame_size: Tuple[int, int], corners_px: Any = None) -> None:
        self.ring.put(_Configure(modality, fps, tuple(frame_size), corners_px), droppable=False)

    def request_table(self, frame: Any, refind_baize: bool = False) -> None:
        self.ring.put(_Table(frame, refind_baize), droppable=False)

    def start_shot(self, frames: List[Any]) -> None:
        """frames: the reset frame (last still one) first, then any later frames already seen."""
        self.ring.put(_Start(list(frames)), droppable=False)

    def feed(self, frame: Any) -> bool:
        """A frame of the shot in progress; may drop the oldest queued frame when behind."""
        return self.ring.put(frame, droppable=True, timeout=None)

    def settling(self) -> None:
        """Every ball has just stopped: reconstruct the shot so far while the box waits for the
        still time to pass. If no frame is fed before ``end_shot``, that reconstruction is the
        shot's (the same frames went into it), so only the save remains when the end is declared."""
        self.ring.put(_Settling(), droppable=False)

    def end_shot(self, meta: ShotMeta) -> None:
        self.ring.put(_End(meta), droppable=False)

    def abort_shot(self, reason: str) -> None:
        self.ring.put(_Abort(reason), droppable=False)

    def stop(self) -> None:
        self.ring.close()
        self._finish_jobs.put(None)

    @property
    def idle(self) -> bool:
        return (len(self.ring) == 0 and self.busy_since is None and self.finishing_since is None
                and self._finish_jobs.unfinished_tasks == 0)

    def start(self) -> None:
        super().start()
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
            self._start(item.frames)
        elif isinstance(item, _End):
            self._end(item.meta)
        elif isinstance(item, _Settling):
            if self._active and self._tracked:
                self._spec_id += 1
                self._spec = (self._spec_id, self._tracked)
                self.speculations += 1
                self._finish_jobs.put(("speculate", copy.deepcopy(self.pipeline), self._spec_id))
        elif isinstance(item, _Abort):
            if self._active:
                log.info("shot discarded: %s", item.reason)
            self._active = False
            self._spec_stale = self._spec_id
            self._spec = None
            self._table_ready = False
        else:
            self._feed(item)

    def _prepare(self, item: _Table) -> None:
        if self.pipeline is None:
            self.results.put(TableFailed(int(item.frame.index), "not configured"))
            return
        t0 = time.monotonic()
        try:
            if item.refind_baize and hasattr(self.pipeline, "refind_baize"):
                self.pipeline.refind_baize()
            prepared = self.pipeline.prepare(item.frame.image)
            state = table_state_from(self.pipeline, prepared, item.frame, time.monotonic() - t0)
        except ValueError as exc:  # BaizeNotFound, TooFewBalls: the table is not ready (yet)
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
            return
        if self.pipeline is None or not self._table_ready:
            self._active, self._failed = False, "no table state when the shot started"
            return
        first = frames[0]
        self._refresh_table(first)
        try:
            self.pipeline.start(first.image, int(first.index))
        except ValueError as exc:
            self._active, self._failed = False, f"cannot start tracking: {exc}"
            return
        self._table_ready = False  # a pipeline is prepared for one shot
        self._active = True
        self._fps_count, self._fps_t = 0, time.monotonic()
        self._last_index = int(first.index)
        self._tracked = 1
        for f in frames[1:]:
            self._feed(f)

    def _refresh_table(self, frame: Any) -> None:
        """Detect the balls again on the last still frame before the strike.

        Balls put on the table since the settled state (a re-spotted colour, the cue ball after
        a foul) are then tracked too. The player is usually over the table by then, so the
        fresher state is taken only when it sees at least as many balls as the settled one.
        """
        old = getattr(self.pipeline, "state", None)
        try:
            new = self.pipeline.prepare(frame.image)
        except ValueError:
            new = None
        if old is not None and (new is None or len(new.balls) < len(old.balls)):
            self.pipeline.state = old

    def _feed(self, frame: Any) -> None:
        if not self._active:
            return
        if int(frame.index) <= self._last_index:
            return
        try:
            self.pipeline.feed(frame.image, int(frame.index))
        except ValueError as exc:
            log.warning("tracking failed at frame %d: %s", frame.index, exc)
            self._active, self._failed = False, f"tracking failed at frame {frame.index}: {exc}"
            return
        self._last_index = int(frame.index)
        self._tracked += 1
        if self._spec is not None:  # the balls moved on: a reconstruction taken while they looked still is stale
            self._spec_stale = self._spec[0]
            self._spec = None
        self._fps_count += 1
        now = time.monotonic()
        if now - self._fps_t >= 1.0:
            self.tracking_fps = self._fps_count / (now - self._fps_t)
            self._fps_count, self._fps_t = 0, now
            if self.status is not None:
                self.status.update(tracking_fps=round(self.tracking_fps, 2))

    def _end(self, meta: ShotMeta) -> None:
        if not self._active:
            self.results.put(ShotFailed(meta, self._failed or "the shot was not tracked"))
            return
        self._active = False
        meta.frames_tracked = self._tracked
        meta.frames_dropped = self.ring.dropped - self._dropped_at_start
        meta.timings["tracked_s"] = self._since_declared(meta)
        # The reconstruction (and its insights) runs on the finisher thread with this shot's
        # pipeline, unless the one taken when the balls stopped covers the same frames; a fresh
        # pipeline detects the table for the next shot meanwhile.
        spec = self._spec[0] if self._spec is not None and self._spec[1] == self._tracked else None
        self._spec = None
        self._finish_jobs.put(("end", self.pipeline, self.modality, meta, spec))
        self.pipeline = self._make_pipeline(*self._pipeline_args)

    def _finisher(self) -> None:
        while True:
            job = self._finish_jobs.get()
            if job is None:
                return
            self.finishing_since = time.monotonic()
            try:
                if job[0] == "speculate":
                    self._speculate(job[1], job[2])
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

    def _speculate(self, pipeline: Any, spec_id: int) -> None:
        """Reconstruct a copy of the shot's pipeline (taken when the balls stopped), unless the
        balls moved on before the finisher got to it."""
        self._spec_results = {k: v for k, v in self._spec_results.items() if k > spec_id - 2}
        if spec_id <= self._spec_stale:
            return
        try:
            shot = pipeline.finish()
        except ValueError:  # the end will reconstruct (and report) it again
            return
        self._spec_results[spec_id] = (shot, getattr(pipeline, "smoothed", None))

    def _finish(self, pipeline: Any, modality: Modality, meta: ShotMeta, spec_id: Optional[int] = None) -> None:
        meta.timings["finish_started_s"] = self._since_declared(meta)
        done = self._spec_results.pop(spec_id, None) if spec_id is not None else None
        if done is not None:
            shot, smoothed = done
            self.speculations_used += 1
        else:
            try:
                shot = pipeline.finish()
            except ValueError as exc:
                self.results.put(ShotFailed(meta, f"reconstruction failed: {exc}"))
                return
            smoothed = getattr(pipeline, "smoothed", None)
        meta.timings["reconstructed_s"] = self._since_declared(meta)
        from appliance.store import StoreError, StoreFullError
        try:
            shot_id = save_shot(self.store, shot, modality, meta, smoothed)
        except StoreFullError as exc:
            log.error("shot not stored: %s", exc)
            self.results.put(ShotFailed(meta, str(exc), disk_full=True))
            return
        except (StoreError, OSError, ValueError) as exc:
            log.error("shot not stored: %s", exc)
            self.results.put(ShotFailed(meta, str(exc)))
            return
        latency = None if meta.declared_monotonic is None else time.monotonic() - meta.declared_monotonic
        if latency is not None:
            self.latencies.append(latency)
        self.shots_saved += 1
        self.results.put(ShotSaved(shot_id, meta, latency, len(shot.balls)))
