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
from molt_core.tracker.params import MoltParams
from molt_core.tracker.tracker import MoltTracker


@dataclass
class DiscClip:
    """frames: list of (h, w, 3) uint8 BGR. truth: {id: (n_frames, 2) float64 mid-exposure px}.
    balls: the reset list [(id, colour, x_px, y_px, radius_px)] at frame 0. geom: the baize."""

    frames: List[np.ndarray]
    truth: Dict[str, np.ndarray]
    balls: List[Tuple[str, str, float, float, float]]
    geom: BaizeGeometry
    px_per_mm: float


class DiscRenderer:
    """Draws a table (rails, baize, pocket holes) and shaded balls as antialiased discs.

    frame_size (w, h); the baize is ``nominal_geometry`` at the modality camera's scale.
    """

    def __init__(self, modality, frame_size: Tuple[int, int] = (640, 480), vignette: float = 0.12):
        self.m = modality if isinstance(modality, Modality) else modality_preset(modality)
        w, h = frame_size
        self.size = (w, h)
        self.ppm = self.m.camera.px_per_mm(w)
        self.geom = nominal_geometry(frame_size, (self.m.table.length_mm, self.m.table.width_mm), self.ppm)
        c = self.geom.corners()
        base = np.zeros((h, w, 3), np.float32)
        base[:] = (40, 30, 90)  # rails, BGR
        cv2.fillConvexPoly(base, np.round(c).astype(np.int32), (np.array(self.m.table.baize_rgb[::-1]) * 255.0).tolist())
        for p in self.m.table.pockets():
            q = self.geom.mm_to_px(np.asarray([p.centre_mm]))[0]
            cv2.circle(base, (int(round(q[0])), int(round(q[1]))), int(round(p.radius_mm * self.ppm)), (8, 8, 8), -1)
        self.yy, self.xx = np.mgrid[0:h, 0:w].astype(np.float32)
        self.vign = 1.0 - vignette * (((self.xx - w / 2) ** 2 + (self.yy - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2))
        self.base = base

    def radius_px(self, ball_id: str) -> float:
        return self.m.ball(ball_id).radius_mm * self.ppm

    def albedo(self, colour: str) -> np.ndarray:
        return np.array(self.m.colours[colour].display_rgb[::-1], np.float32) * 255.0

    def draw(self, img: np.ndarray, x: float, y: float, r: float, colour: str) -> None:
        """Composite one shaded ball (float32 BGR image, in place)."""
        w, h = self.size
        x0, x1 = int(max(x - r - 2, 0)), int(min(x + r + 3, w))
        y0, y1 = int(max(y - r - 2, 0)), int(min(y + r + 3, h))
        if x1 <= x0 or y1 <= y0:
            return
        sx, sy = self.xx[y0:y1, x0:x1], self.yy[y0:y1, x0:x1]
        d = np.sqrt((sx - x) ** 2 + (sy - y) ** 2)
        cov = np.clip(r + 0.5 - d, 0.0, 1.0)[..., None]
        nz = np.sqrt(np.clip(1.0 - (d / r) ** 2, 0.0, 1.0))[..., None]
        shade = self.albedo(colour) * (0.55 + 0.45 * nz)
        spec = np.exp(-((sx - x + 0.3 * r) ** 2 + (sy - y + 0.3 * r) ** 2) / (0.08 * r * r))[..., None] * 120.0
        col = np.clip(shade + spec, 0, 255)
        img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - cov) + col * cov

    def frame(self, samples: Sequence[Sequence[Tuple[float, float, float, str]]], rng: np.random.Generator,
              noise_sigma: float = 2.0, jpeg_quality: int = 85,
              boxes: Sequence[Tuple[int, int, int, int, Tuple[int, int, int]]] = ()) -> np.ndarray:
        """One (h, w, 3) uint8 frame: the average of the exposure sub-samples, each a list of
        balls (x_px, y_px, radius_px, colour); then boxes (x0, y0, x1, y1, bgr) drawn on top
        (an arm or cue over the table), vignetting, noise and a JPEG round trip."""
        acc = np.zeros_like(self.base)
        for balls in samples:
            img = self.base.copy()
            for (x, y, r, colour) in balls:
                self.draw(img, x, y, r, colour)
            acc += img
        img = acc / max(len(samples), 1)
        for (x0, y0, x1, y1, bgr) in boxes:
            img[y0:y1, x0:x1] = bgr
        img = img * self.vign[..., None] + rng.normal(0.0, noise_sigma, img.shape).astype(np.float32)
        out = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        if jpeg_quality > 0:
            ok, enc = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
            out = cv2.imdecode(enc, cv2.IMREAD_COLOR)
        return out


