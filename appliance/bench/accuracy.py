"""The accuracy section: rendered shots of every modality and tier through molt, the
paper-faithful configuration and the peers, scored against the simulator's exact truth.

One row per (clip, method): ``idf1``, ``mota``, ``motp_px``, ``jaccard`` (moving balls),
``id_switches`` and ``fps`` (frames tracked per second of the process's CPU time, everything on
one thread, so the work done whatever else shares the machine; tracking only: rendering,
baize and ball detection before the strike, smoothing and metrics excluded), or ``error``
when the method could not run (a missing OpenCV tracker, a baize not found).

The slow OpenCV trackers (``SLOW_PEERS``: tens of ms per ball and frame, minutes per snooker
clip) can be bounded to a window: ``window_frames`` frames from two frames before the strike
(the balls still at rest, so the peers start from the same still), the shot's fastest part.
Then every method also gets a row scored on that window alone (``window`` = [first, last]
frame; the methods that ran the whole clip are scored on their whole run cut to the window),
so the slow peers are compared with molt on the same frames.
"""
import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from appliance.bench import peers
from molt_core.metrics import evaluate_tracks
from molt_core.shot import BallTrack, ShotTrack
from molt_core.table import MODALITIES, Modality, modality_preset

MOLT = "molt"
MOLT_PAPER = "molt-paper"
CIRCLE = "circle-hungarian"
METHODS: Tuple[str, ...] = (MOLT, MOLT_PAPER) + tuple(peers.OPENCV_TRACKERS) + (CIRCLE,)
# halfrate: realistic, every picture twice; looks: realistic over a randomised look per seed (molt_core.sim.looks)
TIERS: Tuple[str, ...] = ("clean", "realistic", "hard", "halfrate", "looks")
METRIC_KEYS: Tuple[str, ...] = ("idf1", "mota", "motp_px", "jaccard", "id_switches")
SLOW_PEERS: Tuple[str, ...] = ("CSRT", "MIL", "Boosting", "TLD")  # 15-30 ms per ball and frame here

# Seeds per modality, in the order they are used: ``--seeds N`` takes the first N. The first of
# each is a short shot (a quick pass renders fast); the baseline test uses the first, realistic.
SEEDS: Dict[str, Tuple[int, ...]] = {"carom": (0, 3, 2, 1), "blackball": (0, 3, 2, 1), "snooker": (1, 0, 3, 2)}
QUICK_SEEDS = 1
FULL_SEEDS = 2
_WARMED = set()  # molt modes whose kernels this process has compiled or loaded


@dataclass(frozen=True)
class ClipSpec:
    """One rendered shot of the bench: modality name, tier, simulator seed."""

    modality: str
    tier: str
    seed: int

    @property
    def name(self) -> str:
        return f"{self.modality}/{self.tier}/seed{self.seed}"


def clip_plan(n_seeds: int, modalities: Sequence[str] = MODALITIES, tiers: Sequence[str] = TIERS) -> List[ClipSpec]:
    """The clips of a run: the first ``n_seeds`` (1..4) seeds of each modality in each tier."""
    if not (1 <= int(n_seeds) <= 4):
        raise ValueError(f"n_seeds={n_seeds} must be in [1, 4]")
    for m in modalities:
        if m not in SEEDS:
            raise ValueError(f"unknown modality {m!r}; allowed: {', '.join(SEEDS)}")
    for t in tiers:
        if t not in TIERS:
            raise ValueError(f"unknown tier {t!r}; allowed: {', '.join(TIERS)}")
    return [ClipSpec(m, t, s) for t in tiers for m in modalities for s in SEEDS[m][:int(n_seeds)]]


def check_methods(methods: Sequence[str]) -> Tuple[str, ...]:
    """The methods, validated against ``METHODS`` (ValueError naming the bad one)."""
    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; allowed: {', '.join(METHODS)}")
    return tuple(methods)


class _Clock:
    """progress() callback of track_frames: frames per CPU second between the first and the last call."""

    def __init__(self) -> None:
        self.first: Optional[Tuple[int, float]] = None
        self.last: Optional[Tuple[int, float]] = None

    def __call__(self, done: int) -> None:
        now = time.process_time()
        if self.first is None:
            self.first = (done, now)
        self.last = (done, now)

    def fps(self) -> Optional[float]:
        if self.first is None or self.last is None or self.last[0] <= self.first[0]:
            return None
        return (self.last[0] - self.first[0]) / max(self.last[1] - self.first[1], 1e-9)


