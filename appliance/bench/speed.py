"""The speed section, measured on one thread in child processes.

``run_speed(quick)`` starts ``python -m appliance.bench.speed`` with ``NUMBA_NUM_THREADS=1``
(set before numba is imported) and OpenCV on one thread, and reads the one JSON object it
prints on its last line:

- ``core_fps`` / ``paper_faithful_core_fps`` (keyed by modality): ``MoltTracker.step`` frames/s
  as shipped and paper-faithful (``molt_core.tracker.bench.benchmark_core``, JIT warmed first, CPU
  time, best of 3 runs each),
  from the reset frame just before the strike through the shot;
- ``frame_fps`` (keyed by modality): the box's whole per-frame path in the default camera
  format (``frame_fps_format``, ``[source] fourcc``), from CPU time: turning what the camera
  sends into BGR (MJPG: JPEG decode; YUYV: one colour conversion; colour quantisation happens
  inside the tracker), the motion figure (``appliance.daemon.differencing.MotionMeter`` with the daemon's
  settings) and one ``ShotPipeline.feed``; ``frame_fps_by_format`` has both formats,
  ``frame_path_ms`` / ``frame_path_ms_by_format`` the milliseconds of each stage;
- ``analysis``: the shot analysis' CPU time (``appliance.bench.analysis_time``): per clip (each
  modality's clip tracked with the insights off), median and worst over them, a 30 s 22-ball
  snooker break, and the Jetson Nano estimates (x4.5);
- ``jit``: compile time, from two more children sharing a fresh ``NUMBA_CACHE_DIR`` (cold, then
  warm): seconds for the imports and a first tracker run and detection, and the same work again
  in the same process (``steady_s``) so that first minus steady is what the JIT costs.

Full runs use a rendered realistic shot of each modality (the first bench seed); ``--quick`` a
cheap moving-disc clip (``tracker.bench.disc_clip``), fewer frames and no JIT figures.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Any, Dict, List, Optional, Sequence, Tuple

ONE_THREAD_ENV = {"NUMBA_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
                  "MKL_NUM_THREADS": "1"}
MODALITY_NAMES = ("blackball", "carom", "snooker")
FRAME_PATH_WHAT = ("CPU time per frame, one thread: MJPG = cv2.imdecode of a quality-85 JPEG, YUYV = one "
                   "cv2.cvtColor of packed 4:2:2; then MotionMeter.measure and ShotPipeline.feed (the tracker, "
                   "which quantises colours itself); capture, the USB transfer and serving excluded")


def _clip(name: str, quick: bool):
    """(modality, frames, balls, geom, fps, reset_index, end_index, still, label) for one modality."""
    from molt_core.table import modality_preset
    m = modality_preset(name)
    if quick:
        from molt_core.tracker.bench import disc_clip
        c = disc_clip(m, n_frames=24, seed=1, n_moving=3)
        return m, c.frames, list(c.balls), c.geom, 20.0, 0, len(c.frames) - 1, c.frames[0], "disc_clip(24 frames, 3 moving)"
    from appliance.bench.accuracy import SEEDS
    from molt_core.pipeline import PipelineOptions, ShotPipeline, still_image
    from molt_core.sim import simulate_shot
    seed = SEEDS[name][0]
    clip = simulate_shot(m, seed, tier="realistic")
    still = still_image(clip.frames[:5])
    state = ShotPipeline(m, clip.fps, clip.frame_size, PipelineOptions()).prepare(still)
    start = int(clip.truth.extra["start_frame"])
    end = int(clip.truth.extra["end_frame"])
    a = max(1, start - 2)
    return m, clip.frames, list(state.balls), state.geom, clip.fps, a, end, still, f"simulate_shot(seed={seed}, realistic)"


FOURCCS = ("MJPG", "YUYV")


def _camera_frames(frames, fourcc: str) -> Tuple[list, Any]:
    """What the camera would send for each BGR frame, and the function the box turns one back
    into the BGR image it tracks: MJPG, a JPEG (quality 85) and ``cv2.imdecode``; YUYV, packed
    4:2:2 (h, w, 2) uint8 and one ``cv2.cvtColor(COLOR_YUV2BGR_YUYV)`` (what OpenCV's V4L2
    capture does for that format). Either way the tracked image carries the format's loss."""
    import cv2
    if fourcc == "MJPG":
        data = [cv2.imencode(".jpg", f, [cv2.IMWRITE_JPEG_QUALITY, 85])[1] for f in frames]
        return data, lambda b: cv2.imdecode(b, cv2.IMREAD_COLOR)
    if fourcc == "YUYV":
        data = [cv2.cvtColor(f, cv2.COLOR_BGR2YUV_YUYV) for f in frames]
        return data, lambda b: cv2.cvtColor(b, cv2.COLOR_YUV2BGR_YUYV)
    raise ValueError(f"fourcc {fourcc!r}: not one of {', '.join(FOURCCS)}")