def _layout(m: Modality, rng: np.random.Generator, geom: BaizeGeometry) -> np.ndarray:
    """(n, 2) px centres: a loose grid over the baize, jittered, never overlapping."""
    n = len(m.balls)
    L, W = m.table.length_mm, m.table.width_mm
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
    speed drawn from ``speed_px`` (px/frame), bouncing off the cushions, blurred over
    ``exposure`` of the frame interval. Balls pass through each other (no ball physics)."""
    ren = DiscRenderer(modality, frame_size)
    m = ren.m
    rng = np.random.default_rng(seed)
    geom = ren.geom
    pos0 = _layout(m, rng, geom)
    radii = np.array([ren.radius_px(b.id) for b in m.balls])
    ids = [b.id for b in m.balls]
    colours = [b.colour for b in m.balls]
    order = sorted(range(len(ids)), key=lambda k: (ids[k] != "white", k))
    vel = np.zeros_like(pos0)
    for k in order[:n_moving]:
        ang = rng.uniform(0, 2 * np.pi)
        vel[k] = rng.uniform(*speed_px) * np.array([np.cos(ang), np.sin(ang)])
    c = geom.corners()
    lo = c.min(axis=0)
    hi = c.max(axis=0)

    def positions(t: float) -> np.ndarray:
        p = pos0 + vel * t
        for d in range(2):  # reflect off the cushion lines (inset by the radius)
            a = lo[d] + radii
            span = hi[d] - radii - a
            u = np.mod(p[:, d] - a, 2 * span)
            p[:, d] = a + np.where(u > span, 2 * span - u, u)
        return p

    frames: List[np.ndarray] = []
    truth = {bid: np.zeros((n_frames, 2)) for bid in ids}
    for f in range(n_frames):
        ts = f + ((np.arange(substeps) + 0.5) / substeps - 0.5) * exposure if exposure > 0 else np.array([float(f)])
        samples = []
        for t in ts:
            p = positions(float(t))
            samples.append([(p[k, 0], p[k, 1], radii[k], colours[k]) for k in range(len(ids))])
        frames.append(ren.frame(samples, rng, noise_sigma, jpeg_quality))
        p = positions(float(f))
        for k, bid in enumerate(ids):
            truth[bid][f] = p[k]
    balls = [(ids[k], colours[k], float(truth[ids[k]][0, 0]), float(truth[ids[k]][0, 1]), float(radii[k]))
             for k in range(len(ids))]
    return DiscClip(frames, truth, balls, geom, ren.ppm)


def run_tracker(params, clip_frames: Sequence[np.ndarray], balls, geom: BaizeGeometry, seed: int = 0,
                first_index: int = 0):
    """Track a list of frames from a reset on the first; returns the MoltTracker."""

    tr = MoltTracker(params, seed=seed)
    tr.reset(clip_frames[0], balls, geom, first_index)
    for i in range(1, len(clip_frames)):
        tr.step(clip_frames[i], first_index + i)
    return tr


def _time_core(params, frames, balls, geom, repeats: int) -> Tuple[float, float]:
    """(CPU, wall) frames per second of step() over ``frames`` (best of ``repeats``; reset
    excluded). CPU time is the process's: with one thread it is the work done, whatever else
    shares the machine; wall time is what a caller waits."""

    best_cpu = 0.0
    best_wall = 0.0
    for _ in range(repeats):
        tr = MoltTracker(params, seed=0)
        tr.reset(frames[0], balls, geom, 0)
        c0 = time.process_time()
        w0 = time.perf_counter()
        for i in range(1, len(frames)):
            tr.step(frames[i], i)
        n = len(frames) - 1
        best_cpu = max(best_cpu, n / max(time.process_time() - c0, 1e-9))
        best_wall = max(best_wall, n / max(time.perf_counter() - w0, 1e-9))
    return best_cpu, best_wall


def benchmark_core(modality="snooker", n_frames: int = 60, frames: Optional[Sequence[np.ndarray]] = None,
                   balls=None, geom: Optional[BaizeGeometry] = None, repeats: int = 2,
                   paper_frames: Optional[int] = None) -> Dict[str, float]:
    """Core frames/s of MOLT as shipped and paper-faithful (the paper's tracker counts and radii).

    frames (with balls, the reset list, and geom): the clip to track, reset on its first frame;
    without them a ``disc_clip`` of the modality (every ball, three moving) of ``n_frames``.
    The JIT is warmed on a short run first, so compile time is excluded; ``paper_frames`` limits
    the (slow) paper-faithful run to the clip's first frames. Returns {"shipped_fps",
    "paper_fps", "speedup"} from CPU time (the process's: with NUMBA_NUM_THREADS=1 the one
    thread's work, whatever else shares the machine), the same from wall time
    ("shipped_wall_fps", "paper_wall_fps"), and "n_frames", "n_balls", "n_trackers".
    """

    m = modality if isinstance(modality, Modality) else modality_preset(modality)
    if frames is None:
        clip = disc_clip(m, n_frames=n_frames, seed=1, n_moving=3)
        frames, balls, geom = clip.frames, clip.balls, clip.geom
    if balls is None or geom is None:
        raise ValueError("benchmark_core: frames need balls (the reset list) and geom")
    ppm = geom.px_per_mm()
    shipped = MoltParams.shipped(m, ppm)
    paper = MoltParams.paper(m, ppm)
    _time_core(shipped, frames[:3], balls, geom, 1)  # JIT warm-up
    _time_core(paper, frames[:3], balls, geom, 1)
    fps_s, wall_s = _time_core(shipped, frames, balls, geom, repeats)
    pf = frames if paper_frames is None else frames[:max(2, int(paper_frames))]
    fps_p, wall_p = _time_core(paper, pf, balls, geom, repeats)  # best of as many: the speedup is like for like
    n_tr = sum(shipped.trackers_for(b[0])[0] for b in balls)
    return {"shipped_fps": fps_s, "paper_fps": fps_p, "speedup": fps_s / max(fps_p, 1e-9),
            "shipped_wall_fps": wall_s, "paper_wall_fps": wall_p,
            "n_frames": len(frames), "n_balls": len(balls), "n_trackers": int(n_tr)}


def tracks_to_shot(tracks, modality_name: str, fps: float, frame_size: Tuple[int, int], geom: BaizeGeometry,
                   extra: Optional[dict] = None):
    """MoltTracker.result() as a ShotTrack (xy_mm through the baize homography)."""
    from molt_core.shot import BallTrack, ShotTrack

    balls = []
    n = 0
    for ta in tracks.values():
        mm = geom.px_to_mm(ta.xy_px) if len(ta.frames) else np.zeros((0, 2))
        balls.append(BallTrack(ta.id, ta.colour, ta.radius_px, ta.frames, ta.xy_px, mm, ta.z_mm, ta.potted))
        n = max(n, len(ta.frames))
    return ShotTrack(modality_name, float(fps), tuple(frame_size), n, geom.corners(), tuple(geom.size_mm), balls,
                     dict(extra or {}))


def track_truth_start(truth, frames: Sequence[np.ndarray], params, seed: int = 0, start: int = 0):
    """Run MOLT over ``frames`` initialised from the ground truth ``truth`` (a ShotTrack) at frame
    ``start``: every ball on the table there, at its true centre and radius, the baize from the
    truth's corners. Returns (tracker, geom)."""
    from molt_core.geometry import BaizeGeometry

    geom = BaizeGeometry(tuple(map(tuple, np.asarray(truth.corners_px, dtype=np.float64).tolist())), tuple(truth.size_mm))
    balls = []
    for b in truth.balls:
        k = np.flatnonzero(b.frames == start)
        if len(k) and not b.potted[k[0]]:
            balls.append((b.id, b.colour, float(b.xy_px[k[0], 0]), float(b.xy_px[k[0], 1]), float(b.radius_px)))
    tr = run_tracker(params, list(frames[start:]), balls, geom, seed=seed, first_index=start)
    return tr, geom


def evaluate_sim(modality="snooker", seed: int = 0, tier: str = "realistic", mode: str = "shipped",
                 clip=None, **changes) -> dict:
    """Metrics (molt_core.metrics.evaluate_tracks) of MOLT on one simulated shot, initialised from
    the truth at frame 0. mode: ``shipped`` or ``paper``; changes: MoltParams overrides."""
    from molt_core.metrics import evaluate_tracks
    from molt_core.sim import simulate_shot

    m = modality if isinstance(modality, Modality) else modality_preset(modality)
    if clip is None:
        clip = simulate_shot(m, seed, tier)
    truth = clip.truth
    geom_ppm = BaizeGeometry(tuple(map(tuple, np.asarray(truth.corners_px).tolist())), tuple(truth.size_mm)).px_per_mm()
    factory = MoltParams.shipped if mode == "shipped" else MoltParams.paper
    params = factory(m, geom_ppm, **changes)
    tr, geom = track_truth_start(truth, clip.frames, params)
    pred = tracks_to_shot(tr.result(), m.name, clip.fps, clip.frame_size, geom)
    out = evaluate_tracks(truth, pred)
    out["quality"] = tr.quality()
    return out
