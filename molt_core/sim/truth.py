"""Ground truth of simulated shots in the molt-shot/1 form (``molt_core.shot.ShotTrack``)."""
from typing import Callable, Dict, List, Optional

import numpy as np

from molt_core.shot import BallTrack, ShotTrack
from molt_core.sim.physics import CUSHION_NAMES, EV_COLLISION, EV_CUSHION, EV_POT, EV_REST
from molt_core.sim.render import SceneRenderer
from molt_core.sim.timeline import ShotPlan, World


def shot_bounds(shot: ShotPlan, fps: float):
    """(start_frame, end_frame): the first frame whose exposure centre is after the strike, and
    the first frame whose exposure centre is at or after the moment every ball is still."""
    start = int(np.floor(shot.t_strike_s * fps)) + 1
    end = int(np.ceil(shot.t_end_s * fps - 1e-9))
    return start, max(end, start)


def _event(kind: str, t: float, fps: float, balls: List[str], x: float, y: float, **more) -> dict:
    d = {"type": kind, "frame": int(round(t * fps)), "t_s": round(float(t), 5), "balls": balls,
         "x_mm": round(float(x), 2), "y_mm": round(float(y), 2)}
    d.update(more)
    return d


def shot_events(world: World, shot: ShotPlan, fps: float) -> List[dict]:
    """The shot's events in time order (docs/CONTRACTS.md): strike, collision, cushion, pot, rest."""
    ids = world.ids
    st = shot.strike
    p0 = shot.start_pos_mm[st.ball]
    out = [_event("strike", shot.t_strike_s, fps, [ids[st.ball]], p0[0], p0[1], speed_mps=round(st.speed_mm_s / 1000.0, 4))]
    for e in shot.physics.events:
        t = shot.t_strike_s + e.t_s
        if e.kind == EV_COLLISION:
            out.append(_event("collision", t, fps, [ids[e.a], ids[e.b]], e.x_mm, e.y_mm))
        elif e.kind == EV_CUSHION:
            out.append(_event("cushion", t, fps, [ids[e.a]], e.x_mm, e.y_mm, cushion=CUSHION_NAMES[e.b]))
        elif e.kind == EV_POT:
            out.append(_event("pot", t, fps, [ids[e.a]], e.x_mm, e.y_mm, pocket=int(e.b)))
        elif e.kind == EV_REST:
            out.append(_event("rest", t, fps, [ids[e.a]], e.x_mm, e.y_mm))
    out.sort(key=lambda d: d["t_s"])
    return out


def _path_length_mm(shot: ShotPlan) -> np.ndarray:
    p = shot.physics.pos_mm
    if len(p) < 2:
        return np.zeros(p.shape[1])
    return np.hypot(*np.diff(p, axis=0).transpose(2, 0, 1)).sum(axis=0)


def build_truth(world: World, renderer: SceneRenderer, shot: ShotPlan, fps: float, frame_lo: int, frame_hi: int,
                extra_sim: Optional[dict] = None, occlusion: Optional[Dict[int, np.ndarray]] = None,
                renderer_at: Optional[Callable[[float], SceneRenderer]] = None) -> ShotTrack:
    """ShotTrack of ``shot`` over frames frame_lo..frame_hi (inclusive), every ball that was on
    the table at the strike. xy_px is the centre at mid-exposure through the rendering camera
    (distortion included); xy_mm the table position; z_mm 0 on the baize, negative sinking.

    extra carries events, start_frame, end_frame and sim (seed, tier, strike, camera, per-ball
    speeds in m/s per frame, distance travelled in mm, frames with the player over a ball).
    occlusion: frame -> (n,) fraction of each ball covered by the player, when known.
    renderer_at: the renderer of each frame's time when the camera moves during the session
    (a bump), else ``renderer`` throughout (``renderer`` is the shot's own, at its strike).
    """
    frames = np.arange(frame_lo, frame_hi + 1)
    times = frames / fps
    centres, z, potted, _, _, _ = world.states_at(times)
    px = renderer.ball_pixels(centres)
    if renderer_at is not None:
        for j, t_s in enumerate(times):
            r = renderer_at(float(t_s))
            if r is not renderer:
                px[j] = r.ball_pixels(centres[j])
    t = world.modality.table
    cam = renderer.camera
    balls = []
    speeds = {}
    dist = _path_length_mm(shot)
    distance = {}
    tt = times - shot.t_strike_s
    sp = shot.physics.speeds_at(np.clip(tt, 0.0, None)) / 1000.0
    sp[tt < 0] = 0.0
    occl = {}
    for i, b in enumerate(world.modality.balls):
        if not shot.start_on[i]:
            continue
        centre_mid = np.array([[t.length_mm / 2.0, t.width_mm / 2.0, -b.radius_mm]])
        radius_px = float(cam.sphere_radius_px(centre_mid, b.radius_mm)[0])
        balls.append(BallTrack(b.id, b.colour, radius_px, frames, px[:, i], centres[:, i, :2], z[:, i], potted[:, i]))
        speeds[b.id] = [round(float(v), 4) for v in sp[:, i]]
        distance[b.id] = round(float(dist[i]), 1)
        if occlusion:
            hits = [[int(f), round(float(occlusion[f][i]), 2)] for f in frames if f in occlusion and occlusion[f][i] > 0]
            if hits:
                occl[b.id] = hits
    start, end = shot_bounds(shot, fps)
    st = shot.strike
    sim = {
        "layout": shot.layout,
        "strike": {"ball": world.ids[st.ball], "speed_mps": round(st.speed_mm_s / 1000.0, 4),
                   "direction": [round(st.direction[0], 6), round(st.direction[1], 6)], "roll": round(st.roll, 4),
                   "target": world.ids[st.target] if st.target >= 0 else None, "pocket": st.pocket},
        "t_strike_s": round(shot.t_strike_s, 5),
        "t_still_s": round(shot.t_end_s, 5),
        "camera": {"K": cam.k().round(4).tolist(), "dist_coeffs": [cam.k1, cam.k2, 0.0, 0.0, 0.0],
                   "rotation": np.asarray(cam.rot).round(8).tolist(), "centre_mm": [round(c, 3) for c in cam.centre_mm]},
        "exposure_s": renderer.exposure_s,
        "baize_rgb": [round(c, 4) for c in renderer.baize_rgb],
        "ball_speed_mps": speeds,
        "distance_mm": distance,
        "occluded": occl,
        "placed": [{"ball": b, "frame": int(round(tp * fps)), "t_s": round(tp, 4)} for b, tp in shot.placed],
    }
    if extra_sim:
        sim.update(extra_sim)
    corners = cam.baize_corners_px(t.length_mm, t.width_mm)
    extra = {"events": shot_events(world, shot, fps), "start_frame": start, "end_frame": end, "sim": sim}
    return ShotTrack(world.modality.name, float(fps), cam.frame_size, int(len(frames)), corners,
                     (float(t.length_mm), float(t.width_mm)), balls, extra)
