"""The motion meter's kernels against slow, obvious NumPy references, and the whole meter
against the float32 NumPy meter it replaced (same samples on the same frames)."""
import dataclasses

import cv2
import numpy as np
import pytest

from appliance.daemon import differencing as motion
from appliance.daemon.differencing import MotionMeter, MotionParams
from appliance.daemon.shots import MotionSample
from tests.appliance.daemon.test_differencing import BALLS, GEOM, H, W, frame, settled


class ReferenceMeter(MotionMeter):
    """The meter as it was before the kernels: float32 NumPy over the working image, labels
    and the distance transform over the whole image. The settled state is the same code."""

    def _level(self, small):
        px = small[self._level_idx]
        return float(np.median(px.astype(np.float32).mean(axis=1))) + 1e-3

    def measure(self, frame_bgr):
        img = self._check(frame_bgr)
        small = cv2.resize(img, self._small_size, interpolation=cv2.INTER_AREA).astype(np.float32)
        mean = self._level(small)
        brightness_change = 0.0 if self._prev_mean is None else abs(mean / self._prev_mean - 1.0)
        self._prev_mean = mean
        motion_, cue_motion, ball_blob, roller_blob = 0.0, 0.0, 0.0, 0.0
        if self._history:
            old, old_mean = self._history[0]
            diff = np.abs(small - old * (mean / old_mean)).max(axis=2) > self.p.pixel_threshold
            changed = diff & self._mask
            motion_ = float(changed.sum()) / self._mask_count
            if motion_ > 0:
                prev, prev_mean = self._history[-1]
                step = (np.abs(small - prev * (mean / prev_mean)).max(axis=2) > self.p.pixel_threshold) & self._mask
                ball_blob = self._reference_blob(step, small, mean)
                if self.judge_rollers:
                    roller_blob = self._reference_blob(changed, small, mean)
            zone_n = int(self._cue_zone.sum()) if self._cue_zone is not None else 0
            if zone_n:
                cue_motion = float((diff & self._cue_zone).sum()) / zone_n
        self._history.append((small, mean))
        ball_moved, share, n, shares = None, 0.0, 0, None
        if self._ref is not None:
            idx, baize, owner = self._ref
            pix = img.reshape(-1, 3)[idx].astype(np.float32) * (self._ref_mean / mean)
            like_baize = np.abs(pix - baize).max(axis=1) <= self.p.baize_tolerance
            gone = np.bincount(owner, weights=like_baize.astype(np.float64), minlength=self._ref_n) / self._ref_counts
            ball_moved, n, shares = float(gone.max()), self._ref_n, tuple(float(g) for g in gone)
            share = float((gone > self.p.moved_threshold).mean())
        shift = self._start_shift(img, ball_moved, ball_blob)  # the meter's own code, not a kernel
        return MotionSample(motion=motion_, ball_moved=ball_moved, balls_moved_share=share, cue_motion=cue_motion,
                            brightness_change=brightness_change, n_balls=n, ball_blob=ball_blob,
                            ball_shares=shares, roller_blob=roller_blob, picture_shift_px=shift)

    def _reference_blob(self, changed, small, mean):
        n, labels, stats, _ = cv2.connectedComponentsWithStats(changed.astype(np.uint8), connectivity=8)
        if n <= 1:
            return 0.0
        touching = np.zeros(n, bool)
        touching[np.unique(labels[self._band])] = True
        dist = cv2.distanceTransform(changed.astype(np.uint8), cv2.DIST_L2, 3)
        thick = np.zeros(n, np.float32)
        np.maximum.at(thick, labels.ravel(), dist.ravel())
        r = max(self._ball_r_small, 0.5)
        area_ball = np.pi * r * r
        best = 0.0
        pad = int(np.ceil(r)) + 1
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * pad + 1, 2 * pad + 1))
        h, w = changed.shape
        model, model_mean = self._baize_model
        baize_like = np.abs(small * (model_mean / mean) - model).max(axis=2) <= self.p.baize_tolerance
        for k in range(1, n):
            if touching[k]:
                continue
            area = stats[k, cv2.CC_STAT_AREA] / area_ball
            extent = max(stats[k, cv2.CC_STAT_WIDTH], stats[k, cv2.CC_STAT_HEIGHT]) / (2.0 * r)
            if not (self.p.blob_min_share <= area <= self.p.blob_max_share and extent <= self.p.blob_max_extent
                    and thick[k] >= self.p.blob_min_thickness * r):
                continue
            x, y = stats[k, cv2.CC_STAT_LEFT], stats[k, cv2.CC_STAT_TOP]
            x0, y0 = max(0, x - pad), max(0, y - pad)
            x1, y1 = min(w, x + stats[k, cv2.CC_STAT_WIDTH] + pad), min(h, y + stats[k, cv2.CC_STAT_HEIGHT] + pad)
            comp = (labels[y0:y1, x0:x1] == k).astype(np.uint8)
            ring = (cv2.dilate(comp, kernel) > 0) & ~changed[y0:y1, x0:x1] & self._mask[y0:y1, x0:x1]
            if ring.sum() == 0 or baize_like[y0:y1, x0:x1][ring].mean() < self.p.blob_ring_baize:
                continue
            best = max(best, float(area))
        return best


