"""The two tracker cores behind ``MoltTracker``: array set-up, per-frame calls, track assembly.

Private to ``molt_core.tracker``. ``PaperCore`` drives ``paper.py`` (the paper as written);
``ShippedCore`` drives ``shipped.py``. Both record one (n_balls, NO) row block per frame and
turn it into ``TrackArrays`` on demand.
"""
from typing import Dict, List, Optional, Tuple

import cv2
import numpy as np

from molt_core.geometry import BaizeGeometry
from molt_core.tracker import exposure as me
from molt_core.tracker import fit as mf
from molt_core.tracker import layout as ml
from molt_core.tracker import paper as mp
from molt_core.tracker import shipped as ms
from molt_core.tracker import streak as mk
from molt_core.tracker.kernels import N_BINS, bgr_bin_lut, bins_via_lut, disc_hist, hsv_to_bins, rng_state, window_hist
from molt_core.tracker.params import TrackArrays
from molt_core.tracker.search import (
    B0_SLOT,
    C_MAX,
    K_MAX,
    M_BG,
    N_MEMO,
    N_TAB,
    T_BAIZE,
    T_LIKE,
    T_SLOT,
    T_SQRTP,
    T_STREAK,
    make_geo,
)

_LUT = None


def shared_lut() -> np.ndarray:
    """The BGR -> bin look-up table, built once a process."""
    global _LUT
    if _LUT is None:
        _LUT = bgr_bin_lut()
    return _LUT


def _pockets_px(params, geom: BaizeGeometry) -> np.ndarray:
    """(P, 3) float64 pocket circles in pixels: centre x, y and radius."""
    if not params.pockets_mm:
        return np.zeros((0, 3))
    p = np.asarray(params.pockets_mm, dtype=np.float64)
    c = geom.mm_to_px(p[:, :2])
    return np.ascontiguousarray(np.column_stack([c, p[:, 2] * geom.px_per_mm()]))


class _Core:
    """Common bookkeeping: ids, per-frame outputs, TrackArrays assembly."""

    mode = ""

    def __init__(self, params, balls, frame: np.ndarray) -> None:
        self.params = params
        self.frame_size = (frame.shape[1], frame.shape[0])
        self.ids = [b[0] for b in balls]
        self.colours = [b[1] for b in balls]
        self.radii = [b[4] for b in balls]
        self.frames: List[int] = []
        self._outs: List[np.ndarray] = []
        self._swaps: List[int] = []

    def record(self, frame_index: int) -> None:
        self.frames.append(frame_index)
        self._outs.append(self._out_block())
        self._swaps.append(self._swaps_this_frame())

    def _swaps_this_frame(self) -> int:
        return 0

    def latest(self, back: int) -> Tuple[int, np.ndarray]:
        """(frame index, its output block) of the ``back``-th most recent recorded frame
        (clamped to the first); columns x, y, z, potted, uncertain[, in pocket]."""
        k = max(0, len(self.frames) - 1 - max(0, int(back)))
        return int(self.frames[k]), self._outs[k]

    def _stack(self) -> np.ndarray:
        """(n_frames, n_balls, 5): x, y, z, potted, uncertain."""
        return np.stack(self._outs, axis=0)

    def result(self):
        data = self._stack()
        frames = np.asarray(self.frames, dtype=np.int64)
        out = {}
        for i, bid in enumerate(self.ids):
            d = data[:, i]
            out[bid] = TrackArrays(bid, self.colours[i], float(self.radii[i]), frames.copy(),
                                   np.ascontiguousarray(d[:, 0:2]), d[:, 2].copy(), d[:, 3] > 0.5, d[:, 4] > 0.5)
        return out

    def quality(self) -> dict:
        data = self._stack()
        unc = data[:, :, 4] > 0.5
        on_table = data[:, :, 3] < 0.5
        uncertain = {bid: [int(self.frames[f]) for f in np.flatnonzero(unc[:, i])] for i, bid in enumerate(self.ids)}
        n_on = int(on_table.sum())
        seen = 1.0 - (float((unc & on_table).sum()) / n_on if n_on else 0.0)
        recovered = 0
        for i in range(unc.shape[1]):
            u = unc[:, i]
            recovered += int(np.sum(u[:-1] & ~u[1:] & on_table[1:, i]))
        return {"mode": self.mode, "uncertain_frames": uncertain, "swaps_corrected": int(sum(self._swaps)),
                "lost_recovered": recovered, "confidence": float(round(max(0.0, min(1.0, seen)), 4))}


