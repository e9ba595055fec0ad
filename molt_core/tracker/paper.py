"""The paper-faithful MOLT (Procedures 3-7 of the paper, Section 3.2), every improvement off.

This is the baseline the shipped tracker is measured against; it is deliberately the paper as
written and deliberately straightforward (the whole frame converted to HSV and binned, every
tracker's window histogrammed pixel by pixel, populations fully sorted), so do not "fix" it.

Reading of the procedures, where the paper leaves room:

- Procedure 5 copies the previous best tracker (tracker 1) "for comparison with the trackers of
  the current frame" and updates trackers 2..n. We keep tracker 1 as that copy: Procedure 7
  leaves its centre where the best was, and in Procedure 5 it is scored on the current frame like
  the others (distance 0 to itself), so the best can stay put when nothing better is found. Not
  re-scoring it would let a stale weight freeze the track for ever.
- Histogram weight: Bhattacharyya coefficient sum(sqrt(p q)) of the ball's initial window
  histogram and the tracker window's (8 x 4 x 4 HSV bins), the window a square of half-size
  round(ball radius) about the rounded tracker centre ("Size ... acting as a radius").
- Distance weight: 1 - |centre - previous best| / baize diagonal, clipped to [0, 1].
- Procedure 6 sorts each population by total weight (stable, best first).
- Procedure 7 draws the new centres uniformly in the disc of the exploration radius about bt1 for
  t <= 0.5 n, bt2 for 0.5 n < t <= 0.8 n and bt3 beyond (t counted from 1; t = 1 is the copy).
- Pockets: a ball whose best centre lies inside a pocket circle is "over a pocket": from the
  next frame its z falls by ``sink_step_mm`` a frame (Procedure 5's else branch) (the paper's "one unit", one pixel at the table's scale),
  its population is no longer resampled or scored, and it is potted once z <= -diameter.

Arrays (structure of arrays, one row per ball b, trackers of ball b in pop[off_b : off_b + n_b]):

- ``bins`` (H, W) uint8 bin image of the frame; ``model`` (n_balls, N_BINS) float64 histograms.
- ``pop`` (n_trackers_total, 4) float64: x_px, y_px, histogram weight, total weight.
- ``ball_i`` (n_balls, 4) int64: offset, n, window half-size px, state (0 table, 1 sinking, 2 potted).
- ``ball_f`` (n_balls, 3) float64: z_mm, exploration radius px, diameter_mm.
- ``pockets`` (n_pockets, 3) float64: centre x_px, y_px, radius px.
- ``params`` (3,) float64: alpha, baize diagonal px, sink step mm per frame.
- ``rng`` (1,) int64 xorshift32 state; ``out`` (n_balls, 4) float64: x_px, y_px, z_mm, potted.
"""
import math

import numpy as np
from numba import njit

from molt_core.tracker.kernels import N_BINS, bhattacharyya, rng_disc, window_hist

P_X, P_Y, P_HIST, P_TOTAL = 0, 1, 2, 3
B_OFF, B_N, B_HALF, B_STATE = 0, 1, 2, 3
F_Z, F_RADIUS, F_DIAM = 0, 1, 2
ON_TABLE, SINKING, POTTED = 0, 1, 2


@njit(cache=True, nogil=True)
def _update_population(bins, pop, off, n, half, model_b, alpha, diag, hist):
    """Procedure 5 for one population: score every tracker against the current frame."""
    bx = pop[off, P_X]
    by = pop[off, P_Y]
    for t in range(off, off + n):
        window_hist(bins, pop[t, P_X], pop[t, P_Y], half, hist)
        hw = bhattacharyya(model_b, hist)
        d = math.sqrt((pop[t, P_X] - bx) ** 2 + (pop[t, P_Y] - by) ** 2)
        dw = max(0.0, 1.0 - d / diag)
        pop[t, P_HIST] = hw
        pop[t, P_TOTAL] = alpha * hw + (1.0 - alpha) * dw


@njit(cache=True, nogil=True)
def _sort_population(pop, off, n):
    """Procedure 6 for one population: stable sort by total weight, best first."""
    keys = -pop[off:off + n, P_TOTAL]
    order = np.argsort(keys, kind="mergesort")
    block = pop[off:off + n].copy()
    for i in range(n):
        pop[off + i] = block[order[i]]


