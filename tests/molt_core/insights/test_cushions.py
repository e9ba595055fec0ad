"""Cushion contacts of slow balls that show no velocity jump (molt_core.insights.cushions).

A hand-made track (the white alone but for a still red): struck at frame 5, rolling into the
bottom cushion; there its normal velocity turns from in to ``-e`` times it linearly over a few
frames (a soft cushion: the independent renders' slow balls arrive at a few mm per frame and turn
round over two or three frames), then it rolls to rest. Each frame is the mean position over a
0.7 frame exposure, plus 0.3 mm of noise."""
from typing import Tuple

import numpy as np
import pytest

from molt_core.geometry import nominal_geometry
from molt_core.insights import analyse_shot
from molt_core.insights.cushions import sample_bounce, slow_cushions
from molt_core.shot import BallTrack, ShotTrack
from molt_core.table import modality_preset

ROLL_MM_FRAME2 = 0.245   # 0.01 g at 20 fps


def _shot(turn_frames: float, e: float, v0=(-3.0, 9.0), start=(900.0, 780.0), stop_short_mm: float = None,
          n: int = 60, seed: int = 0, noise_mm: float = 0.3) -> Tuple[object, ShotTrack, float]:
    """(modality, shot, the time in frames the white first touched the cushion line, None if it
    never did). stop_short_mm: instead of reaching the cushion, the white is slowed to rest that
    far from its line (a ball rolling to rest beside a cushion)."""
    mod = modality_preset("snooker")
    r = mod.ball("white").radius_mm
    line = mod.table.width_mm - r
    dt = 0.01
    ts = np.arange(0.0, n + 1.0, dt)
    p, v = np.array(start, float), np.zeros(2)
    path = np.empty((len(ts), 2))
    touched, turn = None, None
    if stop_short_mm is not None:
        # a deceleration that brings it to rest stop_short_mm from the line
        v0 = np.asarray(v0, float)
        dist = (line - stop_short_mm - start[1]) / (v0[1] / np.linalg.norm(v0))
        dec = float(np.linalg.norm(v0)) ** 2 / (2.0 * dist)
    else:
        dec = ROLL_MM_FRAME2
    for i, t in enumerate(ts):
        if abs(t - 5.0) < 0.5 * dt:
            v = np.array(v0, float)
        if stop_short_mm is None and turn is None and v[1] > 0 and p[1] >= line:
            touched, turn = t, (t, v[1])
        if turn is not None and t - turn[0] <= turn_frames:
            v[1] = turn[1] * (1.0 - (t - turn[0]) / turn_frames * (1.0 + e))
        else:
            sp = float(np.linalg.norm(v))
            if sp > 0:
                v = v * max(sp - dec * dt, 0.0) / sp
        p = p + v * dt
        path[i] = p
    k = int(round(0.7 / dt))
    frames = np.arange(n)
    mm = np.stack([path[int(round(f / dt)):int(round(f / dt)) + k].mean(axis=0) for f in frames])
    mm = mm + np.random.default_rng(seed).normal(0.0, noise_mm, mm.shape)
    size = (mod.table.length_mm, mod.table.width_mm)
    geom = nominal_geometry((640, 480), size, mod.camera.px_per_mm(640))
    red = np.tile([300.0, 300.0], (n, 1))
    balls = [BallTrack("white", "white", 8.0, frames, geom.mm_to_px(mm), mm, np.zeros(n), np.zeros(n, bool)),
             BallTrack("red_1", "red", 8.0, frames, geom.mm_to_px(red), red, np.zeros(n), np.zeros(n, bool))]
    return mod, ShotTrack("snooker", 20.0, (640, 480), n, geom.corners(), size, balls, {}), touched


def _cushions(shot, mod):
    _, events, _ = analyse_shot(shot, mod)
    return [e for e in events if e["type"] == "cushion"]


@pytest.mark.parametrize("seed", range(6))
def test_a_slow_ball_turned_round_by_a_soft_cushion_is_one_contact_at_its_frame(seed):
    """Arriving at 4.4 mm per frame, turned round over 2.5 frames and sent back at 0.6 of that,
    with 0.6 mm of noise: the fit bends through the turn with no velocity jump at the line
    (before: no cushion on three of these six)."""
    mod, shot, touched = _shot(2.5, 0.6, seed=seed, noise_mm=0.6)
    got = _cushions(shot, mod)
    assert [e["cushion"] for e in got] == ["bottom"], got
    assert abs(got[0]["frame"] - touched) <= 2.0, (got, touched)