def _scene():
    """A stream with everything the meter must tell apart: still and noisy frames, a ball rolling
    away and another put down, two balls rolling at once, an arm over the cushion, a cue tip
    sliding, the lights dimmed and brightened, a ball at the edge of the frame's baize."""
    frames = [frame(noise=2.0, seed=s) for s in range(4)]
    for k in range(6):  # the cue ball rolls right, the red down
        balls = [(200.0 + 12 * k, 200.0, BALLS[0][2], True), (400.0, 300.0 + 9 * k, BALLS[1][2], False)] + BALLS[2:]
        frames.append(frame(balls, noise=2.0, seed=10 + k))
    arm = [(0, 150), (230, 180), (230, 230), (0, 260)]
    frames += [frame(arm=arm, seed=20), frame(arm=[(0, 150), (260, 190), (260, 240), (0, 260)], seed=21)]
    frames += [frame(arm=[(0, 236), (x, 238), (x, 242), (0, 244)]) for x in (170, 185, 175)]
    frames += [frame(gain=g, noise=1.0, seed=30) for g in (0.8, 0.8, 1.15, 1.3, 1.0)]
    frames += [frame(BALLS + [(560.0, 100.0, (30, 30, 200), False)], noise=2.0, seed=40 + k) for k in range(3)]
    return frames


def _same(a: MotionSample, b: MotionSample, where: str) -> None:
    for f in dataclasses.fields(MotionSample):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if x is None or y is None:
            assert x is y, f"{where}: {f.name} {x} != {y}"
        elif isinstance(x, tuple):
            assert len(x) == len(y) and all(abs(u - v) <= 1e-6 for u, v in zip(x, y)), f"{where}: {f.name} {x} != {y}"
        else:
            assert abs(x - y) <= 1e-6 * max(1.0, abs(x)), f"{where}: {f.name} {x} != {y}"


@pytest.mark.parametrize("lag,rollers", [(1, False), (3, False), (3, True)])
def test_the_meter_reports_what_the_numpy_meter_reported(lag, rollers):
    fast = MotionMeter((W, H), GEOM, MotionParams(lag_frames=lag))
    ref = ReferenceMeter((W, H), GEOM, MotionParams(lag_frames=lag))
    fast.judge_rollers = ref.judge_rollers = rollers
    assert fast.set_reference(frame(), settled()) == ref.set_reference(frame(), settled())
    seen_blob = seen_motion = seen_roller = 0
    for i, img in enumerate(_scene()):
        a, b = fast.measure(img), ref.measure(img)
        _same(a, b, f"frame {i}")
        seen_blob += b.ball_blob > 0
        seen_motion += b.motion > 0
        seen_roller += b.roller_blob > 0
    # the scene exercises the figures (a comparison of zeros would prove nothing)
    assert seen_blob >= 3 and seen_motion >= 10
    assert (seen_roller >= 3) if rollers else seen_roller == 0


def _ref_diff(small, old, prev, gains, t, mask, cue):
    sf = small.astype(np.float32)
    lag = (np.abs(sf - old.astype(np.float32) * gains[0]) > t).any(axis=2)
    stp = (np.abs(sf - prev.astype(np.float32) * gains[1]) > t).any(axis=2)
    inside, cz = mask != 0, cue != 0
    counts = [int((lag & inside).sum()), int((lag & cz).sum()), int((stp & inside).sum())]
    return counts, np.where(stp & inside, 255, 0).astype(np.uint8), np.where(lag & inside, 255, 0).astype(np.uint8)


@pytest.mark.parametrize("gain", [(1.0, 1.0), (1.0731, 0.9137), (0.5, 1.9)])
def test_diff_kernel_matches_numpy(gain):
    rng = np.random.default_rng(3)
    h, w = 37, 53
    small = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    old = np.clip(small.astype(int) + rng.integers(-30, 31, (h, w, 3)), 0, 255).astype(np.uint8)
    prev = np.clip(small.astype(int) + rng.integers(-25, 26, (h, w, 3)), 0, 255).astype(np.uint8)
    mask = (rng.random((h, w)) < 0.7).astype(np.uint8) * 255
    cue = ((rng.random((h, w)) < 0.2) & (mask > 0)).astype(np.uint8)
    gains = np.array(gain, np.float32)
    step = np.full((h, w), 7, np.uint8)
    lagm = np.full((h, w), 7, np.uint8)
    counts = motion._diff_kernel(small, old, prev, gains, np.float32(18), mask, cue, step, lagm)
    want, want_step, want_lag = _ref_diff(small, old, prev, gains, np.float32(18), mask, cue)
    assert counts.tolist() == want
    assert np.array_equal(step, want_step) and np.array_equal(lagm, want_lag)
    assert 0 < want[0] < mask.astype(bool).sum()


@pytest.mark.parametrize("n", [1, 2, 7, 1000, 1001])
def test_level_kernel_is_the_median_of_channel_sums(n):
    rng = np.random.default_rng(n)
    small = rng.integers(0, 256, (40, 50, 3), dtype=np.uint8)
    ys = rng.integers(0, 40, n).astype(np.int64)
    xs = rng.integers(0, 50, n).astype(np.int64)
    want = float(np.median(small[ys, xs].astype(np.int64).sum(axis=1)))
    assert motion._level_kernel(small, ys, xs) == want


def test_like_baize_kernel_matches_numpy():
    rng = np.random.default_rng(5)
    img = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    pixels = img.reshape(-1, 3)
    idx = rng.choice(30 * 40, 300, replace=False).astype(np.int64)
    baize = (pixels[idx].astype(np.float32) + rng.normal(0, 25, (300, 3))).astype(np.float32)
    owner = np.sort(rng.integers(0, 6, 300)).astype(np.int64)
    gain, tol = np.float32(1.04), np.float32(30)
    like = np.abs(pixels[idx].astype(np.float32) * gain - baize).max(axis=1) <= tol
    want = np.bincount(owner, weights=like.astype(np.float64), minlength=6)
    got = motion._like_baize_kernel(pixels, idx, baize, owner, gain, tol, 6)
    assert np.array_equal(got, want)
    assert 0 < want.sum() < 300