def score(truth: ShotTrack, pred: ShotTrack) -> Dict[str, Any]:
    """The bench's metrics of a prediction (a subset of ``evaluate_tracks``)."""
    r = evaluate_tracks(truth, pred)
    out = {k: r[k] for k in METRIC_KEYS}
    out.update({"fp": r["fp"], "fn": r["fn"], "n_moving": r["n_moving"], "targets": r["targets"]})
    return out


def strike_window(truth: ShotTrack, n_frames: int, length: int) -> Tuple[int, int]:
    """(first, last) frame of the slow peers' window: ``length`` frames from two frames before
    the strike (``truth.extra["start_frame"]``, 0 when absent), cut at the clip's end."""
    if int(length) < 2:
        raise ValueError(f"window length {length} must be >= 2 frames")
    if int(n_frames) < 2:
        raise ValueError(f"n_frames={n_frames} must be >= 2")
    lo = min(max(0, int(truth.extra.get("start_frame", 0)) - 2), int(n_frames) - 2)
    return lo, min(int(n_frames) - 1, lo + int(length) - 1)


def window_track(track: ShotTrack, first: int, last: int) -> ShotTrack:
    """The same shot with every ball cut to frames ``first`` .. ``last`` (inclusive)."""
    if last < first:
        raise ValueError(f"window [{first}, {last}] is empty")
    balls = []
    for b in track.balls:
        k = (b.frames >= first) & (b.frames <= last)
        balls.append(BallTrack(b.id, b.colour, b.radius_px, b.frames[k], b.xy_px[k], b.xy_mm[k], b.z_mm[k],
                               b.potted[k]))
    return ShotTrack(track.modality, track.fps, track.frame_size, last - first + 1, track.corners_px, track.size_mm,
                     balls, dict(track.extra))


def run_methods(frames: Sequence[np.ndarray], truth: ShotTrack, modality: Modality, fps: float,
                methods: Sequence[str], seed: int = 0, window_frames: Optional[int] = None,
                window_only: Sequence[str] = ()) -> List[Dict[str, Any]]:
    """Every method over one clip; one row per method (see the module docstring).

    frames: (h, w, 3) uint8 BGR frames of the clip; truth: its ground truth; fps: frame rate.
    Molt runs through ``track_frames`` (the offline path); the peers start from the same still
    (median of the first frames) and the same balls ``ShotPipeline.prepare`` found on it.
    window_frames: also score every method on ``strike_window`` (rows with ``window``);
    window_only: peers run on that window alone (no whole-clip row), e.g. ``SLOW_PEERS``.
    """
    if window_only and window_frames is None:
        raise ValueError("window_only needs window_frames")
    window = strike_window(truth, len(frames), window_frames) if window_frames is not None else None
    preds: List[Tuple[Dict[str, Any], ShotTrack]] = []
    from molt_core.detect import detect_balls
    from molt_core.pipeline import PipelineOptions, ShotPipeline, still_image, track_frames

    rows: List[Dict[str, Any]] = []
    template: ShotTrack = truth
    opts = PipelineOptions(seed=seed)
    state = None
    state_error: Optional[str] = None
    peer_frames: Optional[List[np.ndarray]] = None

    def peer_setup() -> None:
        nonlocal state, state_error, peer_frames
        if state is not None or state_error is not None:
            return
        still = still_image(list(frames[:opts.still_frames]))
        h, w = still.shape[:2]
        try:
            state = ShotPipeline(modality, fps, (w, h), opts).prepare(still)
        except ValueError as exc:
            state_error = f"{type(exc).__name__}: {exc}"
            return
        peer_frames = [still] + list(frames[1:])

    for method in check_methods(methods):
        row: Dict[str, Any] = {"method": method}
        try:
            if method in (MOLT, MOLT_PAPER):
                clock = _Clock()
                # no insights: they smooth a copy (the metrics read the tracked centres) and on the
                # paper-faithful jitter their fits take minutes a clip
                o = PipelineOptions(seed=seed, paper_faithful=method == MOLT_PAPER, insights=False)
                if method not in _WARMED:
                    # compile (or load) the kernels first: the fps column excludes the JIT
                    track_frames(frames[:opts.still_frames + 3], modality, fps, o)
                    _WARMED.add(method)
                pred = track_frames(frames, modality, fps, o, progress=clock)
                row["fps"] = clock.fps()
            else:
                if method in peers.OPENCV_TRACKERS:
                    reason = peers.unavailable_reason(method)
                    if reason is not None:
                        row["error"] = f"unavailable: {reason}"
                        rows.append(row)
                        continue
                peer_setup()
                if state is None:
                    row["error"] = state_error
                    rows.append(row)
                    continue
                run_frames, first = peer_frames, 0
                windowed = window is not None and method in window_only
                if windowed:
                    # the balls are at rest at the window's first frame: start there from the still
                    run_frames = list(peer_frames[:window[1] + 1])
                    first = window[0]
                    run_frames[first] = peer_frames[0]
                t0 = time.process_time()
                if method == CIRCLE:
                    pred = peers.run_circle_hungarian(run_frames, first, state.balls, state.geom, modality, template,
                                                      detect_balls)
                else:
                    pred = peers.run_opencv_tracker(method, run_frames, first, state.balls, state.geom, template)
                row["fps"] = (len(run_frames) - 1 - first) / max(time.process_time() - t0, 1e-9)
                if windowed:
                    preds.append((row, pred))
                    continue
            row.update(score(truth, pred))
            preds.append((row, pred))
        except (ValueError, RuntimeError, cv2.error) as exc:
            row["error"] = f"{type(exc).__name__}: {exc}"
        rows.append(row)
    if window is not None:
        rows += _window_rows(truth, window, preds, methods, rows)
    return rows