class PaperCore(_Core):
    """The paper as written: whole frame to HSV, binned, every tracker histogrammed."""

    mode = "paper"

    def __init__(self, params, seed: int, frame: np.ndarray, balls, geom: BaizeGeometry) -> None:
        super().__init__(params, balls, frame)
        nb = len(balls)
        counts = [params.trackers_for(b[0]) for b in balls]
        n_total = int(sum(c[0] for c in counts))
        self.pop = np.zeros((n_total, 4))
        self.ball_i = np.zeros((nb, 4), np.int64)
        self.ball_f = np.zeros((nb, 3))
        self.model = np.zeros((nb, N_BINS))
        bins = hsv_to_bins(cv2.cvtColor(frame, cv2.COLOR_BGR2HSV))
        off = 0
        for i, (bid, _colour, x, y, r) in enumerate(balls):
            n, radius = counts[i]
            half = max(1, int(round(r)))
            self.ball_i[i] = (off, n, half, mp.ON_TABLE)
            self.ball_f[i] = (0.0, radius, params.diameter_mm_for(bid, r))
            window_hist(bins, x, y, half, self.model[i])
            self.pop[off:off + n] = (x, y, 1.0, 1.0)   # Procedure 4: every tracker on the ball, weights 1
            off += n
        self.pockets = _pockets_px(params, geom)
        self.cfg = np.array([params.alpha, geom.diagonal_px(), 1.0 / geom.px_per_mm()])
        self.rng = rng_state(seed)
        self.out = np.zeros((nb, 4))
        # Procedure 3 runs Update/Get_Best/Resample on the first frame too
        mp.paper_frame(bins, self.pop, self.ball_i, self.ball_f, self.model, self.pockets, self.cfg, self.rng, self.out)

    def step(self, frame: np.ndarray, gap: int) -> None:
        bins = hsv_to_bins(cv2.cvtColor(frame, cv2.COLOR_BGR2HSV))
        mp.paper_frame(bins, self.pop, self.ball_i, self.ball_f, self.model, self.pockets, self.cfg, self.rng, self.out)

    def _out_block(self) -> np.ndarray:
        blk = np.zeros((len(self.ids), 5))
        blk[:, :4] = self.out
        return blk


def geo_block(params, geom: BaizeGeometry) -> np.ndarray:
    """The kernels' geo block (search.make_geo) of this table and baize."""
    L, W = params.table_size_mm
    return make_geo(L, W, geom.h_px_to_mm(), params.pockets_mm)


def _lut_bins(bgr: np.ndarray) -> np.ndarray:
    """Bins of (N, 3) uint8 BGR colours through the shared look-up table."""
    b = bgr.astype(np.int64)
    return shared_lut()[((b[:, 0] >> 3) << 10) | ((b[:, 1] >> 3) << 5) | (b[:, 2] >> 3)]


FIT_HALVES = np.array([0.5, 0.3])  # silhouette windows, fractions of the radius: a first and a narrow pass
FIT_RAYS = 32
FIT_STEP_PX = 0.5       # px between samples along a ray (the detector samples every 0.25 px; 0.5 costs half and
                        # moved MOTP by under 0.003 px on the realistic accuracy run)
FIT_TAPS = mf.silhouette_taps(FIT_STEP_PX)
FIT_LOCK_FRAMES = 8      # fits a lock's report averages before it stays put
FIT_LOCK_TOL = 0.6       # a fit this many lock tolerances from its lock's mean starts the mean again
FIT_RESET_WEIGHT = -1.0  # the caller's centre of a ball locked at the reset, in fits (< 0: never refitted)
# A ball the motion says is streaked is reported from its silhouette when the frames are free of
# noise (the first frame after the reset differs from the reset still by at most FIT_SHARP_NOISE
# grey levels rms at the light samples) and the fit follows its edges within FIT_SHARP_RMS of its
# radius: the shutter froze it. Measured on renders at balls faster than 2 radii a frame: clean
# 0.004-0.015 radii (the tracker's fits; 0.012 at the true centres); streaked (realistic, hard)
# 0.035 and up at the true centres, but one realistic fit 0.012 (a part-streak), hence the noise
# test: frame-to-frame noise clean 0.0, realistic 1.7-1.9, hard 2.4-2.7.
FIT_SHARP_RMS = 0.02
FIT_SHARP_NOISE = 0.5
# On noise-free frames a fit is limited by its sampling, not by noise: twice the rays, every
# 0.25 px along them (four times the work of a fit; the figures: docs/tuning.md).
FIT_SHARP_RAYS = 64
FIT_SHARP_STEP_PX = 0.25
FIT_SHARP_TAPS = mf.silhouette_taps(FIT_SHARP_STEP_PX)

