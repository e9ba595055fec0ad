"""The motion figures the shot detector is fed, measured on each frame inside the baize.

Cheap by design (the Nano measures every frame while tracking runs beside it): the whole-frame
motion is a difference of downscaled colour frames (max over B, G, R: a red ball on green baize
has nearly the baize's grey level), compensated for a global brightness change; the per-ball
figure compares a few hundred full-resolution pixels per ball with the settled state.

``ball_moved`` is what tells a shot from an arm over the table: each settled ball's disc is
compared with the bare baize around it (the median of a ring outside the ball). A ball that
rolled away leaves a disc that looks like baize; an arm or a cue over the ball does not.

Speed: the per-frame figures are three small Numba kernels (both frame differences in one
uint8 pass, the brightness median by a counting sort over a fixed sample, the settled discs)
plus OpenCV labelling only inside the changed pixels' bounding box and only when enough
pixels changed for a ball-sized region. They give the float32 NumPy meter's answers (see
tests/appliance/daemon/test_differencing_kernels.py) many times faster (docs/tuning.md; ``molt bench``
measures the frame path).
"""
from collections import deque
from dataclasses import dataclass
from typing import Deque, List, Optional, Sequence, Tuple

import cv2
import numpy as np
from numba import njit

from appliance.daemon.shots import MotionSample
from molt_core.geometry import BaizeGeometry

RECENT_FRAMES = 64  # frames window_change can look back on (the tracker may run this far behind)
SHIFT_MIN_RESPONSE = 0.05  # a phase-correlation peak weaker than this is no shift of the picture


@dataclass(frozen=True)
class MotionParams:
    """How motion is measured. Levels are 8-bit intensity steps; sizes in pixels or millimetres.

    downscale_width_px: width of the frame the differencing runs on (height keeps the aspect).
    pixel_threshold: a pixel changed when any channel moved by more than this many levels.
    lag_frames: the difference is taken against the frame this many frames earlier.
    baize_tolerance: a disc pixel "looks like baize" within this many levels (max over channels)
        of the ring median.
    disc_fraction: radius of the compared disc as a fraction of the ball radius (keeps off the
        blurred edge). ring_inner / ring_outer: the baize ring, in ball radii.
    min_contrast_share: a ball takes part only when at least this share of its disc differs
        from the baize in the settled state (a green ball on green baize cannot be judged).
    arm_radius_px: radius of the zone round a cue ball whose motion arms the detector.
    moved_threshold: the disc share over which a ball counts as gone (for ``balls_moved_share``).
    ball_radius_px: a ball's radius in source pixels (until a table state gives the real one).
    border_band_px: changed regions reaching this close (downscaled px) to the baize edge are the
        player (arms and cues come in over the cushion), never a ball.
    blob_min_share, blob_max_share: a ball-like changed region covers this many ball areas;
        blob_max_extent: and spans at most this many ball diameters (a blurred fast ball).
        blob_min_thickness: and is at least this many ball radii thick (its largest inscribed
        circle): the tip of a cue sliding to and fro is a region too, but a thin one.
        blob_ring_baize: and at least this share of the pixels just around it look like bare
        baize (the edges of a moving arm break into fragments surrounded by arm).
    """

    downscale_width_px: int = 320
    pixel_threshold: int = 18
    lag_frames: int = 3
    baize_tolerance: int = 30
    disc_fraction: float = 0.7
    ring_inner: float = 1.5
    ring_outer: float = 2.3
    min_contrast_share: float = 0.3
    arm_radius_px: float = 100.0
    moved_threshold: float = 0.3
    ball_radius_px: float = 8.0
    border_band_px: int = 2
    blob_min_share: float = 0.3
    blob_max_share: float = 5.0
    blob_max_extent: float = 6.0
    blob_min_thickness: float = 0.75
    blob_ring_baize: float = 0.75

    def __post_init__(self) -> None:
        checks = (("downscale_width_px", self.downscale_width_px, 32, 8192), ("pixel_threshold", self.pixel_threshold, 1, 255),
                  ("lag_frames", self.lag_frames, 1, 30), ("baize_tolerance", self.baize_tolerance, 1, 255),
                  ("disc_fraction", self.disc_fraction, 0.1, 1.0), ("ring_inner", self.ring_inner, 1.0, 5.0),
                  ("ring_outer", self.ring_outer, 1.1, 8.0), ("min_contrast_share", self.min_contrast_share, 0.0, 1.0),
                  ("arm_radius_px", self.arm_radius_px, 1.0, 5000.0), ("moved_threshold", self.moved_threshold, 0.0, 1.0))
        for name, value, lo, hi in checks:
            if not (lo <= value <= hi):
                raise ValueError(f"MotionParams.{name}={value!r} must be in [{lo}, {hi}]")
        if self.ring_outer <= self.ring_inner:
            raise ValueError(f"MotionParams.ring_outer={self.ring_outer} must exceed ring_inner={self.ring_inner}")