@njit(cache=True, nogil=True)
def _resample_population(pop, off, n, radius, rng):
    """Procedure 7 for one population: 50/30/20 % of new centres about the three best."""
    b1x, b1y = pop[off, P_X], pop[off, P_Y]
    i2 = off + 1 if n > 1 else off
    i3 = off + 2 if n > 2 else i2
    b2x, b2y = pop[i2, P_X], pop[i2, P_Y]
    b3x, b3y = pop[i3, P_X], pop[i3, P_Y]
    for t in range(2, n + 1):  # t = 1 keeps the copy of the best
        if t <= n * 0.5:
            cx, cy = b1x, b1y
        elif t <= n * 0.8:
            cx, cy = b2x, b2y
        else:
            cx, cy = b3x, b3y
        dx, dy = rng_disc(rng, radius)
        pop[off + t - 1, P_X] = cx + dx
        pop[off + t - 1, P_Y] = cy + dy


@njit(cache=True, nogil=True)
def _over_pocket(x, y, pockets):
    for p in range(pockets.shape[0]):
        if (x - pockets[p, 0]) ** 2 + (y - pockets[p, 1]) ** 2 <= pockets[p, 2] ** 2:
            return True
    return False


@njit(cache=True, nogil=True)
def _paper_frame(bins, pop, ball_i, ball_f, model, pockets, params, rng, out):
    """One frame of Procedure 3 (Update, Get_Best, Resample) for every population."""
    alpha = params[0]
    diag = params[1]
    step = params[2]
    hist = np.zeros(N_BINS)
    for b in range(ball_i.shape[0]):
        off = ball_i[b, B_OFF]
        n = ball_i[b, B_N]
        if ball_i[b, B_STATE] == ON_TABLE:
            _update_population(bins, pop, off, n, ball_i[b, B_HALF], model[b], alpha, diag, hist)
            _sort_population(pop, off, n)
        elif ball_i[b, B_STATE] == SINKING:
            if ball_f[b, F_Z] > -ball_f[b, F_DIAM]:
                ball_f[b, F_Z] -= step
            if ball_f[b, F_Z] <= -ball_f[b, F_DIAM]:
                ball_i[b, B_STATE] = POTTED
        out[b, 0] = pop[off, P_X]
        out[b, 1] = pop[off, P_Y]
        out[b, 2] = ball_f[b, F_Z]
        out[b, 3] = 1.0 if ball_i[b, B_STATE] == POTTED else 0.0
        if ball_i[b, B_STATE] == ON_TABLE:
            if _over_pocket(pop[off, P_X], pop[off, P_Y], pockets):
                ball_i[b, B_STATE] = SINKING  # z starts falling from the next frame (Procedure 5)
            else:
                _resample_population(pop, off, n, ball_f[b, F_RADIUS], rng)


def paper_frame(bins, pop, ball_i, ball_f, model, pockets, params, rng, out) -> None:
    """Checked entry to the paper-faithful frame kernel (arrays as in the module docstring)."""
    _check("bins", bins, np.uint8, 2)
    _check("pop", pop, np.float64, 2, 4)
    _check("ball_i", ball_i, np.int64, 2, 4)
    _check("ball_f", ball_f, np.float64, 2, 3)
    _check("model", model, np.float64, 2, N_BINS)
    _check("pockets", pockets, np.float64, 2, 3)
    _check("params", params, np.float64, 1)
    _check("rng", rng, np.int64, 1)
    _check("out", out, np.float64, 2, 4)
    nb = ball_i.shape[0]
    if not (ball_f.shape[0] == model.shape[0] == out.shape[0] == nb):
        raise ValueError(f"ball_i, ball_f, model and out must have one row per ball ({nb})")
    if int((ball_i[:, B_OFF] + ball_i[:, B_N]).max(initial=0)) > pop.shape[0] or int(ball_i[:, B_N].min(initial=1)) < 1:
        raise ValueError("ball_i offsets/counts must address rows of pop, at least one tracker a ball")
    _paper_frame(bins, pop, ball_i, ball_f, model, pockets, params, rng, out)


def _check(name, a, dtype, ndim, last=None) -> None:
    if not isinstance(a, np.ndarray) or a.dtype != dtype or a.ndim != ndim:
        got = f"{a.dtype} ndim {a.ndim}" if isinstance(a, np.ndarray) else type(a).__name__
        raise ValueError(f"{name} must be a {ndim}-d {np.dtype(dtype).name} array, got {got}")
    if last is not None and a.shape[-1] != last:
        raise ValueError(f"{name} must have {last} columns, got shape {a.shape}")
    if not a.flags.c_contiguous:
        raise ValueError(f"{name} must be C-contiguous")