def _frame_path(m, frames, balls, geom, fps: float, still, repeats: int, fourcc: str = "MJPG") -> Dict[str, float]:
    """Frames/s of the box's per-frame path over ``frames`` as the camera sends them in
    ``fourcc`` (see ``_camera_frames``): decode or colour conversion, the motion figure, one
    pipeline feed. From the process's CPU time (one thread: that thread's work, whatever else
    shares the machine), best of ``repeats`` after a short warm-up pass (the JIT); with the mean
    CPU milliseconds of each stage in that pass and the wall-clock frames/s beside."""

    from appliance.config import MoltConfig
    from appliance.daemon.differencing import MotionMeter, SettledBall
    from appliance.daemon.frame_loop import motion_params
    from molt_core.pipeline import PipelineOptions, ShotPipeline
    from molt_core.table import CUE_BALL_ID

    h, w = frames[0].shape[:2]
    data, to_bgr = _camera_frames(frames, fourcc)
    ref = to_bgr(_camera_frames([still], fourcc)[0][0])  # the still as the box would see it
    corners = tuple(map(tuple, geom.corners().tolist()))
    settled = [SettledBall(b[2], b[3], b[4], b[0] == CUE_BALL_ID) for b in balls]
    best: Dict[str, float] = {"fps": 0.0}
    cpu, wall = time.process_time, time.perf_counter
    for rep in range(repeats + 1):  # the first pass warms the JIT
        n = 3 if rep == 0 else len(data)
        pipe = ShotPipeline(m, fps, (w, h), PipelineOptions(corners_px=corners, insights=False))
        pipe.prepare(ref)
        meter = MotionMeter((w, h), geom, motion_params(MoltConfig(), geom.px_per_mm()))
        meter.set_reference(ref, settled)
        pipe.start(to_bgr(data[0]), 0)
        spent = [0.0, 0.0, 0.0]
        w_start = wall()
        for i in range(1, n):
            t0 = cpu()
            img = to_bgr(data[i])
            t1 = cpu()
            meter.measure(img)
            t2 = cpu()
            pipe.feed(img, i)
            t3 = cpu()
            spent[0] += t1 - t0
            spent[1] += t2 - t1
            spent[2] += t3 - t2
        w_fps = (n - 1) / max(wall() - w_start, 1e-9)
        fps_rep = (n - 1) / max(sum(spent), 1e-9)
        if rep > 0 and fps_rep > best["fps"]:
            k = 1000.0 / (n - 1)
            best = {"fps": fps_rep, "decode_ms": spent[0] * k, "motion_ms": spent[1] * k, "track_ms": spent[2] * k,
                    "wall_fps": w_fps}
    return best


def measure(quick: bool, modalities: Sequence[str] = MODALITY_NAMES) -> Dict[str, Any]:
    """The speed figures in this process (call it in a one-thread child: see ``run_speed``)."""
    import cv2

    from appliance.config import SourceConfig
    from molt_core.tracker.bench import benchmark_core
    cv2.setNumThreads(1)
    default = SourceConfig().fourcc  # the box's default camera format
    out: Dict[str, Any] = {"core_fps": {}, "paper_faithful_core_fps": {}, "speedup": {}, "frame_fps": {},
                           "frame_fps_format": default, "frame_fps_by_format": {f: {} for f in FOURCCS},
                           "frame_path_ms": {}, "frame_path_ms_by_format": {f: {} for f in FOURCCS},
                           "frame_path_what": FRAME_PATH_WHAT,
                           "n_trackers": {}, "frames": {}, "clip": {}, "threads": 1,
                           "numba_num_threads": os.environ.get("NUMBA_NUM_THREADS")}
    tracked = []
    for name in modalities:
        m, frames, balls, geom, fps, a, end, still, label = _clip(name, quick)
        if not quick:
            from molt_core.pipeline import PipelineOptions, track_stream
            shot, _ = track_stream(frames, m, fps, PipelineOptions(insights=False))
            tracked.append((f"{name} {label}", shot, m))
        seg = frames[a:end + 1] if not quick else frames
        if quick:
            seg = seg[:24]
        # reset on the first frame of the segment: the balls are still at rest there
        core = benchmark_core(m, frames=seg, balls=balls, geom=geom, repeats=1 if quick else 3,
                              paper_frames=6 if quick else 24)
        out["core_fps"][name] = core["shipped_fps"]
        out["paper_faithful_core_fps"][name] = core["paper_fps"]
        out["speedup"][name] = core["speedup"]
        out["n_trackers"][name] = core["n_trackers"]
        out["frames"][name] = len(seg)
        out["clip"][name] = label
        for fourcc in FOURCCS:
            path = _frame_path(m, seg, balls, geom, fps, still, 1 if quick else 3, fourcc)
            out["frame_fps_by_format"][fourcc][name] = path.pop("fps")
            out["frame_path_ms_by_format"][fourcc][name] = path
        out["frame_fps"][name] = out["frame_fps_by_format"][default][name]
        out["frame_path_ms"][name] = out["frame_path_ms_by_format"][default][name]
    from appliance.bench import analysis_time
    out["analysis"] = analysis_time.measure(tracked, repeats=1 if quick else 2)
    return out


