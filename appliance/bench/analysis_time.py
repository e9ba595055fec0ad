"""The shot analysis' time (``molt_core.insights.analyse_shot``: smoothing, events, figures), for
the speed section.

Measured in the speed section's one-thread child (``appliance.bench.speed``), as CPU time of the
process (that thread's work, whatever else shares the machine), best of ``repeats`` after one
warm-up call (the JIT):

- every bench clip the speed section tracks (one rendered realistic shot per modality, tracked
  by ``ShotPipeline`` with the insights off, exactly what the daemon hands its finisher);
- a 30 s, 22-ball snooker break (``break_shot``): the simulator's break from the rack, its true
  positions over 600 frames at 20 fps with tracker-like noise (0.3 px Gaussian jitter, the same
  displacement in table mm): the issue's budget case (issue 13: at most 0.3 s on one x86 core).

The figures are the median and the worst over the clips, the break on its own, and a Jetson
Nano estimate (NANO_FACTOR times one x86 core, measured on this code's NumPy/Numba mix).
"""
import statistics
import time
from typing import Any, Callable, Dict, List, Sequence, Tuple

NANO_FACTOR = 4.5
BREAK_BUDGET_S = 0.3
BREAK_SECONDS = 30.0
BREAK_NOISE_PX = 0.3


def break_shot(seed: int = 0, seconds: float = BREAK_SECONDS, fps: float = 20.0, noise_px: float = BREAK_NOISE_PX):
    """The bench's break case (``appliance.daemon.analysis.sample_break``)."""
    from appliance.daemon.analysis import sample_break
    return sample_break(seed, seconds, fps, noise_px)


def cpu_seconds(work: Callable[[], Any], repeats: int) -> float:
    """Best CPU seconds of ``repeats`` calls of ``work`` (the caller warms the JIT first)."""
    best = float("inf")
    for _ in range(max(1, repeats)):
        t0 = time.process_time()
        work()
        best = min(best, time.process_time() - t0)
    return best


def measure(clips: Sequence[Tuple[str, Any, Any]], repeats: int = 2, break_seconds: float = BREAK_SECONDS) -> Dict[str, Any]:
    """clips: (label, ShotTrack, Modality) the bench tracked. Returns the speed section's
    ``analysis`` entry: per clip seconds, median and worst over the clips, the break case, and
    the Nano estimates (x NANO_FACTOR)."""
    from molt_core.insights import analyse_shot
    from molt_core.table import modality_preset
    brk = break_shot(0, break_seconds)
    snooker = modality_preset("snooker")
    analyse_shot(brk, snooker)  # warm-up: the kernels compile or load here
    per: Dict[str, float] = {}
    balls: Dict[str, int] = {}
    for label, shot, modality in clips:
        per[label] = cpu_seconds(lambda: analyse_shot(shot, modality), repeats)
        balls[label] = len(shot.balls)
    brk_s = cpu_seconds(lambda: analyse_shot(brk, snooker), repeats)
    vals: List[float] = list(per.values())
    med = statistics.median(vals) if vals else None
    worst = max(vals) if vals else None
    return {"per_clip_s": per, "balls": balls, "median_s": med, "worst_s": worst,
            "break_s": brk_s, "break_balls": len(brk.balls), "break_what": f"snooker break, {len(brk.balls)} balls, {brk.n_frames} frames "
                                             f"({break_seconds:g} s at {brk.fps:g} fps), sim truth + {BREAK_NOISE_PX:g} px noise",
            "budget_s": BREAK_BUDGET_S, "nano_factor": NANO_FACTOR,
            "nano_median_s": None if med is None else med * NANO_FACTOR,
            "nano_worst_s": None if worst is None else worst * NANO_FACTOR,
            "nano_break_s": brk_s * NANO_FACTOR}
