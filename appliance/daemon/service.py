"""The box's daemon: capture, shot detection, online tracking, the store, HTTP and the panel.

Threads: capture (``appliance.daemon.capture``) -> bounded ring -> the frame loop on the main thread
(``appliance.daemon.frame_loop``: motion, shot detector, pre-roll) -> bounded ring -> the tracking
thread (``appliance.daemon.tracking``: table detection, MOLT, save). uvicorn serves the API on
its own thread; the serial panel has its own. Signals land on the main thread: SIGTERM sends
STOPPING=1, ends a shot in progress (stored if it was tracked), stops everything, exits 0.

Start: before the camera is opened, every kernel is compiled or loaded (appliance.daemon.warmup); the
status says "starting" until then, so the box arms only when no shot can wait for the JIT.

Memory (appliance.daemon.memory): glibc is told to return freed frames at once, and the file
pages the imports and kernel loading touched once are released at start, after table
detections and after saves; the first table state is followed by a dry shot so that loading
kernels (which runs LLVM) happens between shots.

systemd: READY=1 once the HTTP socket is bound and the kernels are warm (a box booted
without its camera serves its stored shots, and boot does not wait on it); the camera is in the
STATUS= line ("waiting for the camera", then "camera ok"). WATCHDOG=1 from the frame loop while
frames arrive (or the camera is being reopened), the tracking thread is not stuck and the HTTP
loop answers its heartbeat. An exception on one frame is caught, counted (``frame_errors`` in the
status and /metrics) and logged; the loop goes on with the next frame.
"""
import logging
import signal
import threading
import time
from pathlib import Path
from typing import Any, Callable, Optional, Tuple

from appliance.config import MoltConfig, build_lens, build_modality, game_for_modality
from appliance.daemon.capture import END_OF_STREAM, CaptureThread, FrameRing
from appliance.daemon.frame_loop import FrameLoop, warm_motion_kernels
from appliance.daemon.memory import release_unused_pages, resident_kb, tune_malloc
from appliance.daemon.sdnotify import Notifier, watchdog_interval_s
from appliance.daemon.tracking import ShotSaved, TableFound, TrackingWorker, WarmedUp
from appliance.errors import MoltError
from appliance.state import Controller, EventBus, Status
from molt_core.table import MODALITIES

log = logging.getLogger(__name__)

FINITE_SCHEMES = ("file", "frames", "bgrdat")
HTTP_STUCK_S = 10.0      # the HTTP event loop not ticking this long (or its thread gone): stuck
FRAME_ERROR_LOG_EVERY = 100  # after the first 5, one traceback per this many per-frame errors
TRACKER_STUCK_S = 20.0   # one frame or one table detection taking longer: the tracker is stuck
FINISH_STUCK_S = 180.0   # one reconstruction (with insights) taking longer: stuck
RESIZE_ACCEPT_S = 2.0
# While the kernels warm up (a cold JIT cache: minutes on the Nano), systemd's start timeout is
# moved on by this much at a time (EXTEND_TIMEOUT_USEC), for at most WARMUP_EXTEND_MAX_S.
WARMUP_EXTEND_S = 120.0
WARMUP_EXTEND_MAX_S = 1800.0


def source_plan(url: str, realtime: Optional[bool]) -> Tuple[bool, bool]:
    """(finite, realtime) for a source URL: files are finite and, unless told otherwise, read as
    fast as they are processed; cameras and endless synthetic tables are live."""
    from appliance.sources import parse_url
    scheme, _, query = parse_url(url)
    finite = scheme in FINITE_SCHEMES or (scheme == "synth" and "shots" in query)
    return finite, (not finite) if realtime is None else bool(realtime)