@pytest.mark.parametrize("turn_frames, e", [(1.0, 0.6), (2.0, 0.6), (3.0, 0.3), (3.0, 0.6)])
def test_slow_bounces_stay_one_contact_each(turn_frames, e):
    """Quicker turns, which the velocity jumps show, and slower ones: one cushion, at its frame
    (the turn the fit leaves after a jump reading's bounce is no second one)."""
    mod, shot, touched = _shot(turn_frames, e)
    got = _cushions(shot, mod)
    assert [g["cushion"] for g in got] == ["bottom"], got
    assert abs(got[0]["frame"] - touched) <= 2.0, (got, touched)


@pytest.mark.parametrize("short_mm", [8.0, 15.0])
def test_a_ball_rolling_to_rest_beside_a_cushion_touches_nothing(short_mm):
    """Slowed to rest 8 or 15 mm short of the line: no cushion."""
    mod, shot, touched = _shot(3.0, 0.0, stop_short_mm=short_mm)
    assert touched is None
    assert _cushions(shot, mod) == []


def test_a_ball_rolling_along_a_cushion_touches_nothing():
    """Rolling parallel to the bottom cushion 3 mm off its line, with noise: no turn, no contact."""
    mod = modality_preset("snooker")
    r = mod.ball("white").radius_mm
    _, shot, _ = _shot(3.0, 0.0, v0=(-9.0, 0.0), start=(1200.0, mod.table.width_mm - r - 3.0), noise_mm=0.6)
    assert _cushions(shot, mod) == []


def test_no_turn_is_read_on_a_noisy_track():
    """slow_cushions itself: the soft turn above is read; the same motion with sigma over
    0.15 radii (a track the tracker lost) gives nothing."""
    mod, shot, touched = _shot(2.5, 0.6, seed=0, noise_mm=0.6)
    motions = {}
    analyse_shot(shot, mod, progress=lambda b, m, i: motions.__setitem__(b, m))
    m = motions["white"]
    r = mod.ball("white").radius_mm
    found = slow_cushions(m, r, mod.table.length_mm, mod.table.width_mm, 0.6 * r, 1.0)
    assert [k for _, k, _ in found] == [2] and abs(round(found[0][0]) - touched) <= 2.0
    import dataclasses
    assert slow_cushions(dataclasses.replace(m, sigma=0.2 * r), r, mod.table.length_mm, mod.table.width_mm,
                         0.6 * r, 1.0) == []


def test_sample_bounce_reads_the_samples_round_a_short_jump():
    """sample_bounce on samples alone (a ball hit and off the bottom cushion within a frame: the
    jump the short pieces give sits off the contact): the sample at the line between one coming
    in and one going out is the contact; none when it is 30 mm off the line, when the samples do
    not turn, or when they move faster than a ball can (a track flipping between two balls)."""
    import dataclasses

    from molt_core.insights.ball_motion import BallMotion
    r, L, W = 25.5, 1854.0, 935.0
    line = W - r
    t = np.arange(10.0, 16.0)
    ys = np.array([line - 120.0, line - 80.0, line - 40.0, line - 2.0, line - 45.0, line - 90.0])
    y = np.column_stack([np.linspace(900.0, 1000.0, len(t)), ys])
    m = BallMotion(t, None, [], 0.5, np.ones(len(t)), y)
    got = sample_bounce(m, 13.4, r, L, W, 15.3, 1.0, 20.0)
    assert got is not None and got[0] == 13.0 and got[1] == 2
    off = dataclasses.replace(m, y=y - [0.0, 30.0])
    assert sample_bounce(off, 13.4, r, L, W, 15.3, 1.0, 20.0) is None
    flat = dataclasses.replace(m, y=np.column_stack([y[:, 0], np.minimum(ys, line - 2.0) * 0 + line - 2.0]))
    assert sample_bounce(flat, 13.4, r, L, W, 15.3, 1.0, 20.0) is None
    fast = dataclasses.replace(m, y=np.column_stack([np.array([0.0, 700.0, 0.0, 700.0, 0.0, 700.0]) + 100.0, ys]))
    assert sample_bounce(fast, 13.4, r, L, W, 15.3, 1.0, 20.0) is None