# A streaked mover (over streak.STREAK_MIN radii of streak) reports the middle of its streak
# (streak.py) on frames that are noisy (over FIT_SHARP_NOISE: a noise-free frame freezes or
# fits it already) but not beyond STREAK_NOISE grey levels rms: that measure's edges are the
# middles of ramps whose slope is the ball's colour contrast over the streak's length, and on
# noisier frames (hard renders, 2.5-3.0; realistic 1.6-2.0) it scatters more than the tracker's
# streak centre, with the exposure measured or not (the figures: docs/tuning.md).
STREAK_NOISE = 2.25

STREAK_COVERAGE = np.linspace(0.1, 1.0, 10)  # the ball's share of a blurred pixel's exposure
STREAK_LIGHT = (0.55, 0.7, 0.85, 1.0, 1.15, 1.3)  # light falling off or brighter away from the table's middle


def ball_tables(frame: np.ndarray, bins0: np.ndarray, balls, geom: BaizeGeometry,
                frame_size: Tuple[int, int]) -> np.ndarray:
    """(n_balls, N_TAB, N_BINS) float64 per-ball tables from the reset frame and its bins.

    The baize histogram comes from the baize (inset by the largest radius) away from every ball;
    each ball's model from the square inscribed in it (the window the search scores); its
    likelihood row from its disc: p_ball / (p_ball + p_baize); its streak row from its disc's
    colours mixed with the baize's median colour at every coverage in ``STREAK_COVERAGE`` and
    every light level in ``STREAK_LIGHT``.
    """
    w, h = frame_size
    rmax = max(b[4] for b in balls)
    mask = geom.mask(frame_size, inset_px=rmax) > 0
    yy, xx = np.mgrid[0:h, 0:w]
    for (_bid, _c, x, y, r) in balls:
        mask &= (xx - x) ** 2 + (yy - y) ** 2 > (1.6 * r + 2.0) ** 2
    if mask.sum() < 50:
        mask = geom.mask(frame_size) > 0
    g = np.bincount(bins0[mask].ravel(), minlength=N_BINS).astype(np.float64)
    g /= max(g.sum(), 1.0)
    baize_bgr = np.median(frame[mask].reshape(-1, 3), axis=0)
    tabs = np.zeros((len(balls), N_TAB, N_BINS))
    for i, (_bid, _c, x, y, r) in enumerate(balls):
        half = max(1, int(round(0.7 * r)))
        p = np.zeros(N_BINS)
        window_hist(bins0, x, y, half, p)
        order = np.argsort(-p, kind="mergesort")
        keep = []
        mass = 0.0
        for bn in order[:K_MAX]:
            if p[bn] <= 0.0:
                break
            keep.append(int(bn))
            mass += p[bn]
            if mass >= 0.97:
                break
        tabs[i, T_SLOT, :] = -1.0
        for j, bn in enumerate(keep):
            tabs[i, T_SLOT, bn] = j
            tabs[i, T_SQRTP, j] = np.sqrt(p[bn] / mass)
        # what a window of bare baize would score: near 1 for a ball the colour of the cloth
        tabs[i, T_SQRTP, B0_SLOT] = min(float(sum(tabs[i, T_SQRTP, j] * np.sqrt(g[bn]) for j, bn in enumerate(keep))), 0.95)
        pd = disc_hist(bins0, x, y, max(r - 0.5, 1.0))
        tabs[i, T_LIKE] = np.where(pd > 0, pd / (pd + g + 1e-9), 0.0)
        disc = (xx - x) ** 2 + (yy - y) ** 2 <= max(r - 0.5, 1.0) ** 2
        px = frame[disc].reshape(-1, 3).astype(np.float64)
        mix = np.concatenate([k * (a * px + (1.0 - a) * baize_bgr) for a in STREAK_COVERAGE for k in STREAK_LIGHT])
        sb = np.bincount(_lut_bins(np.clip(mix + 0.5, 0, 255).astype(np.uint8)), minlength=N_BINS) / len(mix)
        tabs[i, T_STREAK] = ((sb >= 0.005) & (g < 0.005)).astype(np.float64)
        tabs[i, T_BAIZE] = (g >= 0.002).astype(np.float64)
    return tabs


N_LIGHT_SAMPLES = 512