def default_pipeline_factory(cfg: MoltConfig) -> Callable[..., Any]:
    def make(modality: Any, fps: float, frame_size: Tuple[int, int], corners_px: Any = None) -> Any:
        from appliance.config import TrackerConfig
        from molt_core.pipeline import PipelineOptions, ShotPipeline
        t = cfg.tracker
        defaults = TrackerConfig()
        # Counts and radii set in the file override the modality's scaled values; the defaults
        # leave MoltParams' own scaling alone.
        overrides = tuple(
            (name, getattr(t, name)) for name in ("alpha", "cue_trackers", "other_trackers",
                                                  "cue_exploration_radius_px", "other_exploration_radius_px")
            if getattr(t, name) != getattr(defaults, name))
        opts = PipelineOptions(lens=build_lens(cfg.lens), paper_faithful=t.paper_faithful, seed=t.seed,
                               corners_px=tuple(map(tuple, corners_px)) if corners_px else None,
                               tracker=overrides if overrides and not t.paper_faithful else None,
                               insights=False,  # the tracking worker analyses (appliance.daemon.analysis)
                               # the safety net (molt_core.tracker.net) is off live for now: a lost ball put
                               # back on a detection mid-shot ends the live shot early (independent
                               # blackball hard session02: third shot at 289, truth 309); offline on
                               safety_net=False)
        return ShotPipeline(modality, fps, frame_size, opts)
    return make


class ListenError(MoltError):
    """The HTTP port cannot be bound (often a previous instance still closing): exit 1, so that
    systemd's Restart=on-failure tries again, unlike a configuration error (exit 2)."""

    exit_code = 1


class DaemonController(Controller):
    """Operator actions (admin API, panel) acting on the running daemon."""

    def __init__(self, daemon: "Daemon") -> None:
        super().__init__(daemon.store, daemon.status)
        self._daemon = daemon

    def set_modality(self, name: str) -> None:
        if name not in MODALITIES:
            raise ValueError(f"unknown modality {name!r}; allowed: {', '.join(MODALITIES)}")
        self._daemon.request_modality(name)

    def refind_baize(self) -> None:
        self._daemon.request_refind()


