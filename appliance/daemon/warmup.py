"""The JIT warm-up: every Numba kernel the daemon uses, compiled (or loaded from the cache) before
the box arms, so that no shot waits for LLVM.

``warm_kernels(cfg)`` drives the daemon's own code on a small drawn table (``tracker.bench``'s disc
renderer, no simulator): the motion meter; then, for the shipped and the paper-faithful tracker,
a ShotPipeline through prepare (baize, detection, identification), start, a short shot in which
balls roll fast (motion streaks, exposure), bounce off a cushion, meet, one drops into a pocket
and one is hidden under an arm, and finish (repeats, fit); then the save path (shot record, X3D,
thumbnail) without a store; then the shot analysis (``appliance.daemon.analysis.warm_up``: smoothing,
events, figures) when the config has insights on. Kernels compile for argument types, not
sizes, so the small shot compiles what a real one runs.

``kernel_stats()`` lists every loaded kernel of molt_core and appliance with its compiled
signatures and cache misses (compilations in this process): ``molt warmup`` reports it, and the
tests use it to show that a shot after the warm-up compiles nothing.

Run by ``make install``, by ``deploy/install.sh`` (as the service user, with the unit's
NUMBA_CACHE_DIR) and by the daemon at start, before the camera is opened.
"""
import logging
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

log = logging.getLogger(__name__)

TRACKER_MODES = ("shipped", "paper")
KERNEL_PACKAGES = ("molt_core", "appliance")
WARM_FRAME_SIZE = (640, 480)  # the camera's: detection scales with it (ball radius in px)
WARM_FPS = 20.0


@dataclass
class KernelStat:
    """One Numba dispatcher: where it lives, its compiled signatures and this process's compilations."""

    name: str
    signatures: int
    cache_hits: int
    cache_misses: int


@dataclass
class WarmupReport:
    """What ``warm_kernels`` did. seconds per step; kernels: the dispatchers with a signature
    after it; compiled: the signatures compiled (not found in the cache) during it."""

    seconds: float = 0.0
    steps: Dict[str, float] = field(default_factory=dict)
    kernels: int = 0
    compiled: int = 0
    loaded: int = 0
    failures: List[str] = field(default_factory=list)
    # per kernel, the signatures loaded or compiled in this process when the warm-up ended: a
    # kernel whose count grows later was first needed after the box armed
    loads: Dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        steps = ", ".join(f"{k} {v:.1f}" for k, v in self.steps.items())
        out = (f"ready in {self.seconds:.1f} s: {self.compiled} kernel signatures compiled, {self.loaded} loaded "
               f"from the cache, {self.kernels} kernels callable (s per step: {steps})")
        if self.failures:
            out += "; failed: " + "; ".join(self.failures)
        return out


def _dispatchers() -> Dict[str, Any]:
    """Every Numba dispatcher defined in a loaded module of KERNEL_PACKAGES, by 'module.name'."""
    from numba.core.dispatcher import Dispatcher
    seen: Dict[int, str] = {}
    out: Dict[str, Any] = {}
    for modname, mod in list(sys.modules.items()):
        if mod is None or modname.split(".")[0] not in KERNEL_PACKAGES:
            continue
        for attr, obj in list(vars(mod).items()):
            if not isinstance(obj, Dispatcher) or id(obj) in seen:
                continue
            home = getattr(obj.py_func, "__module__", modname)
            if home != modname and home in sys.modules:
                continue  # imported here; listed under the module that defines it
            seen[id(obj)] = f"{home}.{obj.py_func.__name__}"
            out[seen[id(obj)]] = obj
    return out


def kernel_stats() -> Dict[str, KernelStat]:
    """Every loaded molt kernel: signatures compiled or loaded, cache hits and misses so far."""
    out = {}
    for name, d in sorted(_dispatchers().items()):
        st = d.stats
        out[name] = KernelStat(name, len(d.signatures), sum(st.cache_hits.values()), sum(st.cache_misses.values()))
    return out


