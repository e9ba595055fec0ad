"""Speed and accuracy helpers for MOLT: a small moving-disc clip maker and the core benchmark.

``disc_clip`` renders a table of shaded, motion-blurred balls moving in straight lines (bouncing
off cushions, no ball-ball physics): cheap frames with exact truth for unit tests and for the
benchmark when the simulator is not wanted. ``benchmark_core`` times the tracker core (JIT
compile excluded) in the paper's heaviest configuration and returns frames per second for the
shipped and the paper-faithful modes; the bench command calls it.
"""
import time
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from molt_core.geometry import BaizeGeometry, nominal_geometry
from molt_core.table import Modality, modality_preset


@dataclass
class DiscClip:
    """frames: list of (h, w, 3) uint8 BGR. truth: {id: (n_frames, 2) float64 mid-exposure px}.
    balls: the reset list [(id, colour, x_px, y_px, radius_px)] at frame 0. geom: the baize."""

    frames: List[np.ndarray]
    truth: Dict[str, np.ndarray]
    balls: List[Tuple[str, str, float, float, float]]
    geom: BaizeGeometry
    px_per_mm: float


def _layout(modality: Modality, rng: np.random.Generator, geom: BaizeGeometry, ppm: float) -> np.ndarray:
    """(n, 2) px centres: a loose grid over the baize, jittered, never overlapping."""
    n = len(modality.balls)
    L, W = modality.table.length_mm, modality.table.width_mm
    cols = int(np.ceil(np.sqrt(n * L / W)))
    rows = int(np.ceil(n / cols))
    pts = []
    for k in range(n):
        i, j = k % cols, k // cols
        x = (i + 0.5) / cols * L + rng.uniform(-0.15, 0.15) * L / cols
        y = (j + 0.5) / rows * W + rng.uniform(-0.15, 0.15) * W / rows
        pts.append((x, y))
    return geom.mm_to_px(np.asarray(pts))


def disc_clip(modality="snooker", n_frames: int = 30, seed: int = 0, frame_size: Tuple[int, int] = (640, 480),
              n_moving: int = 3, speed_px: Tuple[float, float] = (3.0, 12.0), exposure: float = 0.5,
              noise_sigma: float = 2.0, jpeg_quality: int = 85, substeps: int = 6) -> DiscClip:
    """A clip of ``n_frames`` with ``n_moving`` balls (the cue ball first) moving at a constant
    speed drawn from ``speed_px`` (px/frame), blurred over ``exposure`` of the frame interval."""
    m = modality if isinstance(modality, Modality) else modality_preset(modality)
    rng = np.random.default_rng(seed)
    w, h = frame_size
    ppm = m.camera.px_per_mm(w)
    geom = nominal_geometry(frame_size, (m.table.length_mm, m.table.width_mm), ppm)
    pos0 = _layout(m, rng, geom, ppm)
    radii = np.array([b.radius_mm * ppm for b in m.balls])
    ids = [b.id for b in m.balls]
    order = sorted(range(len(ids)), key=lambda k: (ids[k] != "white", k))
    vel = np.zeros_like(pos0)
    for k in order[:n_moving]:
        ang = rng.uniform(0, 2 * np.pi)
        vel[k] = rng.uniform(*speed_px) * np.array([np.cos(ang), np.sin(ang)])
    c = geom.corners()
    lo = c.min(axis=0)
    hi = c.max(axis=0)
    base = np.zeros((h, w, 3), np.float32)
    base[:] = (40, 30, 90)  # rails, BGR
    baize_bgr = np.array(m.table.baize_rgb[::-1], np.float32) * 255.0
    cv2.fillConvexPoly(base, np.round(c).astype(np.int32), baize_bgr.tolist())
    for p in m.table.pockets():
        q = geom.mm_to_px(np.asarray([p.centre_mm]))[0]
        cv2.circle(base, (int(round(q[0])), int(round(q[1]))), int(round(p.radius_mm * ppm)), (8, 8, 8), -1)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    vign = 1.0 - 0.12 * (((xx - w / 2) ** 2 + (yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2))
    albedo = np.array([np.array(m.colours[b.colour].display_rgb[::-1]) * 255.0 for b in m.balls], np.float32)
    frames: List[np.ndarray] = []
    truth = {bid: np.zeros((n_frames, 2)) for bid in ids}

    def positions(t: float) -> np.ndarray:
        p = pos0 + vel * t
        for d in range(2):  # reflect off the cushion lines (inset by the radius)
            a = lo[d] + radii
            b = hi[d] - radii
            span = b - a
            u = np.mod(p[:, d] - a, 2 * span)
            p[:, d] = a + np.where(u > span, 2 * span - u, u)
        return p

    for f in range(n_frames):
        acc = np.zeros((h, w, 3), np.float32)
        ts = f + (np.arange(substeps) + 0.5) / substeps * exposure - exposure / 2.0 if exposure > 0 else np.array([float(f)])
        for t in np.atleast_1d(ts):
            img = base.copy()
            p = positions(float(t))
            for k in range(len(ids)):
                x, y = p[k]
                r = radii[k]
                x0, x1 = int(max(x - r - 2, 0)), int(min(x + r + 3, w))
                y0, y1 = int(max(y - r - 2, 0)), int(min(y + r + 3, h))
                sx, sy = xx[y0:y1, x0:x1], yy[y0:y1, x0:x1]
                d = np.sqrt((sx - x) ** 2 + (sy - y) ** 2)
                cov = np.clip(r + 0.5 - d, 0.0, 1.0)[..., None]
                nz = np.sqrt(np.clip(1.0 - (d / r) ** 2, 0.0, 1.0))[..., None]
                shade = albedo[k] * (0.55 + 0.45 * nz)
                spec = np.exp(-((sx - x + 0.3 * r) ** 2 + (sy - y + 0.3 * r) ** 2) / (0.08 * r * r))[..., None] * 120.0
                col = np.clip(shade + spec, 0, 255)
                img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - cov) + col * cov
            acc += img
        img = acc / len(np.atleast_1d(ts)) * vign[..., None]
        img += rng.normal(0.0, noise_sigma, img.shape).astype(np.float32)
        out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        if jpeg_quality > 0:
            ok, enc = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
            out = cv2.imdecode(enc, cv2.IMREAD_COLOR)
        frames.append(out)
        p = positions(float(f))
        for k, bid in enumerate(ids):
            truth[bid][f] = p[k]
    balls = [(ids[k], m.balls[k].colour, float(truth[ids[k]][0, 0]), float(truth[ids[k]][0, 1]), float(radii[k]))
             for k in range(len(ids))]
    return DiscClip(frames, truth, balls, geom, ppm)