def _jit_child() -> Dict[str, Any]:
    """Seconds for the first tracker run + detection in a fresh process (JIT from the cache
    in NUMBA_CACHE_DIR, or compiled), and for the same work again."""
    from molt_core.table import modality_preset
    from molt_core.tracker.bench import disc_clip  # no numba kernels behind it
    m = modality_preset("snooker")
    c = disc_clip(m, n_frames=4, seed=2, n_moving=2)

    def work() -> None:
        from molt_core.detect import detect_balls
        from molt_core.tracker import MoltParams
        from molt_core.tracker.bench import run_tracker
        for make in (MoltParams.shipped, MoltParams.paper):
            run_tracker(make(m, c.px_per_mm), c.frames, c.balls, c.geom)
        detect_balls(c.frames[0], c.geom, m)

    t0 = time.perf_counter()
    work()
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    work()
    return {"first_s": first, "steady_s": time.perf_counter() - t0}


def _child(args: List[str], env: Dict[str, str], timeout_s: float) -> Dict[str, Any]:
    cmd = [sys.executable, "-m", "appliance.bench.speed"] + args
    proc = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, timeout=timeout_s)
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    if proc.returncode != 0 or not lines:
        tail = (proc.stderr or "").strip().splitlines()[-3:]
        raise RuntimeError(f"speed child {' '.join(args) or '(main)'} exited {proc.returncode}: {' | '.join(tail)}")
    return json.loads(lines[-1])


def run_speed(quick: bool = False, modalities: Sequence[str] = MODALITY_NAMES, timeout_s: float = 3600.0) -> Dict[str, Any]:
    """The speed section (see the module docstring): one-thread children, JSON-ready dict."""
    for name in modalities:
        if name not in MODALITY_NAMES:
            raise ValueError(f"unknown modality {name!r}; allowed: {', '.join(MODALITY_NAMES)}")
    env = dict(os.environ)
    env.update(ONE_THREAD_ENV)
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    args = (["--quick"] if quick else []) + ["--modalities", ",".join(modalities)]
    out = _child(args, env, timeout_s)
    what = "imports, MoltTracker reset + 3 steps (shipped and paper), detect_balls; snooker"
    if quick:
        # compiling (or even loading) every kernel takes a minute here: --quick leaves it out
        out["jit"] = {"cold_s": None, "warm_s": None, "steady_s": None, "compile_s": None, "cache_load_s": None,
                      "what": what + " (not measured with --quick)"}
        return out
    with tempfile.TemporaryDirectory(prefix="molt-jit-") as cache:
        jenv = dict(env, NUMBA_CACHE_DIR=cache)
        cold = _child(["--jit"], jenv, timeout_s)
        warm = _child(["--jit"], jenv, timeout_s)
    out["jit"] = {"cold_s": cold["first_s"], "warm_s": warm["first_s"], "steady_s": warm["steady_s"],
                  "compile_s": max(0.0, cold["first_s"] - cold["steady_s"]),
                  "cache_load_s": max(0.0, warm["first_s"] - warm["steady_s"]), "what": what}
    return out


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m appliance.bench.speed")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--jit", action="store_true")
    p.add_argument("--modalities", default=",".join(MODALITY_NAMES))
    a = p.parse_args(argv)
    if a.jit:
        res = _jit_child()
    else:
        res = measure(a.quick, [s for s in a.modalities.split(",") if s])
    sys.stdout.write(json.dumps(res) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