def empty_table(frame: np.ndarray, balls, geom: BaizeGeometry, frame_size: Tuple[int, int]):
    """The empty-table background and the pixels that measure the light.

    Returns ((H, W, 3) float64 BGR: the reset frame with every ball and its shadow painted out
    from the cloth around it; (N, 2) float64 x, y: up to N_LIGHT_SAMPLES baize pixels spread
    over the table, away from every ball).
    """
    w, h = frame_size
    hole = np.zeros((h, w), np.uint8)
    for (_bid, _c, x, y, r) in balls:
        cv2.circle(hole, (int(round(x)), int(round(y))), int(np.ceil(2.2 * r + 2.0)), 255, -1)
    bg = cv2.inpaint(frame, hole, 3, cv2.INPAINT_TELEA).astype(np.float64)
    rmax = max(b[4] for b in balls)
    ok = (geom.mask(frame_size, inset_px=2.0 * rmax) > 0)
    yy, xx = np.mgrid[0:h, 0:w]
    for (_bid, _c, x, y, r) in balls:
        ok &= (xx - x) ** 2 + (yy - y) ** 2 > (3.0 * r) ** 2
    ys, xs = np.nonzero(ok)
    if len(xs) == 0:
        return bg, np.zeros((0, 2))
    pick = np.linspace(0, len(xs) - 1, min(N_LIGHT_SAMPLES, len(xs))).round().astype(np.int64)
    return bg, np.column_stack([xs[pick], ys[pick]]).astype(np.float64)


def frame_noise(frame: np.ndarray, xy: np.ndarray, ref: np.ndarray) -> float:
    """Grey levels rms by which a frame differs from the reset still at baize pixels xy (N, 2)
    int64 (ref (N, 3) float64 their reset colours), each channel's median change (the light)
    taken out and changes clipped to +-20 (a ball or an arm passing); 0 with no pixels."""
    if len(xy) == 0:
        return 0.0
    d = frame[xy[:, 1], xy[:, 0]].astype(np.float64) - ref
    d = np.clip(d - np.median(d, axis=0), -20.0, 20.0)
    return float(np.sqrt(np.mean(d * d)))