class Daemon:
    """``Daemon(cfg).run()`` until SIGTERM (or the end of a finite source with ``exit_at_end``).

    cfg: the validated config (flags already applied). notifier: sd_notify sender (default from
    $NOTIFY_SOCKET). open_source(url, realtime) and make_pipeline: injectable for tests.
    warm_up: what runs before the camera opens (default: ``appliance.daemon.warmup.warm_kernels`` for
    this config; with an injected make_pipeline, the motion meter's kernels only).
    """

    def __init__(self, cfg: MoltConfig, notifier: Optional[Notifier] = None,
                 open_source: Optional[Callable[..., Any]] = None, make_pipeline: Optional[Callable[..., Any]] = None,
                 exit_at_end: bool = False, install_signals: bool = True, serve_http: bool = True,
                 http_port: Optional[int] = None, analyse: Optional[Callable[..., Any]] = None,
                 warm_up: Optional[Callable[[], Any]] = None) -> None:
        from appliance.store import ShotStore
        tune_malloc()
        self.memory_releases = 0
        self._capture_dropped_seen = 0
        self.cfg = cfg
        self.modality = build_modality(cfg.game)
        self.url = cfg.source.url or f"synth:{cfg.game.modality}"
        self.finite, self.realtime = source_plan(self.url, cfg.source.realtime)
        self.lossless = self.finite and not self.realtime
        self.notifier = notifier or Notifier()
        self.exit_at_end = exit_at_end
        self.install_signals = install_signals
        self.serve_http = serve_http
        self.http_port = cfg.http.port if http_port is None else int(http_port)
        self.bus = EventBus()
        self.status = Status(self.bus, state="starting", modality=self.modality.name, source=self.url,
                             last_error=None)
        state_dir = Path(cfg.store.state_dir)
        self.store = ShotStore(state_dir, max_shots=cfg.store.max_shots, max_bytes=cfg.store.max_bytes,
                               min_free_bytes=cfg.store.min_free_bytes)
        self.controller = DaemonController(self)
        self._open_source = open_source
        self._warm_up = warm_up
        self._default_pipeline = make_pipeline is None
        self.warmup_report: Any = None
        if analyse is None and make_pipeline is None and cfg.shot.insights:
            # the default pipelines reconstruct only; the shot analysis runs beside, on a budget
            from appliance.daemon.analysis import analyse
        self.tracker = TrackingWorker(make_pipeline or default_pipeline_factory(cfg), self.store,
                                      cfg.shot.tracking_ring_frames, self.lossless, self.status,
                                      analyse=analyse, analysis_budget_s=cfg.shot.analysis_budget_s)
        self.ring = FrameRing(cfg.source.capture_ring_frames, block_when_full=self.lossless)
        self.capture = CaptureThread(self._open, self.ring, finite=self.finite, status=self.status,
                                     backoff_max_s=cfg.source.reopen_backoff_max_s)
        self.loop: Optional[FrameLoop] = None
        self.http: Any = None
        self.panel: Any = None
        self._stop = threading.Event()
        self.stop_reason: Optional[str] = None
        self._pending_modality: Optional[str] = None
        self._refind = False
        self._lock = threading.Lock()
        self._index_offset = 0
        self._last_raw_index: Optional[int] = None
        self._last_frame_t: Optional[float] = None
        self._odd_size: Optional[Tuple[int, int]] = None
        self._odd_since: Optional[float] = None
        self.wrong_size_frames = 0
        self._stalled = False
        self.ended = False
        self.ready = False          # the camera delivered a frame
        self.notified_ready = False  # READY=1 sent (HTTP bound)
        self.frame_errors = 0
        self._wd_interval = watchdog_interval_s()
        self._wd_last = 0.0
        self.watchdog_pings = 0

    # -- wiring ------------------------------------------------------------------------------

    def _open(self) -> Any:
        if self._open_source is not None:
            return self._open_source(self.url, self.realtime)
        from appliance.sources import open_source
        return open_source(self.url, realtime=self.realtime, config=self.cfg.source)

    def request_stop(self, reason: str = "stop requested") -> None:
        if not self._stop.is_set():
            self.stop_reason = reason
            self._stop.set()

    def request_modality(self, name: str) -> None:
        with self._lock:
            self._pending_modality = name

    def request_refind(self) -> None:
        with self._lock:
            self._refind = True

    @property
    def http_url(self) -> Optional[str]:
        return None if self.http is None else self.http.url

    def _start_http(self) -> None:
        from appliance.http import create_app
        from appliance.http.server import ServerThread
        app = create_app(self.store, self.status, self.cfg, controller=self.controller, bus=self.bus)
        try:
            self.http = ServerThread(app, host=self.cfg.http.host, port=self.http_port).start()
        except OSError as exc:
            raise ListenError(f"http: {exc.strerror or exc} (set [http] host/port or --listen)") from None
        log.info("serving the viewer on %s", self.http.url)

    def _start_panel(self) -> None:
        if not self.cfg.panel.port:
            return
        from appliance.panel import Panel
        try:
            self.panel = Panel(self.cfg.panel.port, self.cfg.panel.baud, self.controller, self.bus, self.status,
                               reopen_backoff_max_s=self.cfg.panel.reopen_backoff_max_s).start()
        except ValueError as exc:
            raise MoltError(f"panel.port: {exc}") from None

    # -- the main thread ---------------------------------------------------------------------------

    def run(self) -> int:
        """Run until stopped; returns the process exit code (0 on a clean stop)."""
        old = {}
        if self.install_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGTERM, signal.SIGINT):
                old[sig] = signal.signal(sig, lambda s, f: self.request_stop(signal.Signals(s).name))
        try:
            if self.serve_http:
                self._start_http()
            if not self._warm_kernels():
                return 0
            release_unused_pages()  # what the imports touched once (LLVM's initialisers)
            self.notifier.ready(f"serving {self.http_url or '(no HTTP)'}; waiting for the camera ({self.url})")
            self.notified_ready = True
            self.tracker.start()
            self.capture.start()
            self._start_panel()
            self._loop()
            return 0
        finally:
            self._shutdown()
            for sig, handler in old.items():
                signal.signal(sig, handler)

    def _warm_kernels(self) -> bool:
        """Compile or load every kernel before the camera opens (appliance.daemon.warmup), then say
        "idle". False if stopped meanwhile. A failed warm-up is logged and the box starts."""
        from appliance.daemon.warmup import daemon_warm_up, run_until_warm
        self.notifier.status(f"starting: preparing the tracker; serving {self.http_url or '(no HTTP)'}")
        if self._warm_up is not None:
            fn = self._warm_up
        elif self._default_pipeline:
            fn = daemon_warm_up(self.cfg, self.url)
        else:
            fn = lambda: warm_motion_kernels(self.cfg, self.modality)  # noqa: E731
        t0 = time.monotonic()
        extended = [-WARMUP_EXTEND_S]

        def extend(waited_s: float) -> None:
            if waited_s - extended[0] >= WARMUP_EXTEND_S / 2 and waited_s < WARMUP_EXTEND_MAX_S:
                extended[0] = waited_s
                self.notifier.notify(f"EXTEND_TIMEOUT_USEC={int(WARMUP_EXTEND_S * 1e6)}")

        finished, self.warmup_report = run_until_warm(fn, self._stop, on_wait=extend)
        if not finished:
            log.info("stopped while warming up")
            return False
        if hasattr(self.warmup_report, "summary"):
            log.info("warm-up: %s", self.warmup_report.summary())
            if not self.warmup_report.failures:
                self.tracker.warmed = True  # no dry shot needed after the first table state
        log.info("warm after %.1f s: shots are recorded from now on", time.monotonic() - t0)
        self.status.update(state="idle")
        return True

    def _loop(self) -> None:
        while not self._stop.is_set():
            item = self.ring.get(timeout=0.1)
            now = time.monotonic()
            self._drain_results()
            if self.loop is not None:
                self.loop.poll()
            self._apply_requests()
            if item is END_OF_STREAM:
                self._end_of_stream()
                if self.exit_at_end:
                    self._wait_tracker_idle(60.0)
                    self._drain_results()
                    self.stop_reason = "end of stream"
                    return
            elif item is not None:
                try:
                    self._on_frame(item, now)
                except Exception:  # one bad frame must not end the process (and the shot in progress)
                    self._frame_error(item)
                if self.ring.dropped != self._capture_dropped_seen:
                    log.warning("capture ring full: %d frames dropped so far (the frame loop fell %.2f s behind the "
                                "camera at frame %d)", self.ring.dropped, now - float(getattr(item, "t_monotonic", now)),
                                int(item.index))
                    self._capture_dropped_seen = self.ring.dropped
            else:
                self._check_stall(now)
            self._watchdog(now)

    def _frame_error(self, frame: Any) -> None:
        self.frame_errors += 1
        n = self.frame_errors
        self.status.update(frame_errors=n)
        if n <= 5 or n % FRAME_ERROR_LOG_EVERY == 0:
            log.exception("frame %s: the frame loop failed on it (%d such frames so far); going on",
                          getattr(frame, "index", "?"), n)

    def _on_frame(self, frame: Any, now: float) -> None:
        img = frame.image
        size = (int(img.shape[1]), int(img.shape[0]))
        if self.loop is not None and size != self.loop.frame_size:
            if not self._accept_new_size(size, now):
                return
        if self.loop is None:
            fps = float(getattr(self.capture.source, "fps", 0.0) or self.cfg.source.fps)
            self.loop = FrameLoop(self.cfg, self.modality, fps, size, self.tracker, self.status, self.bus, self.url)
            self.loop.wait_for_tracker = self.lossless
            log.info("first frame: %dx%d at %.1f fps from %s", size[0], size[1], fps, self.url)
        self._odd_size = None
        raw = int(frame.index)
        if self._last_raw_index is not None and raw + self._index_offset <= self.loop.last_index:
            # a source reopened by us starts counting again: keep indices increasing
            self._index_offset = self.loop.last_index + 1 - raw
        self._last_raw_index = raw
        if self._index_offset:
            frame = type(frame)(raw + self._index_offset, frame.t_monotonic, img)
        self._last_frame_t = now
        if self._stalled:
            self._stalled = False
            self.status.update(camera_connected=True)
            log.info("frames again after a stall")
        self.loop.on_frame(frame)
        if self.lossless and self.loop.table_pending is not None:
            self._await_table()
        if not self.ready:
            self.ready = True
            self.notifier.status(f"camera ok ({size[0]}x{size[1]}); serving {self.http_url or '(no HTTP)'}")
        if self.loop.frames_seen % 20 == 0:
            self.status.update(frames_dropped=self.ring.dropped + self.tracker.ring.dropped,
                               frames_dropped_capture=self.ring.dropped, frames_dropped_tracking=self.tracker.ring.dropped,
                               tracking_backlog=len(self.tracker.ring))

    def _accept_new_size(self, size: Tuple[int, int], now: float) -> bool:
        """Frames of another size are dropped; a size that persists is taken as a new camera mode."""
        self.wrong_size_frames += 1
        if self._odd_size != size:
            self._odd_size, self._odd_since = size, now
            log.warning("frame of %dx%d while the table was set up for %dx%d: dropped", size[0], size[1],
                        *self.loop.frame_size)
            return False
        if now - (self._odd_since or now) < RESIZE_ACCEPT_S:
            return False
        log.warning("the camera now delivers %dx%d: setting the table up again", *size)
        self.loop.end_now("camera_lost")
        self.loop = None
        return True

    def _end_of_stream(self) -> None:
        if self.ended:
            return
        self.ended = True
        if self.loop is not None:
            self.loop.end_now("end_of_stream")
        # Nothing more will come: let the last shot be stored before saying the box is idle.
        self._wait_tracker_idle(120.0, stoppable=True)
        self._drain_results()
        self.status.update(camera_connected=False, state="idle")
        self.notifier.status(f"source {self.url} ended; serving {self.http_url or '(no HTTP)'}")
        log.info("source %s ended", self.url)

    def _camera_connected(self) -> bool:
        src = self.capture.source
        stats = getattr(src, "stats", None)
        if callable(stats):
            try:
                return bool(stats().get("connected", self.capture.connected))
            except Exception:  # a stats() failure must not stop the frame loop
                return self.capture.connected
        return self.capture.connected

    def _check_stall(self, now: float) -> None:
        if self.ended or self._last_frame_t is None:
            return
        stalled = now - self._last_frame_t > self.cfg.source.stall_timeout_s
        if stalled and not self._stalled:
            log.warning("no frame for %.1f s: camera stalled", now - self._last_frame_t)
            self._stalled = True
            self.status.update(camera_connected=False)
        if stalled and self.loop is not None and self.loop.in_shot:
            log.warning("camera lost during a shot: storing what was tracked")
            self.loop.end_now("camera_lost")
            self.loop.meter.reset_history()

    def _watchdog(self, now: float) -> None:
        if self._wd_interval is None or not self.notified_ready or now - self._wd_last < min(self._wd_interval, 5.0):
            return
        frames_flowing = self._last_frame_t is not None and now - self._last_frame_t <= self.cfg.source.stall_timeout_s
        reopening = not self._camera_connected() and now - self.capture.last_alive < 60.0 or self.ended
        busy = self.tracker.busy_since
        fin = self.tracker.finishing_since
        tracker_ok = (self.tracker.is_alive() and (busy is None or now - busy < TRACKER_STUCK_S)
                      and (fin is None or now - fin < FINISH_STUCK_S))
        http_ok = self.http is None or self.http.answering(HTTP_STUCK_S)
        waiting = not self.ready and self.capture.is_alive() and now - self.capture.last_alive < 60.0
        if (frames_flowing or reopening or waiting) and tracker_ok and http_ok:
            if self.notifier.watchdog():
                self.watchdog_pings += 1
            self._wd_last = now

    def _await_table(self) -> None:
        """Lossless playback behaves like an infinitely fast box: the next frame waits for the
        table detection asked for on this one (a live camera never waits)."""
        while not self._stop.is_set() and self.loop is not None and self.loop.table_pending is not None:
            if not self.tracker.is_alive():
                return
            try:
                result = self.tracker.results.get(timeout=0.2)
            except Exception:
                self._watchdog(time.monotonic())
                continue
            self.loop.on_result(result)

    def _drain_results(self) -> None:
        while True:
            try:
                result = self.tracker.results.get_nowait()
            except Exception:
                return
            if self.loop is not None:
                self.loop.on_result(result)
            if isinstance(result, (TableFound, ShotSaved, WarmedUp)):
                self._release_memory()

    def _release_memory(self) -> None:
        """After a table detection or a save (the kernels they need are loaded by then): give
        the kernel back what the box holds but does not use (appliance.daemon.memory)."""
        freed = release_unused_pages()
        self.memory_releases += 1
        if self.memory_releases <= 2:
            log.info("released %d MB of file pages no longer used (%d mappings); resident now %s",
                     freed["file_kb"] // 1024, freed["mappings"],
                     {k: v // 1024 for k, v in resident_kb().items() if k != "VmHWM"})

    def _apply_requests(self) -> None:
        if self.loop is None or self.loop.in_shot:
            return
        with self._lock:
            name, self._pending_modality = self._pending_modality, None
            refind, self._refind = self._refind, False
        if name is not None and name != self.modality.name:
            self.modality = build_modality(game_for_modality(self.cfg.game, name))
            fps, size = self.loop.fps, self.loop.frame_size
            self.loop = FrameLoop(self.cfg, self.modality, fps, size, self.tracker, self.status, self.bus, self.url)
            self.loop.wait_for_tracker = self.lossless
            self.status.update(modality=name)
            log.info("modality switched to %s for the next shot", name)
        if refind:
            self.loop.invalidate_table(refind=True)

    def _wait_tracker_idle(self, timeout_s: float, stoppable: bool = False) -> bool:
        """Wait until the tracking and finisher threads have nothing left (seen idle twice in a
        row: a message just taken off the ring is not marked busy yet)."""
        deadline = time.monotonic() + timeout_s
        seen = 0
        while time.monotonic() < deadline and not (stoppable and self._stop.is_set()):
            if not self.tracker.is_alive():
                return True
            seen = seen + 1 if self.tracker.idle else 0
            if seen >= 3:
                return True
            self._watchdog(time.monotonic())
            time.sleep(0.03)
        return False

    def _shutdown(self) -> None:
        self.notifier.stopping(f"stopping ({self.stop_reason or 'exit'})")
        log.info("stopping: %s", self.stop_reason or "exit")
        self.capture.stop()
        if self.loop is not None and self.loop.in_shot:
            self.loop.end_now("stopped")
        if self.tracker.is_alive():
            if not self._wait_tracker_idle(20.0):
                log.warning("the tracking thread did not finish within 20 s")
            self._drain_results()
            self.tracker.stop()
            self.tracker.join(5.0)
        if self.capture.ident is not None:
            self.capture.join(5.0)
        if self.panel is not None:
            try:
                self.panel.stop()
            except Exception:  # the port may already be gone
                log.debug("panel stop failed", exc_info=True)
        if self.http is not None:
            try:
                self.http.stop()
            except RuntimeError as exc:
                log.warning("%s", exc)
        self.store.close()