@dataclass(frozen=True)
class SettledBall:
    """A ball of the settled table state: centre and radius in source pixels."""

    x_px: float
    y_px: float
    radius_px: float
    is_cue: bool = False


class MotionMeter:
    """Measures one ``MotionSample`` per frame for a fixed frame size and baize.

    frame_size: (w, h) of the source frames. geom: the baize (its mask bounds the measurement).
    Frames are (h, w, 3) uint8 BGR. Not thread-safe: one frame loop owns it.
    """

    def __init__(self, frame_size: Tuple[int, int], geom: BaizeGeometry, params: Optional[MotionParams] = None) -> None:
        self.p = params or MotionParams()
        w, h = int(frame_size[0]), int(frame_size[1])
        if w < 16 or h < 16:
            raise ValueError(f"frame_size={frame_size!r}: must be at least 16x16 pixels")
        self.frame_size = (w, h)
        self.geom = geom
        sw = min(self.p.downscale_width_px, w)
        self._scale = sw / float(w)
        self._small_size = (sw, max(8, int(round(h * self._scale))))
        full_mask = geom.mask(self.frame_size)
        small = cv2.resize(full_mask, self._small_size, interpolation=cv2.INTER_AREA)
        self._mask = small >= 128
        self._mask_u8 = self._mask.astype(np.uint8) * np.uint8(255)
        self._mask_count = int(self._mask.sum())
        ys, xs = np.nonzero(self._mask)
        # a fixed sample of baize pixels (every 7th) for the brightness level
        self._level_idx = (np.ascontiguousarray(ys[::7], np.int64), np.ascontiguousarray(xs[::7], np.int64))
        if self._mask_count == 0:
            raise ValueError(f"baize corners {geom.corners().round(1).tolist()} cover no pixel of a {w}x{h} frame")
        band = max(1, int(self.p.border_band_px))
        inner = cv2.erode(self._mask.astype(np.uint8), np.ones((2 * band + 1, 2 * band + 1), np.uint8))
        self._band = self._mask & (inner == 0)
        self._ball_r_small = self.p.ball_radius_px * self._scale
        self._history: Deque[Tuple[np.ndarray, float]] = deque(maxlen=self.p.lag_frames + 1)
        # (index, working image, level) of the last frames measured with an index (window_change)
        self._recent: Deque[Tuple[Optional[int], np.ndarray, float]] = deque(maxlen=RECENT_FRAMES)
        self._prev_mean: Optional[float] = None
        self._ref = None  # set by set_reference
        self._shift_ref: Optional[np.ndarray] = None
        self._hann: Optional[np.ndarray] = None
        self._baize_model: Optional[Tuple[np.ndarray, float]] = None
        self._cue_zone: Optional[np.ndarray] = None
        self._cue_zone_u8 = np.zeros_like(self._mask_u8)
        self._cue_zone_n = 0
        # During a shot: look for ball-like regions in the difference with the lagged frame too
        # (``roller_blob``): a ball rolling a few pixels a frame that the tracker lost
        self.judge_rollers = False

    # -- reference (the settled table state) ---------------------------------------------------

    def set_reference(self, frame_bgr: np.ndarray, balls: Sequence[SettledBall]) -> int:
        """Take the settled state from a still frame and the balls found on it.

        Returns how many balls take part in ``ball_moved`` (enough contrast to the baize).
        """
        img = self._check(frame_bgr)
        w, h = self.frame_size
        flat = img.reshape(-1, 3).astype(np.float32)
        yy, xx = np.mgrid[0:h, 0:w]
        discs: List[np.ndarray] = []
        base: List[np.ndarray] = []
        ballish: List[np.ndarray] = []
        cue_zone = np.zeros(self._small_size[::-1], np.uint8)
        for b in balls:
            r = float(b.radius_px)
            if not (r > 0.5):
                raise ValueError(f"ball at ({b.x_px:.1f}, {b.y_px:.1f}): radius_px={r} must be > 0.5")
            x0, x1 = int(max(0, np.floor(b.x_px - r * self.p.ring_outer))), int(min(w, np.ceil(b.x_px + r * self.p.ring_outer) + 1))
            y0, y1 = int(max(0, np.floor(b.y_px - r * self.p.ring_outer))), int(min(h, np.ceil(b.y_px + r * self.p.ring_outer) + 1))
            if x0 >= x1 or y0 >= y1:
                continue
            d2 = (xx[y0:y1, x0:x1] - b.x_px) ** 2 + (yy[y0:y1, x0:x1] - b.y_px) ** 2
            idx = (yy[y0:y1, x0:x1] * w + xx[y0:y1, x0:x1])
            disc = idx[d2 <= (r * self.p.disc_fraction) ** 2]
            ring_sel = (d2 >= (r * self.p.ring_inner) ** 2) & (d2 <= (r * self.p.ring_outer) ** 2)
            for o in balls:  # keep neighbouring balls out of the baize estimate
                if o is not b:
                    ring_sel &= ((xx[y0:y1, x0:x1] - o.x_px) ** 2 + (yy[y0:y1, x0:x1] - o.y_px) ** 2) > (o.radius_px * 1.3) ** 2
            ring = idx[ring_sel]
            if b.is_cue:
                cv2.circle(cue_zone, (int(round(b.x_px * self._scale)), int(round(b.y_px * self._scale))),
                           max(1, int(round(self.p.arm_radius_px * self._scale))), 1, -1)
            if len(disc) < 3 or len(ring) < 8:
                continue
            baize = np.median(flat[ring], axis=0)
            differs = np.abs(flat[disc] - baize).max(axis=1) > self.p.baize_tolerance
            if differs.mean() < self.p.min_contrast_share:
                continue
            discs.append(disc[differs])
            base.append(np.broadcast_to(baize, (int(differs.sum()), 3)))
            ballish.append(np.full(int(differs.sum()), len(discs) - 1, np.int32))
        self._cue_zone = (cue_zone > 0) & self._mask
        self._cue_zone_u8 = self._cue_zone.astype(np.uint8) * np.uint8(255)
        self._cue_zone_n = int(self._cue_zone.sum())
        small_ref = cv2.resize(img, self._small_size, interpolation=cv2.INTER_AREA)
        k = 2 * int(max(3, round(self._ball_r_small * 2.5))) + 1
        self._baize_model = (cv2.medianBlur(small_ref, min(k, 255 if k % 2 else k - 1)).astype(np.float32),
                             self._level(small_ref))
        if len(balls):
            self._ball_r_small = float(np.median([b.radius_px for b in balls])) * self._scale
        if not discs:
            self._ref = None
            self._ref_n = 0
            return 0
        self._ref = (np.ascontiguousarray(np.concatenate(discs), np.int64),
                     np.ascontiguousarray(np.concatenate(base), np.float32), np.concatenate(ballish).astype(np.int64))
        self._ref_n = len(discs)
        self._ref_counts = np.bincount(self._ref[2], minlength=self._ref_n).astype(np.float64)
        self._ref_mean = self._level(small_ref)
        self._shift_ref = self._gray(small_ref)
        return self._ref_n

    def _gray(self, small: np.ndarray) -> np.ndarray:
        g = cv2.cvtColor(small, cv2.COLOR_BGR2GRAY).astype(np.float32)
        return g - float(g.mean())

    def picture_shift(self, frame_bgr: np.ndarray) -> Tuple[float, float]:
        """(shift, response): how far (source px) the whole picture moved against the settled
        state's frame, by phase correlation of the downscaled frames (the table's rails,
        cushions, pockets and cloth dominate it: balls or a player moving over them do not
        move its peak, a knocked camera moves all of it), and the peak's strength (0-1).
        (0, 0) without a settled state."""
        if getattr(self, "_shift_ref", None) is None:
            return 0.0, 0.0
        small = cv2.resize(self._check(frame_bgr), self._small_size, interpolation=cv2.INTER_AREA)
        if self._hann is None:
            self._hann = cv2.createHanningWindow(self._small_size, cv2.CV_32F)
        (dx, dy), response = cv2.phaseCorrelate(self._shift_ref, self._gray(small), self._hann)
        return float(np.hypot(dx, dy)) / self._scale, float(response)

    def _start_shift(self, img: np.ndarray, ball_moved: Optional[float], ball_blob: float) -> float:
        """On a frame that looks like a start (a settled ball gone or a ball rolling), how far the
        whole picture moved (``picture_shift``, 0 when its peak is weak): a knocked camera moves it
        all. 0 on other frames, where it is not worth the correlation."""
        if self._ref is None or not (ball_moved > self.p.moved_threshold or ball_blob > 0.0):
            return 0.0
        moved_px, response = self.picture_shift(img)
        return moved_px if response >= SHIFT_MIN_RESPONSE else 0.0

    def clear_reference(self) -> None:
        """Forget the settled state (a shot started, the lights changed): ``ball_moved`` is None."""
        self._ref = None
        self._ref_n = 0

    @property
    def has_reference(self) -> bool:
        return self._ref is not None

    def reset_history(self) -> None:
        """Forget earlier frames (after a gap in the stream): the next sample has no motion."""
        self._history.clear()
        self._recent.clear()
        self._prev_mean = None

    # -- per frame ---------------------------------------------------------------------------------

    def window_change(self, xy_px: np.ndarray, radius_px: np.ndarray, index: Optional[int] = None,
                      reach: float = 1.5) -> np.ndarray:
        """For each ball window (centre (n, 2) source px, radius (n,) px; a disc of ``reach``
        radii), the share of its pixels that changed between frame ``index`` (one of the last
        RECENT_FRAMES measured with their index; None: the last measured) and the one measured
        lag_frames before it (brightness-compensated, as ``motion``); 0 where that history is
        missing or the window lies outside the frame. A tracker's report that a ball moved while
        its window shows no change is the tracker's jitter, not a rolling ball."""
        xy = np.asarray(xy_px, np.float64).reshape(-1, 2)
        rad = np.broadcast_to(np.asarray(radius_px, np.float64), (len(xy),))
        out = np.zeros(len(xy))
        recent = self._recent
        k = len(recent) - 1
        if index is not None:  # the frame asked for is nearly always among the newest
            while k >= 0 and recent[k][0] != index:
                k -= 1
        if k < 1:
            return out
        _, old, old_mean = recent[max(0, k - self.p.lag_frames)]
        _, new, new_mean = recent[k]
        h, w = self._small_size[1], self._small_size[0]
        t = np.float32(self.p.pixel_threshold)
        gain = np.float32(new_mean / old_mean)
        for i, ((x, y), r) in enumerate(zip(xy, rad)):
            if not (np.isfinite(x) and np.isfinite(y) and r > 0):
                continue
            cx, cy, rr = x * self._scale, y * self._scale, max(1.0, reach * r * self._scale)
            x0, x1 = int(max(0, np.floor(cx - rr))), int(min(w, np.ceil(cx + rr) + 1))
            y0, y1 = int(max(0, np.floor(cy - rr))), int(min(h, np.ceil(cy + rr) + 1))
            if x0 >= x1 or y0 >= y1:
                continue
            yy, xx = np.mgrid[y0:y1, x0:x1]
            disc = (xx - cx) ** 2 + (yy - cy) ** 2 <= rr * rr
            if not disc.any():
                continue
            a = new[y0:y1, x0:x1].astype(np.float32)
            b = old[y0:y1, x0:x1].astype(np.float32) * gain
            changed = (np.abs(a - b) > t).any(axis=2)
            out[i] = float(changed[disc].mean())
        return out

    def _check(self, frame_bgr: np.ndarray) -> np.ndarray:
        w, h = self.frame_size
        if not isinstance(frame_bgr, np.ndarray) or frame_bgr.dtype != np.uint8 or frame_bgr.shape != (h, w, 3):
            got = getattr(frame_bgr, "shape", None), getattr(frame_bgr, "dtype", None)
            raise ValueError(f"frame must be ({h}, {w}, 3) uint8 BGR, got shape {got[0]} dtype {got[1]}")
        return frame_bgr

    def _level(self, small: np.ndarray) -> float:
        """The baize's brightness: the median over a fixed sample of baize pixels of the mean
        over B, G, R (an arm or a body over part of the table barely moves it; switched lights
        do). small: the (h, w, 3) uint8 working image; returns 8-bit levels (+1e-3, never 0)."""
        if len(self._level_idx[0]) == 0:
            return float(small.mean()) + 1e-3
        return _level_kernel(small, self._level_idx[0], self._level_idx[1]) / 3.0 + 1e-3

    def measure(self, frame_bgr: np.ndarray, index: Optional[int] = None) -> MotionSample:
        """The motion sample of this frame (and remember the frame for the next ones).

        frame_bgr: (h, w, 3) uint8 BGR of this meter's frame size. index: the frame's source
        index, kept with it for ``window_change`` (None: the frame is not kept for it). Under a millisecond a
        640x480 frame on one core here: both differences are one pass of ``_diff_kernel`` over
        the uint8 working image, and connected regions are labelled only when enough pixels
        changed for a ball-sized one, and only inside the changed pixels' bounding box."""
        img = self._check(frame_bgr)
        small = cv2.resize(img, self._small_size, interpolation=cv2.INTER_AREA)
        mean = self._level(small)
        brightness_change = 0.0 if self._prev_mean is None else abs(mean / self._prev_mean - 1.0)
        self._prev_mean = mean
        motion = 0.0
        cue_motion = 0.0
        ball_blob = 0.0
        roller_blob = 0.0
        if self._history:  # against the frame lag_frames back (fewer while the history fills)
            old, old_mean = self._history[0]
            prev, prev_mean = self._history[-1]
            # Against the previous frame too (``step``): a ball put down by hand changes one
            # frame only, a rolling ball every frame.
            step = np.empty(self._mask_u8.shape, np.uint8)
            lagm = np.empty(self._mask_u8.shape, np.uint8)
            gains = np.array([mean / old_mean, mean / prev_mean], np.float32)
            counts = _diff_kernel(small, old, prev, gains, np.float32(self.p.pixel_threshold), self._mask_u8,
                                  self._cue_zone_u8, step, lagm)
            motion = float(counts[0]) / self._mask_count
            if counts[0]:
                ball_blob = self._ball_blob(step, small, mean, int(counts[2]))
                if self.judge_rollers:
                    roller_blob = self._ball_blob(lagm, small, mean, int(counts[0]))
            if self._cue_zone_n:
                cue_motion = float(counts[1]) / self._cue_zone_n
        self._history.append((small, mean))
        if index is not None:
            self._recent.append((int(index), small, mean))
        ball_moved: Optional[float] = None
        share = 0.0
        n = 0
        if self._ref is not None:
            idx, baize, owner = self._ref
            like = _like_baize_kernel(img.reshape(-1, 3), idx, baize, owner, np.float32(self._ref_mean / mean),
                                      np.float32(self.p.baize_tolerance), self._ref_n)
            gone = like / self._ref_counts
            ball_moved = float(gone.max())
            n = self._ref_n
            share = float((gone > self.p.moved_threshold).mean())
        shift = self._start_shift(img, ball_moved, ball_blob)
        return MotionSample(motion=motion, ball_moved=ball_moved, balls_moved_share=share, cue_motion=cue_motion,
                            brightness_change=brightness_change, n_balls=n, ball_blob=ball_blob,
                            ball_shares=None if self._ref is None else tuple(float(g) for g in gone),
                            roller_blob=roller_blob, picture_shift_px=shift)

    def _ball_blob(self, step: np.ndarray, small: np.ndarray, mean: float, n_changed: int) -> float:
        """The largest changed region that looks like a moving ball, in ball areas (0: none).

        step: (h, w) uint8 0/255 changed pixels inside the baize (``n_changed`` of them);
        small: the (h, w, 3) uint8 working image; mean: its brightness level. Regions touching
        the baize edge are the player's arm or cue and never count. Every region lies inside
        the bounding box of the changed pixels, so labelling and the distance transform run on
        that box grown by one zero pixel (the same labels and distances as on the whole image).
        """
        r = max(self._ball_r_small, 0.5)
        area_ball = np.pi * r * r
        if n_changed < self.p.blob_min_share * area_ball:
            return 0.0  # no region can be large enough
        bx, by, bw, bh = cv2.boundingRect(step)
        h, w = step.shape
        ox, oy = max(0, bx - 1), max(0, by - 1)
        ex, ey = min(w, bx + bw + 1), min(h, by + bh + 1)
        box = step[oy:ey, ox:ex]
        # 16-bit labels: a 320x240 image has at most 19200 8-connected regions, and OpenCV's
        # statistics pass is about 3x faster on them here than on 32-bit ones
        n, labels, stats, _ = cv2.connectedComponentsWithStatsWithAlgorithm(box, 8, cv2.CV_16U, cv2.CCL_DEFAULT)
        if n <= 1:
            return 0.0
        area = stats[:, cv2.CC_STAT_AREA] / area_ball
        extent = np.maximum(stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]) / (2.0 * r)
        ok = (area >= self.p.blob_min_share) & (area <= self.p.blob_max_share) & (extent <= self.p.blob_max_extent)
        ok[0] = False
        if not ok.any():
            return 0.0
        band = self._band[oy:ey, ox:ex]
        ok[labels[band]] = False  # touching the baize edge
        if not ok.any():
            return 0.0
        # thick enough (largest inscribed circle): the tip of a cue sliding to and fro is thin
        dist = cv2.distanceTransform(box, cv2.DIST_L2, 3)
        thick = np.zeros(n, bool)
        thick[labels[dist >= self.p.blob_min_thickness * r]] = True
        ok &= thick
        if not ok.any():
            return 0.0
        pad = int(np.ceil(r)) + 1
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * pad + 1, 2 * pad + 1))
        cand = np.nonzero(ok)[0]
        for k in cand[np.argsort(-area[cand], kind="stable")]:  # the largest passing one is the answer
            x, y = stats[k, cv2.CC_STAT_LEFT], stats[k, cv2.CC_STAT_TOP]
            cw, ch = stats[k, cv2.CC_STAT_WIDTH], stats[k, cv2.CC_STAT_HEIGHT]
            if self._baize_model is not None:
                gx, gy = ox + x, oy + y  # in working-image pixels
                x0, y0 = max(0, gx - pad), max(0, gy - pad)
                x1, y1 = min(w, gx + cw + pad), min(h, gy + ch + pad)
                # the ring window reaches past the labelled box: no region is out there
                comp = self._crop_pad(labels, k, ox, oy, x0, y0, x1, y1)
                ring = (cv2.dilate(comp, kernel) > 0) & (step[y0:y1, x0:x1] == 0) & self._mask[y0:y1, x0:x1]
                n_ring = int(ring.sum())
                if n_ring == 0:
                    continue
                model, model_mean = self._baize_model
                sm = small[y0:y1, x0:x1].astype(np.float32) * np.float32(model_mean / mean)
                baize_like = np.abs(sm - model[y0:y1, x0:x1]).max(axis=2) <= self.p.baize_tolerance
                if float(baize_like[ring].sum()) / n_ring < self.p.blob_ring_baize:
                    continue
            return float(area[k])
        return 0.0

    @staticmethod
    def _crop_pad(labels: np.ndarray, k: int, ox: int, oy: int, x0: int, y0: int, x1: int, y1: int) -> np.ndarray:
        """(y1 - y0, x1 - x0) uint8: 1 where region ``k`` of ``labels`` (a box at ox, oy of the
        working image) lies in the window x0..x1, y0..y1 of the working image, 0 elsewhere."""
        out = np.zeros((y1 - y0, x1 - x0), np.uint8)
        lh, lw = labels.shape
        ax0, ay0 = max(x0, ox), max(y0, oy)
        ax1, ay1 = min(x1, ox + lw), min(y1, oy + lh)
        if ax0 < ax1 and ay0 < ay1:
            out[ay0 - y0:ay1 - y0, ax0 - x0:ax1 - x0] = labels[ay0 - oy:ay1 - oy, ax0 - ox:ax1 - ox] == k
        return out