class ShippedCore(_Core):
    """MOLT as shipped (shipped.py): one kernel call a frame for every ball."""

    mode = "shipped"

    def __init__(self, params, seed: int, frame: np.ndarray, balls, geom: BaizeGeometry,
                 moving: Optional[Dict[str, Tuple[float, float]]] = None) -> None:
        super().__init__(params, balls, frame)
        nb = len(balls)
        w, h = self.frame_size
        self.lut = shared_lut()
        bins0 = bins_via_lut(frame, self.lut)
        self.tabs = ball_tables(frame, bins0, balls, geom, self.frame_size)
        counts = [params.trackers_for(b[0]) for b in balls]
        self.ball_f = np.zeros((nb, ml.NF))
        self.ball_i = np.zeros((nb, ml.NI), np.int64)
        ppm = geom.px_per_mm()
        off = 0
        for i, (bid, _colour, x, y, r) in enumerate(balls):
            n, radius = counts[i]
            f = self.ball_f[i]
            f[ml.F_X], f[ml.F_Y] = x, y
            f[ml.F_R] = r
            f[ml.F_RE] = radius
            f[ml.F_LX], f[ml.F_LY], f[ml.F_LN] = x, y, 1.0
            f[ml.F_SX], f[ml.F_SY] = x, y
            f[ml.F_B:ml.F_B + 6] = (x, y, x, y, x, y)
            f[ml.F_DIAM] = params.diameter_mm_for(bid, r)
            f[ml.F_OX], f[ml.F_OY] = x, y
            f[ml.F_RMM] = r / ppm
            f[ml.F_H] = 0.85  # a typical match of a still ball, until its own is measured
            bi = self.ball_i[i]
            bi[ml.I_OFF], bi[ml.I_N] = off, n
            bi[ml.I_K] = int((self.tabs[i, T_SLOT] >= 0).sum())
            bi[ml.I_HALF] = max(1, int(round(0.7 * r)))
            bi[ml.I_CUE] = 1 if bid == "white" else 0
            bi[ml.I_POCKET] = -1
            bi[ml.I_SEEN] = 1
            off += n
        flags = 0
        for name, bit in (("hard_bodies", ml.HARD), ("motion_prior", ml.MOTION), ("blur_model", ml.BLUR),
                          ("subpixel", ml.SUBPX), ("still_lock", ml.LOCK), ("pot_from_path", ml.POTPATH),
                          ("recovery", ml.RECOVER)):
            if getattr(params, name):
                flags |= bit
        cfg = np.zeros(ml.P_GEO)
        cfg[ml.P_ALPHA] = params.alpha
        cfg[ml.P_HFOUND] = params.h_found
        cfg[ml.P_HLOST] = params.h_lost
        cfg[ml.P_RSMIN] = params.narrow_radius_px
        cfg[ml.P_RSSPEED] = params.narrow_radius_per_speed
        cfg[ml.P_SIGMIN] = params.sigma_min_px
        cfg[ml.P_EXPOSURE] = params.exposure_fraction
        cfg[ml.P_LOCKTOL] = params.lock_tolerance_px
        cfg[ml.P_FLAGS] = flags
        cfg[ml.P_GAP] = 1.0
        cfg[ml.P_BLURW] = params.blur_weight
        cfg[ml.P_POTN] = params.pot_confirm_frames
        cfg[ml.P_CONTACT] = params.contact_margin_px
        cfg[ml.P_GROW] = params.recovery_growth
        cfg[ml.P_SINK] = max(self.ball_f[:, ml.F_DIAM]) / 4.0   # sink out of sight in four frames
        cfg[ml.P_LOSTWIDE] = params.lost_wide_frames
        cfg[ml.P_RSLOCK] = params.locked_radius_px
        cfg[ml.P_SIGWIDE] = max(params.cue_exploration_radius_px, params.other_exploration_radius_px)
        cfg[ml.P_FGTHR] = params.foreground_threshold
        geo = geo_block(params, geom)
        bg, samples = empty_table(frame, balls, geom, self.frame_size)
        self._light_xy = samples.astype(np.int64)
        self._light_ref = frame[self._light_xy[:, 1], self._light_xy[:, 0]].astype(np.float64)
        self.sharp_rms: Optional[float] = None   # set on the first step (frame_noise), with the fits' sampling
        self.fit_sampling = (FIT_RAYS, FIT_STEP_PX, FIT_TAPS)
        self.streak_fit = False   # set on the first step (frame_noise): streaked movers from streak.py
        # the shutter's share of the frame interval: assumed, and with the blur model measured as movers streak
        self.expo = me.ExposureEstimate(params.exposure_fraction, nb)
        self.expo_vel = np.zeros((nb, 2))
        cfg[ml.P_SAMPLES] = ml.P_GEO + len(geo)
        self.cfg = np.ascontiguousarray(np.concatenate([cfg, geo, [len(samples)], samples.ravel()]))
        self.ctr = np.zeros(4, np.int64)
        self.ctr[0] = rng_state(seed)[0]
        self.sat = np.zeros((h + 1, w + 1, C_MAX), np.int32)
        self.memo = np.zeros((h, w, N_MEMO))
        self.memo[:, :, M_BG:M_BG + 3] = bg
        ms.anchor_locks(frame, self.lut, self.tabs, self.ball_f, self.ball_i, self.cfg, self.memo)
        for i, bid in enumerate(self.ids):
            if moving and bid in moving:
                _start_rolling(self.ball_f[i], self.ball_i[i], moving[bid])
        self.out = np.zeros((nb, ml.NO))
        self.out[:, ml.O_X] = self.ball_f[:, ml.F_X]
        self.out[:, ml.O_Y] = self.ball_f[:, ml.F_Y]
        self.out[:, ml.O_H] = 1.0
        self.out[:, ml.O_FOUND] = 1.0
        # the silhouette fits (circle_fit, fit.py): last frame's per ball, the sums of each lock
        f = self.ball_f
        self.fit_state = mf.new_state(f[:, [ml.F_LX, ml.F_LY]], f[:, ml.F_R], f[:, ml.F_DIAM], f[:, ml.F_LN],
                                      FIT_RESET_WEIGHT, FIT_LOCK_FRAMES)

    def step(self, frame: np.ndarray, gap: int) -> None:
        if self.sharp_rms is None:
            noise = frame_noise(frame, self._light_xy, self._light_ref)
            self.sharp_rms = FIT_SHARP_RMS if noise <= FIT_SHARP_NOISE else 0.0
            self.streak_fit = FIT_SHARP_NOISE < noise <= STREAK_NOISE
            if self.sharp_rms > 0.0:
                self.fit_sampling = (FIT_SHARP_RAYS, FIT_SHARP_STEP_PX, FIT_SHARP_TAPS)
        self.cfg[ml.P_GAP] = float(gap)
        # the fits take the measured exposure; the motion prior's streak tests (cfg P_EXPOSURE) keep
        # the assumption they were tuned at (the measured one lost accuracy: docs/tuning.md)
        exposure = self.expo.value
        ms.shipped_frame(frame, self.lut, self.tabs, self.ball_f, self.ball_i, self.cfg, self.ctr,
                          self.sat, self.memo, self.out)
        if self.params.circle_fit:
            rays, step, taps = self.fit_sampling
            mf.report_fits(frame, self.ball_f, self.ball_i, self.out, self.fit_state, FIT_HALVES, rays, step, taps,
                           FIT_LOCK_FRAMES, FIT_LOCK_TOL * self.params.lock_tolerance_px,
                           exposure if self.params.blur_model else 0.0, self.params.still_lock,
                           self.sharp_rms)
            if self.params.blur_model and self.streak_fit:
                # noisy frames: a streaked mover's centre is its streak's middle (streak.py)
                mk.report_streaks(frame, self.ball_f, self.ball_i, self.out, self.memo, exposure,
                                  FIT_RAYS, FIT_STEP_PX, FIT_TAPS)
        if self.params.blur_model and self.params.exposure_measured:
            self.expo_vel[:] = self.expo.velocity(self.out, gap)
            me.measure_streaks(frame, self.memo, self.ball_f, self.ball_i, self.out, self.expo_vel, self.expo.l2)
            self.expo.update(self.out, gap)

    def _out_block(self) -> np.ndarray:
        o = self.out
        return np.column_stack([o[:, ml.O_X], o[:, ml.O_Y], o[:, ml.O_Z], o[:, ml.O_POTTED], o[:, ml.O_UNCERTAIN],
                                o[:, ml.O_INPOCKET]])

    def _swaps_this_frame(self) -> int:
        return int(self.ball_i[:, ml.I_SWAP].sum())

    def _stack(self) -> np.ndarray:
        data = super()._stack().copy()
        back_date_pots(data)
        if self.params.recovery:
            _fill_gaps(data)
        return data[:, :, :5]