def _warm_scene(modality: Any, n_frames: int = 14) -> Tuple[List[np.ndarray], Any]:
    """A drawn shot: three still frames, then the cue ball fast across the table into a pocket
    (or a cushion), a second ball hit, a third under an arm (a box over the table) for some
    frames. Returns (frames, the disc renderer)."""
    from molt_core.tracker.bench import DiscRenderer
    ren = DiscRenderer(modality, WARM_FRAME_SIZE)
    m = ren.m
    rng = np.random.default_rng(7)
    n = len(m.balls)  # a grid over the baize, one ball a cell
    cols = int(np.ceil(np.sqrt(n * m.table.length_mm / m.table.width_mm)))
    rows = int(np.ceil(n / cols))
    pos = ren.geom.mm_to_px(np.asarray([((k % cols + 0.5) / cols * m.table.length_mm,
                                         (k // cols + 0.5) / rows * m.table.width_mm) for k in range(n)]))
    ids = [b.id for b in m.balls]
    colours = [b.colour for b in m.balls]
    radii = np.array([ren.radius_px(b) for b in ids])
    cue = ids.index("white") if "white" in ids else 0
    other = (cue + 1) % len(ids)
    hidden = (cue + 2) % len(ids)
    pockets = [ren.geom.mm_to_px(np.asarray([p.centre_mm]))[0] for p in m.table.pockets()]
    target = pockets[0] if pockets else ren.geom.corners()[0]
    start = pos[cue].copy()
    frames = []
    for f in range(n_frames):
        t = max(0, f - 3)
        samples = []
        for s in (-0.25, 0.0, 0.25):  # motion blur: the exposure's sub-samples
            p = pos.copy()
            u = min(1.0, (t + s) / 6.0) if t > 0 else 0.0
            p[cue] = start + (target - start) * max(0.0, u)
            if t > 2:
                p[other] = pos[other] + (t - 2 + s) * np.array([9.0, -4.0])
            samples.append([(p[k, 0], p[k, 1], radii[k], colours[k]) for k in range(len(ids))
                            if not (k == cue and u >= 1.0)])
        boxes = []
        if 5 <= f <= 9:
            x, y = pos[hidden]
            r = 3 * radii[hidden]
            boxes.append((max(0, int(x - r)), max(0, int(y - r)), int(x + 40), int(y + r), (60, 90, 150)))
        frames.append(ren.frame(samples, rng, boxes=boxes))
    return frames, ren


def _warm_pipeline(make_pipeline: Any, modality: Any, frames: Sequence[np.ndarray]) -> Any:
    from appliance.store.record import ShotMeta, shot_record
    from appliance.store.thumbnail import render_thumbnail
    from molt_core.x3d import shot_to_x3d
    pipe = make_pipeline(modality, WARM_FPS, WARM_FRAME_SIZE, None)
    pipe.prepare(frames[0])
    pipe.start(frames[2], 2)
    for i in range(3, len(frames)):
        pipe.feed(frames[i], i)
    shot = pipe.finish()
    now = time.time()
    record = shot_record(shot, ShotMeta(2, len(frames) - 1, now - 1.0, now, source="warmup"))
    shot_to_x3d(getattr(pipe, "smoothed", None) or shot, modality)
    render_thumbnail(record)
    return shot


def _warm_simulator(modality: Any) -> None:
    from molt_core.sim.live import LiveTable
    table = LiveTable(modality, 0, shots=1)
    for _ in range(2):
        table.next_frame()


def warm_kernels(cfg: Any = None, modes: Sequence[str] = TRACKER_MODES, simulator: bool = False) -> WarmupReport:
    """Compile or load every kernel the daemon uses (see the module docstring).

    cfg: the daemon's MoltConfig (default: the built-in defaults); its modality, lens, tracker
    and motion settings are the ones warmed. modes: which trackers ('shipped', 'paper').
    simulator: also the simulated table's renderer (a ``synth:`` source). A step
    that fails is reported (``failures``) rather than raised: the daemon then compiles in its
    first shot, as it did before there was a warm-up.
    """
    from appliance.config import build_modality, parse_config
    from appliance.daemon import default_pipeline_factory
    from appliance.daemon.frame_loop import warm_motion_kernels
    for mode in modes:
        if mode not in TRACKER_MODES:
            raise ValueError(f"warm-up mode {mode!r} not one of {', '.join(TRACKER_MODES)}")
    if cfg is None:
        cfg = parse_config({}, "defaults")
    report = WarmupReport()
    t0 = time.monotonic()
    before = kernel_stats()
    modality = build_modality(cfg.game)

    def step(name: str, fn: Any, *args: Any) -> None:
        t = time.monotonic()
        try:
            fn(*args)
        except Exception as exc:  # the box must still start: this kernel then compiles in a shot
            log.warning("warm-up step %s failed: %s: %s", name, type(exc).__name__, exc)
            report.failures.append(f"{name}: {type(exc).__name__}: {exc}")
        report.steps[name] = round(time.monotonic() - t, 3)

    step("motion", warm_motion_kernels, cfg, modality)
    holder: List[Any] = []
    step("scene", lambda: holder.extend(_warm_scene(modality)))
    frames = holder[0] if holder else None
    if frames is not None:
        for mode in modes:
            tracker = cfg.tracker.model_copy(update={"paper_faithful": mode == "paper"})
            mcfg = cfg.model_copy(update={"tracker": tracker})
            step(mode, _warm_pipeline, default_pipeline_factory(mcfg), modality, frames)
    if cfg.shot.insights:  # the shot analysis runs beside the pipeline (appliance.daemon.analysis)
        from appliance.daemon.analysis import warm_up as warm_analysis
        step("analysis", warm_analysis)
    if simulator:
        step("simulator", _warm_simulator, modality)
    after = kernel_stats()
    report.kernels = sum(1 for s in after.values() if s.signatures)
    report.compiled = sum(s.cache_misses for s in after.values()) - sum(s.cache_misses for s in before.values())
    report.loaded = sum(s.cache_hits for s in after.values()) - sum(s.cache_hits for s in before.values())
    report.loads = {k: s.cache_hits + s.cache_misses for k, s in after.items()}
    report.seconds = round(time.monotonic() - t0, 3)
    return report


def daemon_warm_up(cfg: Any, source_url: str) -> Callable[[], WarmupReport]:
    """The daemon's warm-up for its config: the configured tracker only (the other one is never
    used), and the simulated table's kernels too for a ``synth:`` source."""
    modes = ("paper",) if cfg.tracker.paper_faithful else ("shipped",)
    return lambda: warm_kernels(cfg, modes, simulator=source_url.startswith("synth:"))


def run_until_warm(fn: Callable[[], Any], stop: threading.Event, poll_s: float = 0.2,
                   on_wait: Optional[Callable[[float], Any]] = None) -> Tuple[bool, Any]:
    """Run ``fn`` on its own thread, waiting for it unless ``stop`` is set first; ``on_wait``
    is called with the seconds waited so far at every poll (the daemon extends systemd's start
    timeout from there).

    Returns (True, what fn returned) once it ended, (True, None) if it raised (logged: the box
    starts all the same and compiles what is missing in its first shot), (False, None) if
    stopped first (the thread is a daemon thread: the process may exit under it)."""
    done: List[Any] = []

    def work() -> None:
        try:
            done.append(fn())
        except Exception:
            log.exception("warm-up failed; the kernels it did not reach compile in the first shot")
            done.append(None)

    worker = threading.Thread(target=work, name="molt-warmup", daemon=True)
    worker.start()
    t0 = time.monotonic()
    while worker.is_alive():
        worker.join(poll_s)
        if stop.is_set():
            return False, None
        if on_wait is not None and worker.is_alive():
            on_wait(time.monotonic() - t0)
    return True, done[0] if done else None