# -- kernels (NumPy references in tests/appliance/daemon/test_differencing_kernels.py) ----------------------------

@njit(cache=True, nogil=True)
def _level_kernel(small, ys, xs):  # pragma: no cover - compiled
    """The median over the sample pixels (ys[i], xs[i]) of B + G + R (float64, as np.median:
    the mean of the two middle values for an even count). small: (h, w, 3) uint8; ys, xs:
    int64 (n,), n >= 1. A counting sort over the 766 possible sums."""
    hist = np.zeros(766, np.int64)
    n = ys.shape[0]
    for i in range(n):
        y = ys[i]
        x = xs[i]
        hist[np.int64(small[y, x, 0]) + np.int64(small[y, x, 1]) + np.int64(small[y, x, 2])] += 1
    lo_rank = (n - 1) // 2
    hi_rank = n // 2
    seen = 0
    lo = -1
    for v in range(766):
        seen += hist[v]
        if lo < 0 and seen > lo_rank:
            lo = v
        if seen > hi_rank:
            return 0.5 * (lo + v)
    return 0.0


@njit(cache=True, nogil=True)
def _diff_kernel(small, old, prev, gains, threshold, mask, cue_zone, step, lagm):  # pragma: no cover - compiled
    """Both brightness-compensated differences of the working image in one pass.

    small, old, prev: C-contiguous (h, w, 3) uint8 (this frame, lag_frames back, the previous
    one); gains: float32 (2,) brightness ratios this / old and this / prev; threshold: float32
    levels; mask, cue_zone: C-contiguous (h, w) uint8 (nonzero inside). A pixel changed when
    some channel has |this - gain * earlier| > threshold, in float32 as the NumPy reference
    computes it. Fills step (h, w) uint8 (255 where the pixel inside the mask changed against
    prev, else 0) and lagm (h, w) uint8 (the same against old) and returns int64 (3,): changed
    pixels against old inside the mask, changed
    pixels against old inside cue_zone, changed pixels in step. Branch-free over the flat
    arrays (about 3x faster here than a per-channel loop with early exits).
    """
    h, w = mask.shape
    n = h * w
    s = small.reshape(n * 3)
    o = old.reshape(n * 3)
    p = prev.reshape(n * 3)
    m = mask.reshape(n)
    cz = cue_zone.reshape(n)
    st = step.reshape(n)
    lg = lagm.reshape(n)
    g0 = gains[0]
    g1 = gains[1]
    t = threshold
    c0 = 0
    c1 = 0
    c2 = 0
    for i in range(n):
        j = 3 * i
        v0 = np.float32(s[j])
        v1 = np.float32(s[j + 1])
        v2 = np.float32(s[j + 2])
        lag = ((abs(v0 - np.float32(o[j]) * g0) > t) | (abs(v1 - np.float32(o[j + 1]) * g0) > t)
               | (abs(v2 - np.float32(o[j + 2]) * g0) > t))
        stp = ((abs(v0 - np.float32(p[j]) * g1) > t) | (abs(v1 - np.float32(p[j + 1]) * g1) > t)
               | (abs(v2 - np.float32(p[j + 2]) * g1) > t))
        inside = m[i] != 0
        moved = stp & inside
        lag_in = lag & inside
        lg[i] = 255 if lag_in else 0
        c0 += lag_in
        c1 += lag & (cz[i] != 0)
        c2 += moved
        st[i] = 255 if moved else 0
    out = np.empty(3, np.int64)
    out[0] = c0
    out[1] = c1
    out[2] = c2
    return out


@njit(cache=True, nogil=True)
def _like_baize_kernel(pixels, idx, baize, owner, gain, tolerance, n_balls):  # pragma: no cover - compiled
    """Per settled ball, how many of its disc pixels now look like the bare baize around it.

    pixels: (h * w, 3) uint8 view of the frame; idx: int64 (n,) flat pixel indices of the
    discs; baize: float32 (n, 3) the baize colour each is compared with; owner: int64 (n,)
    ball index of each in [0, n_balls); gain: float32 brightness ratio settled / now;
    tolerance: float32 levels. A pixel looks like baize when every channel of gain * pixel is
    within tolerance of the baize (float32, as the NumPy reference). Returns float64 (n_balls,).
    """
    out = np.zeros(n_balls, np.float64)
    for i in range(idx.shape[0]):
        q = idx[i]
        like = True
        for c in range(3):
            if abs(np.float32(pixels[q, c]) * gain - baize[i, c]) > tolerance:
                like = False
        if like:
            out[owner[i]] += 1.0
    return out