def _start_rolling(f: np.ndarray, bi: np.ndarray, v: Tuple[float, float]) -> None:
    """In place: a ball rolling at the reset (a recording cut in mid-shot) is not locked where
    it is, its motion prior is its velocity (px/frame), and a cue ball's cue has done its work."""
    bi[ml.I_LOCKED] = 0
    f[ml.F_LN] = 0.0
    f[ml.F_VX], f[ml.F_VY] = float(v[0]), float(v[1])
    if bi[ml.I_CUE] == 1:
        f[ml.F_CUEN] = -1.0


def back_date_pots(data: np.ndarray) -> None:
    """In place: a potted ball is potted from the frame its path entered the pocket mouth (the
    run of in-mouth and unseen frames just before the pot was decided), z sinking over it. The
    unseen frames of that run report where the ball was last seen, in the mouth, as the pot
    does: while it was unseen the tracker coasted it on its velocity, reflected off the cushion
    line behind the mouth, which puts a sinking ball back up the table."""
    nf, nb, _ = data.shape
    for i in range(nb):
        pot = np.flatnonzero(data[:, i, 3] > 0.5)
        if len(pot) == 0:
            continue
        g = int(pot[0])
        f = g
        while f > 1 and (data[f - 1, i, 5] > 0.5 or data[f - 1, i, 4] > 0.5):
            f -= 1
        if f < g:
            unseen = f + np.flatnonzero(data[f:g, i, 4] > 0.5)
            data[unseen, i, 0:2] = data[g, i, 0:2]
            data[f:g, i, 3] = 1.0
            data[f:g, i, 4] = 0.0
            data[f:g, i, 2] = data[g, i, 2] * np.arange(1, g - f + 1) / (g - f + 1)


def _fill_gaps(data: np.ndarray) -> None:
    """In place: positions of uncertain runs between two sightings interpolated linearly."""
    nf, nb, _ = data.shape
    for i in range(nb):
        unc = data[:, i, 4] > 0.5
        pot = data[:, i, 3] > 0.5
        f = 0
        while f < nf:
            if not unc[f]:
                f += 1
                continue
            g = f
            while g < nf and unc[g]:
                g += 1
            if f > 0 and g < nf and not pot[g]:
                a = data[f - 1, i, 0:2]
                b = data[g, i, 0:2]
                t = (np.arange(f, g) - (f - 1)) / float(g - (f - 1))
                data[f:g, i, 0:2] = a + t[:, None] * (b - a)
            f = g
