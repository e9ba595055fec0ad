"""Numba kernels shared by both MOLT modes: colour bins, random numbers, histograms, selection.

Private to the tracker (``molt_core.tracker`` is the public API). Every kernel here takes plain
arrays and scalars, never Python objects; randomness comes from an explicit ``rng`` state array
so a run is reproducible for a seed. tests/molt_core/tracker/test_kernels.py holds a slow NumPy
reference for each kernel and compares the two.

Colour bins: a pixel's OpenCV HSV (H 0-179, S and V 0-255) falls into one of ``N_BINS = 128``
bins, 8 hue x 4 saturation x 4 value. Hue bins are shifted by half a bin so that red (which
wraps round H = 0) sits in one bin rather than two.
"""
import math

import numpy as np
from numba import njit

H_BINS = 8
S_BINS = 4
V_BINS = 4
N_BINS = H_BINS * S_BINS * V_BINS
HUE_SHIFT = 11  # half of 180 / H_BINS, rounded down

LUT_BITS = 5  # BGR quantised to 5 bits a channel for the colour look-up table
LUT_SIZE = 1 << (3 * LUT_BITS)

_U32 = 0xFFFFFFFF


# --------------------------------------------------------------------------- colour bins

@njit(cache=True, nogil=True)
def hsv_bin(h, s, v):
    """Bin index (0..N_BINS-1) of one OpenCV HSV pixel."""
    hb = ((h + HUE_SHIFT) % 180) * H_BINS // 180
    return hb * (S_BINS * V_BINS) + (s * S_BINS // 256) * V_BINS + (v * V_BINS // 256)


@njit(cache=True, nogil=True)
def _hsv_to_bins(hsv, out):
    """Fill ``out`` (H, W) uint8 with the bin of every pixel of ``hsv`` (H, W, 3) uint8."""
    for y in range(hsv.shape[0]):
        for x in range(hsv.shape[1]):
            out[y, x] = hsv_bin(np.int64(hsv[y, x, 0]), np.int64(hsv[y, x, 1]), np.int64(hsv[y, x, 2]))


def hsv_to_bins(hsv: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 OpenCV HSV image -> (H, W) uint8 bin-index image."""
    hsv = np.ascontiguousarray(hsv)
    if hsv.dtype != np.uint8 or hsv.ndim != 3 or hsv.shape[2] != 3:
        raise ValueError(f"hsv image must be (H, W, 3) uint8, got {hsv.shape} {hsv.dtype}")
    out = np.empty(hsv.shape[:2], np.uint8)
    _hsv_to_bins(hsv, out)
    return out


def bgr_bin_lut() -> np.ndarray:
    """(LUT_SIZE,) uint8: the bin of each 5-bit-per-channel BGR cell, at the cell's centre.

    Index ``(b >> 3) << 10 | (g >> 3) << 5 | (r >> 3)``. Built with OpenCV's own HSV conversion,
    so it agrees with ``hsv_to_bins(cv2.cvtColor(frame, COLOR_BGR2HSV))`` except for pixels
    within a cell of a bin boundary.
    """
    import cv2

    q = np.arange(1 << LUT_BITS, dtype=np.int64) * (1 << (8 - LUT_BITS)) + (1 << (7 - LUT_BITS))
    b, g, r = np.meshgrid(q, q, q, indexing="ij")
    bgr = np.stack([b.ravel(), g.ravel(), r.ravel()], axis=1).astype(np.uint8).reshape(-1, 1, 3)
    hsv = cv2.cvtColor(bgr, cv2.COLOR_BGR2HSV).reshape(1, -1, 3)
    return hsv_to_bins(np.ascontiguousarray(hsv)).reshape(LUT_SIZE)


@njit(cache=True, nogil=True)
def lut_bin(frame, lut, y, x):
    """Bin of frame pixel (y, x) through the BGR look-up table."""
    idx = ((np.int64(frame[y, x, 0]) >> 3) << 10) | ((np.int64(frame[y, x, 1]) >> 3) << 5) | (np.int64(frame[y, x, 2]) >> 3)
    return lut[idx]


@njit(cache=True, nogil=True)
def _bins_via_lut(frame, lut, x0, y0, x1, y1, out):
    """Bins of frame[y0:y1, x0:x1] (BGR uint8) into out[y0:y1, x0:x1] through ``lut``."""
    for y in range(y0, y1):
        for x in range(x0, x1):
            out[y, x] = lut_bin(frame, lut, y, x)


def bins_via_lut(frame: np.ndarray, lut: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 BGR frame -> (H, W) uint8 bins through the look-up table (whole frame)."""
    out = np.empty(frame.shape[:2], np.uint8)
    _bins_via_lut(frame, lut, 0, 0, frame.shape[1], frame.shape[0], out)
    return out


# --------------------------------------------------------------------------- random numbers

@njit(cache=True, nogil=True)
def rng_next(rng):
    """Advance the xorshift32 state ``rng[0]`` (int64 holding a uint32) and return it (1..2^32-1)."""
    x = rng[0]
    x ^= (x << 13) & _U32
    x ^= x >> 17
    x ^= (x << 5) & _U32
    rng[0] = x
    return x


@njit(cache=True, nogil=True)
def rng_uniform(rng):
    """A float64 uniform in (0, 1) from the xorshift32 state."""
    return rng_next(rng) * (1.0 / 4294967296.0)


@njit(cache=True, nogil=True)
def rng_disc(rng, radius):
    """A point (dx, dy) uniform in the disc of ``radius`` (rejection from the square)."""
    while True:
        u = 2.0 * rng_uniform(rng) - 1.0
        v = 2.0 * rng_uniform(rng) - 1.0
        if u * u + v * v <= 1.0:
            return u * radius, v * radius


def rng_state(seed: int) -> np.ndarray:
    """(1,) int64 xorshift32 state for a seed (any int; 0 maps to a fixed non-zero state)."""
    s = (int(seed) * 2654435761 + 0x9E3779B9) & _U32
    return np.array([s if s != 0 else 0x1234567], dtype=np.int64)


def disc_table(n: int) -> np.ndarray:
    """(n, 2) float64 points uniform in the unit disc, the same for every run (a fixed-seed
    xorshift32 stream through ``rng_disc``)."""
    out = np.zeros((n, 2))
    fill_disc(rng_state(20240601), 1.0, out)
    return out


@njit(cache=True, nogil=True)
def fill_disc(rng, radius, out):
    """Test helper: fill out (N, 2) with successive rng_disc draws."""
    for i in range(out.shape[0]):
        dx, dy = rng_disc(rng, radius)
        out[i, 0] = dx
        out[i, 1] = dy


# --------------------------------------------------------------------------- histograms

@njit(cache=True, nogil=True)
def window_bounds(cx, cy, half, w, h):
    """Clipped pixel bounds [x0, x1) x [y0, y1) of the square of ``half`` about round(cx, cy)."""
    ix = int(math.floor(cx + 0.5))
    iy = int(math.floor(cy + 0.5))
    x0 = max(ix - half, 0)
    x1 = min(ix + half + 1, w)
    y0 = max(iy - half, 0)
    y1 = min(iy + half + 1, h)
    return x0, x1, y0, y1


@njit(cache=True, nogil=True)
def window_hist(bins, cx, cy, half, hist):
    """Normalised histogram of the square window about (cx, cy) into ``hist`` (N_BINS,) float64.

    Returns the pixel count (0 when the window is wholly outside the frame; hist is then zero).
    """
    hist[:] = 0.0
    x0, x1, y0, y1 = window_bounds(cx, cy, half, bins.shape[1], bins.shape[0])
    n = 0
    for y in range(y0, y1):
        for x in range(x0, x1):
            hist[bins[y, x]] += 1.0
            n += 1
    if n > 0:
        inv = 1.0 / n
        for b in range(hist.shape[0]):
            hist[b] *= inv
    return n


@njit(cache=True, nogil=True)
def bhattacharyya(p, q):
    """Bhattacharyya coefficient sum(sqrt(p * q)) of two normalised histograms, in [0, 1]."""
    s = 0.0
    for b in range(p.shape[0]):
        s += math.sqrt(p[b] * q[b])
    return min(s, 1.0)


@njit(cache=True, nogil=True)
def _disc_hist(bins, cx, cy, radius, hist):
    """Normalised histogram of the pixels within ``radius`` of (cx, cy); returns the count."""
    hist[:] = 0.0
    h, w = bins.shape
    x0 = max(int(math.floor(cx - radius)), 0)
    x1 = min(int(math.ceil(cx + radius)) + 1, w)
    y0 = max(int(math.floor(cy - radius)), 0)
    y1 = min(int(math.ceil(cy + radius)) + 1, h)
    r2 = radius * radius
    n = 0
    for y in range(y0, y1):
        for x in range(x0, x1):
            if (x - cx) * (x - cx) + (y - cy) * (y - cy) <= r2:
                hist[bins[y, x]] += 1.0
                n += 1
    if n > 0:
        for b in range(hist.shape[0]):
            hist[b] /= n
    return n


def disc_hist(bins: np.ndarray, cx: float, cy: float, radius: float) -> np.ndarray:
    """(N_BINS,) float64 normalised histogram of the bins within ``radius`` px of (cx, cy)."""
    hist = np.zeros(N_BINS)
    _disc_hist(bins, float(cx), float(cy), float(radius), hist)
    return hist
