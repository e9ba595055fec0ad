"""Synthetic shots with exact truth for the insights tests (independent of molt_core.sim).

A small time-stepped physics (sliding and rolling friction, equal-mass ball collisions, cushion
reflection, pots at the pocket hole circle, the cushions open in front of a set-back hole)
records every event with its time; the track is sampled at frame times, projected to pixels
through a nominal baize geometry and given tracker-like noise (Gaussian jitter plus occasional
outliers, in pixels).
"""
from typing import Dict, Sequence, Tuple

import numpy as np

from molt_core.geometry import nominal_geometry
from molt_core.shot import BallTrack, ShotTrack
from molt_core.table import Modality

G = 9810.0
MU_SLIDE, MU_ROLL, E_BALL, E_CUSHION = 0.2, 0.01, 0.95, 0.8
CUSHIONS = ("top", "right", "bottom", "left")


def _mouths(tab) -> list:
    """(pocket index, cushion point x, y, half opening) of each pocket whose hole is set back
    from its cushion point (TableSpec.*_pocket_setback_mm != 0): the cushions are open there
    (corners 1.35 radius from the corner, sides one radius either side, as the simulator's
    jaws) to a ball rolling into the hole. Empty for holes centred on the lines."""
    out = []
    for k, p in enumerate(tab.pockets()):
        if tuple(p.centre_mm) != tuple(p.line_mm):
            half = 1.35 * p.radius_mm if p.kind == "corner" else p.radius_mm
            out.append((k, float(p.line_mm[0]), float(p.line_mm[1]), half))
    return out


def _next_event(pos, vel, r, on, moving, L, W, pockets, mouths=()):
    """Earliest (time, kind, ball, other) of linear motion from now: cushion line, pocket mouth
    or ball contact; (inf, None, -1, -1) when none. ``mouths`` (``_mouths``): no cushion contact
    in a set-back hole's opening for a ball whose path enters that hole."""
    best = (np.inf, None, -1, -1)
    mv = np.flatnonzero(moving)
    if not len(mv):
        return best
    p, v, rr = pos[mv], vel[mv], r[mv]
    lims = np.stack([rr, L - rr, W - rr, rr], axis=1)
    axis = np.array([1, 0, 1, 0])
    sign = np.array([-1.0, 1.0, 1.0, -1.0])
    va = v[:, axis]
    with np.errstate(divide="ignore", invalid="ignore"):
        tc = np.where(va * sign > 0, (lims - p[:, axis]) / va, np.inf)
    tc = np.where(tc < 0, 0.0, tc)
    for kp, lx, ly, half in mouths:
        d = p - pockets[kp, :2]
        bb = np.sum(d * v, axis=1)
        cc = np.sum(d * d, axis=1) - pockets[kp, 2] ** 2
        enters = (cc <= 0) | ((bb < 0) & (bb * bb - np.sum(v * v, axis=1) * cc >= 0))
        for j, on_line in enumerate((ly == 0.0, lx == L, ly == W, lx == 0.0)):
            if on_line:
                along = 0 if j in (0, 2) else 1
                with np.errstate(invalid="ignore"):
                    q = p[:, along] + v[:, along] * np.where(np.isfinite(tc[:, j]), tc[:, j], 0.0)
                tc[enters & (np.abs(q - (lx, ly)[along]) < half), j] = np.inf
    k = np.unravel_index(np.argmin(tc), tc.shape)
    if tc[k] < best[0]:
        best = (float(tc[k]), "cushion", int(mv[k[0]]), int(k[1]))
    if len(pockets):
        c, rp = pockets[:, :2], pockets[:, 2]
        d = p[:, None, :] - c[None]
        a = np.sum(v * v, axis=1)[:, None]
        bb = np.sum(d * v[:, None, :], axis=2)
        cc = np.sum(d * d, axis=2) - rp[None] ** 2
        disc = bb * bb - a * cc
        with np.errstate(invalid="ignore", divide="ignore"):
            tp = np.where(cc <= 0, 0.0, np.where((bb < 0) & (disc >= 0), (-bb - np.sqrt(np.maximum(disc, 0))) / a, np.inf))
        k = np.unravel_index(np.argmin(tp), tp.shape)
        if tp[k] < best[0]:
            best = (float(tp[k]), "pot", int(mv[k[0]]), int(k[1]))
    d = pos[None, :, :] - p[:, None, :]
    w = vel[None, :, :] - v[:, None, :]
    bb = np.sum(d * w, axis=2)
    a = np.sum(w * w, axis=2)
    cc = np.sum(d * d, axis=2) - (rr[:, None] + r[None, :]) ** 2
    disc = bb * bb - a * cc
    ok = on[None, :] & (bb < 0) & (disc >= 0) & (mv[:, None] != np.arange(len(r))[None, :])
    with np.errstate(invalid="ignore", divide="ignore"):
        tb = np.where(ok, np.maximum((-bb - np.sqrt(np.maximum(disc, 0))) / a, 0.0), np.inf)
    k = np.unravel_index(np.argmin(tb), tb.shape)
    if tb[k] < best[0]:
        best = (float(tb[k]), "collision", int(mv[k[0]]), int(k[1]))
    return best