def run_tracker(params, clip_frames: Sequence[np.ndarray], balls, geom: BaizeGeometry, seed: int = 0,
                first_index: int = 0):
    """Track a list of frames from a reset on the first; returns the MoltTracker."""
    from molt_core.molt import MoltTracker

    tr = MoltTracker(params, seed=seed)
    tr.reset(clip_frames[0], balls, geom, first_index)
    for i in range(1, len(clip_frames)):
        tr.step(clip_frames[i], first_index + i)
    return tr


def _time_core(params, frames, balls, geom, repeats: int) -> float:
    """Frames per second of step() over ``frames`` (best of ``repeats``; reset excluded)."""
    from molt_core.molt import MoltTracker

    best = 0.0
    for _ in range(repeats):
        tr = MoltTracker(params, seed=0)
        tr.reset(frames[0], balls, geom, 0)
        t0 = time.perf_counter()
        for i in range(1, len(frames)):
            tr.step(frames[i], i)
        dt = time.perf_counter() - t0
        best = max(best, (len(frames) - 1) / max(dt, 1e-9))
    return best


def benchmark_core(modality="snooker", n_frames: int = 60, frames: Optional[Sequence[np.ndarray]] = None,
                   balls=None, geom: Optional[BaizeGeometry] = None, repeats: int = 2,
                   paper_frames: Optional[int] = None) -> Dict[str, float]:
    """Core frames/s of MOLT as shipped and paper-faithful (the paper's tracker counts and radii).

    Without ``frames`` a ``disc_clip`` of the modality (every ball, three moving) is used. The
    JIT is warmed on a short run first, so compile time is excluded. Returns
    {"shipped_fps", "paper_fps", "speedup", "n_frames", "n_balls", "n_trackers"}.
    Run it with NUMBA_NUM_THREADS=1 for the single-thread figure.
    """
    from molt_core.molt import MoltParams

    m = modality if isinstance(modality, Modality) else modality_preset(modality)
    if frames is None:
        clip = disc_clip(m, n_frames=n_frames, seed=1, n_moving=3)
        frames, balls, geom = clip.frames, clip.balls, clip.geom
    ppm = geom.px_per_mm()
    shipped = MoltParams.shipped(m, ppm)
    paper = MoltParams.paper(m, ppm)
    _time_core(shipped, frames[:3], balls, geom, 1)  # JIT warm-up
    _time_core(paper, frames[:3], balls, geom, 1)
    fps_s = _time_core(shipped, frames, balls, geom, repeats)
    pf = frames if paper_frames is None else frames[:max(2, int(paper_frames))]
    fps_p = _time_core(paper, pf, balls, geom, 1)
    n_tr = sum(shipped.trackers_for(b[0])[0] for b in balls)
    return {"shipped_fps": fps_s, "paper_fps": fps_p, "speedup": fps_s / max(fps_p, 1e-9),
            "n_frames": len(frames), "n_balls": len(balls), "n_trackers": int(n_tr)}