def _window_rows(truth: ShotTrack, window: Tuple[int, int], preds: List[Tuple[Dict[str, Any], ShotTrack]],
                 methods: Sequence[str], rows: List[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """One row per method scored on ``window`` alone (errors carried over), in ``methods`` order."""
    cut_truth = window_track(truth, *window)
    done = {id(r): p for r, p in preds}
    out = []
    by_method = {r["method"]: r for r in rows}
    for method in methods:
        full = by_method.get(method) or next((r for r, _ in preds if r["method"] == method), None)
        row: Dict[str, Any] = {"method": method, "window": list(window)}
        if full is None:
            continue
        if id(full) not in done:
            row["error"] = full.get("error", "no prediction")
        else:
            row["fps"] = full.get("fps")
            row["whole_clip"] = "error" not in full and "idf1" in full
            try:
                row.update(score(cut_truth, window_track(done[id(full)], *window)))
            except ValueError as exc:
                row["error"] = f"{type(exc).__name__}: {exc}"
        out.append(row)
    return out


def run_accuracy(plan: Sequence[ClipSpec], methods: Sequence[str] = METHODS,
                 log: Optional[Callable[[str], None]] = None, window_frames: Optional[int] = None,
                 window_only: Sequence[str] = ()) -> List[Dict[str, Any]]:
    """Render every clip of ``plan`` and run ``methods`` over it; rows carry ``modality``,
    ``tier``, ``seed``, ``clip`` (its name) and ``n_frames`` besides the method's figures.
    window_frames, window_only: as ``run_methods`` (window rows carry ``window``)."""
    from molt_core.sim import simulate_shot

    check_methods(methods)
    cv2.setNumThreads(1)  # one thread for every method, like the box's tracking thread
    rows: List[Dict[str, Any]] = []
    for spec in plan:
        t0 = time.perf_counter()
        modality = modality_preset(spec.modality)
        clip = simulate_shot(modality, spec.seed, tier=spec.tier)
        t_render = time.perf_counter() - t0
        for row in run_methods(clip.frames, clip.truth, modality, clip.fps, methods, window_frames=window_frames,
                               window_only=window_only):
            row.update({"modality": spec.modality, "tier": spec.tier, "seed": spec.seed, "clip": spec.name,
                        "n_frames": len(clip.frames)})
            rows.append(row)
        if log is not None:
            done = [r for r in rows if r["clip"] == spec.name and "window" not in r]
            summary = ", ".join(f"{r['method']} {r['idf1']:.3f}" for r in done if "idf1" in r)
            win = [r for r in rows if r["clip"] == spec.name and "window" in r and "idf1" in r]
            if win:
                summary += f"; on frames {win[0]['window'][0]}-{win[0]['window'][1]} " + ", ".join(
                    f"{r['method']} {r['idf1']:.3f}" for r in win)
            log(f"{spec.name}: {len(clip.frames)} frames rendered in {t_render:.1f} s; IDF1 {summary}")
        del clip
    return rows