def simulate(mod: Modality, pos0: np.ndarray, vel0: np.ndarray, roll0: np.ndarray, dt: float = 0.004,
             t_max: float = 12.0) -> dict:
    """Balls of ``mod`` (in order) from pos0 (n, 2) mm with vel0 / roll0 (n, 2) mm/s at t = 0.

    Motion is linear inside each step, events are found exactly within it, friction acts at
    the end of the step. Returns t (T,), pos (T, n, 2), on (T, n), events
    [(type, t, a, b, x, y, dv)] (dv: the velocity change of a collision or cushion, mm/s) and
    speed (T, n) mm/s.
    """
    tab = mod.table
    L, W = tab.length_mm, tab.width_mm
    r = np.array([b.radius_mm for b in mod.balls])
    n = len(r)
    pos, vel, roll = pos0.astype(float).copy(), vel0.astype(float).copy(), roll0.astype(float).copy()
    on = np.ones(n, bool)
    moving = np.linalg.norm(vel, axis=1) + np.linalg.norm(roll, axis=1) > 0
    pockets = np.array([(p.centre_mm[0], p.centre_mm[1], p.radius_mm) for p in tab.pockets()]).reshape(-1, 3)
    mouths = _mouths(tab)
    ts, ps, ons, sp, events = [], [], [], [], []
    t = 0.0
    while t < t_max:
        ts.append(t)
        ps.append(pos.copy())
        ons.append(on.copy())
        sp.append(np.linalg.norm(vel, axis=1))
        if not np.any(moving):
            break
        slip = np.linalg.norm(vel - roll, axis=1)
        if not np.any(moving & (slip > 3.5 * MU_SLIDE * G * dt)):
            # Every moving ball rolls: straight lines with constant deceleration, taken in long
            # exact steps while no contact is near (the linear look-ahead is an underestimate).
            tc = _next_event(pos, vel, r, on, moving, L, W, pockets, mouths)[0]
            h = min(0.02, tc)
            if h > 2 * dt:
                a = MU_ROLL * G
                for i in np.flatnonzero(moving):
                    spd = np.linalg.norm(vel[i])
                    u = vel[i] / spd
                    stop = spd / a
                    if stop <= h:
                        pos[i] += u * (spd * stop - 0.5 * a * stop * stop)
                        vel[i] = roll[i] = 0.0
                        moving[i] = False
                        events.append(("rest", t + stop, i, -1, pos[i, 0], pos[i, 1], 0.0))
                    else:
                        pos[i] += u * (spd * h - 0.5 * a * h * h)
                        vel[i] = roll[i] = u * (spd - a * h)
                t += h
                continue
        rem = dt
        for _guard in range(20):
            tc, kind, i, k = _next_event(pos, vel, r, on, moving, L, W, pockets, mouths)
            best = min(tc, rem)
            pos[moving] += vel[moving] * best
            rem -= best
            if tc > best or kind is None:
                break
            te = t + dt - rem
            if kind == "cushion":
                axis = 0 if k in (1, 3) else 1
                dv = (1.0 + E_CUSHION) * abs(vel[i, axis])
                vel[i, axis] *= -E_CUSHION
                roll[i, axis] *= -0.3
                events.append(("cushion", te, i, k, pos[i, 0], pos[i, 1], dv))
            elif kind == "pot":
                on[i] = moving[i] = False
                vel[i] = roll[i] = 0.0
                events.append(("pot", te, i, k, pos[i, 0], pos[i, 1], 0.0))
            else:
                j = k
                nrm = (pos[j] - pos[i]) / np.linalg.norm(pos[j] - pos[i])
                app = (vel[i] - vel[j]) @ nrm
                imp = 0.5 * (1 + E_BALL) * app
                vel[i] -= imp * nrm
                vel[j] += imp * nrm
                moving[i] = moving[j] = True
                cp = pos[i] + nrm * r[i]
                events.append(("collision", te, min(i, j), max(i, j), cp[0], cp[1], abs(imp)))
        t += dt
        for i in np.flatnonzero(moving):
            slip = vel[i] - roll[i]
            s = np.linalg.norm(slip)
            if s > 3.5 * MU_SLIDE * G * dt:
                dv = MU_SLIDE * G * dt / s
                vel[i] -= dv * slip
                roll[i] += 2.5 * dv * slip
            else:
                v = (5 * vel[i] + 2 * roll[i]) / 7
                s = np.linalg.norm(v)
                if s <= MU_ROLL * G * dt:
                    vel[i] = roll[i] = 0.0
                    moving[i] = False
                    events.append(("rest", t - dt + s / (MU_ROLL * G), i, -1, pos[i, 0], pos[i, 1], 0.0))
                else:
                    vel[i] = roll[i] = v * (s - MU_ROLL * G * dt) / s
    return {"t": np.asarray(ts), "pos": np.asarray(ps), "on": np.asarray(ons), "events": events,
            "speed": np.asarray(sp)}


def aim(cue: Sequence[float], obj: Sequence[float], target: Sequence[float], r: float) -> np.ndarray:
    """Unit direction for the cue ball to send ``obj`` towards ``target`` (ghost-ball aim)."""
    obj, target, cue = np.asarray(obj, float), np.asarray(target, float), np.asarray(cue, float)
    d = (target - obj) / np.linalg.norm(target - obj)
    ghost = obj - 2 * r * d
    u = ghost - cue
    return u / np.linalg.norm(u)


def make_shot(mod: Modality, placed: Dict[str, Tuple[float, float]], cue_id: str, cue_vel: Tuple[float, float],
              roll_ratio: float = 0.0, fps: float = 20.0, pre_frames: int = 6, post_frames: int = 10,
              noise_px: float = 0.0, outlier_rate: float = 0.0, seed: int = 0,
              frame_size: Tuple[int, int] = (640, 480), exposure_s: float = 0.0) -> Tuple[ShotTrack, dict]:
    """A shot: the balls named in ``placed`` (others absent), ``cue_id`` struck at frame pre_frames.

    roll_ratio: rolling velocity as a fraction of the cue velocity (0 stun, 1 natural roll,
    negative screw). exposure_s: each sample is the ball's centre averaged over an exposure this
    long centred on its frame time (the centroid of a blurred streak, as the independent renders'
    truth), 0: the centre at the frame time. Returns (ShotTrack with noise, truth) where truth has events (frame, t_s,
    type, balls, x_mm, y_mm, pocket/cushion), per-ball initial/peak speed (m/s), distance (mm)
    and speed at every frame (m/s).
    """
    ids = list(placed)
    balls = tuple(mod.ball(i) for i in ids)
    sub = mod.with_changes(balls=balls, min_balls=1)
    n = len(ids)
    pos0 = np.array([placed[i] for i in ids], float)
    vel0 = np.zeros((n, 2))
    ci = ids.index(cue_id)
    vel0[ci] = cue_vel
    roll0 = np.zeros((n, 2))
    roll0[ci] = roll_ratio * np.asarray(cue_vel, float)
    sim = simulate(sub, pos0, vel0, roll0)
    t0 = pre_frames / fps
    n_frames = pre_frames + int(np.ceil(sim["t"][-1] * fps)) + post_frames
    size = (mod.table.length_mm, mod.table.width_mm)
    geom = nominal_geometry(frame_size, size, mod.camera.px_per_mm(frame_size[0]))
    rng = np.random.default_rng(seed)
    frames = np.arange(n_frames)
    ts = frames / fps - t0

    def at(tq):
        # Linear interpolation inside the 0.5 ms samples.
        k0 = np.clip(np.searchsorted(sim["t"], tq, side="right") - 1, 0, len(sim["t"]) - 1)
        k1 = np.minimum(k0 + 1, len(sim["t"]) - 1)
        span = np.maximum(sim["t"][k1] - sim["t"][k0], 1e-12)
        f = np.clip((tq - sim["t"][k0]) / span, 0.0, 1.0)[:, None, None]
        return sim["pos"][k0] * (1 - f) + sim["pos"][k1] * f, sim["speed"][k0] * (1 - f[:, :, 0]) + sim["speed"][k1] * f[:, :, 0], k0

    pos, speed, k0 = at(ts)
    if exposure_s > 0.0:
        pos = np.mean([at(ts + u)[0] for u in np.linspace(-0.5, 0.5, 15) * exposure_s], axis=0)
    on = sim["on"][k0]
    tracks = []
    truth_balls = {}
    for i, bid in enumerate(ids):
        b = balls[i]
        xy_mm = pos[:, i].copy()
        potted = ~on[:, i]
        px = geom.mm_to_px(xy_mm)
        noisy = px + rng.normal(0.0, noise_px, px.shape) if noise_px > 0 else px.copy()
        if outlier_rate > 0:
            hit = rng.random(len(px)) < outlier_rate
            ang = rng.uniform(0, 2 * np.pi, len(px))
            mag = rng.uniform(1.0, 2.0, len(px))
            noisy[hit] += np.column_stack([np.cos(ang), np.sin(ang)])[hit] * mag[hit, None]
        mm = geom.px_to_mm(noisy)
        z = np.where(potted, -2.0 * b.radius_mm, 0.0)
        rpx = b.radius_mm * geom.px_per_mm()
        tracks.append(BallTrack(bid, b.colour, rpx, frames, noisy, mm, z, potted))
        seg = sim["pos"][:, i]
        sp = sim["speed"][:, i]
        moving = sp > 0
        truth_balls[bid] = {
            "speed_m_s": speed[:, i] / 1000.0 * (ts >= 0),
            "initial_speed_m_s": float(sp[np.argmax(moving)] / 1000.0) if np.any(moving) else 0.0,
            "peak_speed_m_s": float(sp.max() / 1000.0),
            "distance_mm": float(np.sum(np.linalg.norm(np.diff(seg, axis=0), axis=1))),
        }
    events = [{"type": "strike", "frame": pre_frames, "t_s": t0, "balls": [cue_id],
               "x_mm": float(pos0[ci, 0]), "y_mm": float(pos0[ci, 1])}]
    for kind, te, a, b, x, y, dv in sim["events"]:
        e = {"type": kind, "frame": int(round((te + t0) * fps)), "t_s": te + t0, "balls": [ids[a]],
             "x_mm": float(x), "y_mm": float(y), "dv_m_s": float(dv) / 1000.0}
        if kind == "collision":
            e["balls"] = [ids[a], ids[b]]
        elif kind == "cushion":
            e["cushion"] = CUSHIONS[b]
        elif kind == "pot":
            e["pocket"] = int(b)
        events.append(e)
    shot = ShotTrack(mod.name, fps, frame_size, n_frames, geom.corners(), size, tracks, {})
    return shot, {"events": events, "balls": truth_balls, "geom": geom}
