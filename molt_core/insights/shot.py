"""Shot insights: the smoothed track, the events and the figures a player understands.

``analyse_shot(shot, modality)`` returns ``(smoothed, events, summary)``:

- ``smoothed``: a copy of the shot whose on-table samples follow the fitted piecewise motion
  (``molt_core.insights.smooth``): still balls sit exactly on their sub-pixel rest position, moving
  balls follow constant-acceleration pieces that break at every collision and cushion (no lag,
  no rounding of corners). Pixels and millimetres are fitted separately with the same pieces
  and weights (lens distortion makes px -> mm non-linear); potted samples are left as tracked.
- ``events``: strike, collision, cushion, pot and rest events (``molt_core.insights.events``).
- ``summary``: per ball and per shot figures (docs/insights.md).

Pure numerics: no files, no logging. Speeds are m/s, distances mm, angles degrees.
"""
from dataclasses import replace
from typing import Callable, Dict, List, Optional, Tuple

import numpy as np

from molt_core.insights.ball_motion import START, BallMotion, analyse_motion
from molt_core.insights.events import BallInfo, EventParams, TableFrame, detect_events
from molt_core.insights.pockets import lost_in_pocket
from molt_core.insights.smooth import MOVING, SmoothParams, noise_sigma
from molt_core.shot import BallTrack, ShotTrack
from molt_core.table import CUE_BALL_ID, Modality

SUMMARY_SCHEMA = "molt-insights/1"
# Below this a piece is rolling (cloth rolling resistance ~0.1 m/s^2), above it sliding (~2 m/s^2).
ROLLING_BELOW_M_S2 = 0.6
SLIDE_ACCEL_M_S2 = 1.96   # mu_slide 0.2 times g: club cloth
# A tracker may repeat a moving ball's position for a few frames; longer repeats are a still ball.
MAX_HOLD_FRAMES = 4
MAX_HOLD_S = 0.2


def _table_frame(shot: ShotTrack, modality: Modality) -> TableFrame:
    L, W = float(shot.size_mm[0]), float(shot.size_mm[1])
    sx, sy = L / modality.table.length_mm, W / modality.table.width_mm
    # The cushion points scale with the measured playing area; a pocket's set-back is in mm.
    pockets = modality.table.pockets()
    line = [(p.line_mm[0] * sx, p.line_mm[1] * sy) for p in pockets]
    pk = [(x + p.centre_mm[0] - p.line_mm[0], y + p.centre_mm[1] - p.line_mm[1], p.radius_mm) for (x, y), p in zip(line, pockets)]
    return TableFrame(L, W, np.asarray(pk, dtype=np.float64).reshape(-1, 3), np.asarray(line, dtype=np.float64).reshape(-1, 2))


def _check(shot: ShotTrack, modality: Modality, fps: float) -> None:
    if not (np.isfinite(fps) and 0.5 <= fps <= 1000.0):
        raise ValueError(f"analyse_shot: fps={fps} must be in [0.5, 1000]")
    known = {b.id for b in modality.balls}
    for b in shot.balls:
        if b.id not in known:
            raise ValueError(f"analyse_shot: ball {b.id!r} is not in modality {modality.name!r} (balls: {', '.join(sorted(known))})")
        n = len(b.frames)
        if np.any(np.diff(b.frames) <= 0):
            raise ValueError(f"analyse_shot: ball {b.id!r} frames are not strictly increasing")
        for name in ("xy_px", "xy_mm"):
            if getattr(b, name).shape != (n, 2):
                raise ValueError(f"analyse_shot: ball {b.id!r} {name} has shape {getattr(b, name).shape}, expected ({n}, 2)")
    if len(shot.size_mm) != 2 or min(shot.size_mm) <= 0:
        raise ValueError(f"analyse_shot: size_mm={shot.size_mm} must be two positive lengths")


def _on_table(b: BallTrack, radius_mm: float) -> np.ndarray:
    """Samples of the ball on the cloth: not marked potted, not sinking, finite."""
    ok = ~b.potted & (b.z_mm > -0.5 * radius_mm)
    return ok & np.all(np.isfinite(b.xy_mm), axis=1) & np.all(np.isfinite(b.xy_px), axis=1)


def _uncertain(shot: ShotTrack) -> Dict[str, set]:
    """Frames per ball that are no measurement of it: those the tracker marked uncertain
    (shot.extra["quality"]["uncertain_frames"]) and, for every ball, the frames that repeated
    the picture before (``quality["repeated_frames"]``, filled in between the pictures)."""
    q = shot.extra.get("quality") if isinstance(shot.extra, dict) else None
    if not isinstance(q, dict):
        return {}
    frames = q.get("uncertain_frames")
    out = {str(k): {int(f) for f in v} for k, v in frames.items() if isinstance(v, (list, tuple))} \
        if isinstance(frames, dict) else {}
    repeated = q.get("repeated_frames")
    if isinstance(repeated, (list, tuple)) and repeated:
        rep = {int(f) for f in repeated}
        for b in shot.balls:
            out[b.id] = out.get(b.id, set()) | rep
    return out


def _fresh(b: BallTrack, on: np.ndarray, uncertain: set, max_hold: int) -> np.ndarray:
    """On-table samples that are new measurements: not marked uncertain by the tracker (it
    interpolates those), and not a position repeated exactly from the frame before (the tracker
    holding a ball it did not measure: a moving ball held for a few frames would otherwise look
    like it stopped and started again)."""
    same = np.zeros(len(b.frames), dtype=bool)
    same[1:] = np.all(np.abs(np.diff(b.xy_px, axis=0)) < 1e-3, axis=1) & on[1:] & on[:-1]
    held = same.copy()
    # Long runs of one position are a still ball (kept: they say when it stood still), and so is
    # a run from the first sample: every ball starts at rest where the reset found it.
    k = 0
    while k < len(same):
        if not same[k]:
            k += 1
            continue
        j = k
        while j < len(same) and same[j]:
            j += 1
        if j - k > max_hold or k == 1:
            held[k:j] = False
        k = j
    doubt = np.isin(b.frames, np.fromiter(uncertain, dtype=np.int64, count=len(uncertain)))
    out = on & ~held & ~doubt
    return out if np.sum(out) >= min(4, int(np.sum(on))) else on


def _pooled_sigma(shot: ShotTrack, masks: Dict[str, np.ndarray]) -> float:
    """Noise of the whole shot: the count-weighted median of the per-ball estimates."""
    vals, counts = [], []
    for b in shot.balls:
        s, c = noise_sigma(b.frames[masks[b.id]], b.xy_mm[masks[b.id]])
        if c:
            vals.append(s)
            counts.append(c)
    if not vals:
        return 0.0
    order = np.argsort(vals)
    cum = np.cumsum(np.asarray(counts)[order])
    return float(np.asarray(vals)[order][np.searchsorted(cum, 0.5 * cum[-1])])


def analyse_shot(shot: ShotTrack, modality: Modality, fps: Optional[float] = None,
                 params: SmoothParams = SmoothParams(), event_params: EventParams = EventParams(),
                 progress: Optional[Callable[[str, BallMotion, BallInfo], None]] = None
                 ) -> Tuple[ShotTrack, List[dict], dict]:
    """Smooth a tracked shot and find its events and figures.

    shot: the tracker's ShotTrack (frames are source frame numbers; xy_mm table mm; xy_px source
    px). modality: its game. fps: frames per second (default ``shot.fps``). progress: called
    with (ball id, BallMotion, BallInfo) as each ball's motion is analysed (``events_so_far``
    turns what it collected into the events among those balls). Returns
    ``(smoothed ShotTrack, events list, summary dict)``; see docs/insights.md for the formats.
    Raises ValueError naming the ball or value when the shot does not fit the modality.
    """
    fps = float(shot.fps if fps is None else fps)
    _check(shot, modality, fps)
    table = _table_frame(shot, modality)
    radius = {b.id: modality.ball(b.id).radius_mm for b in shot.balls}
    masks = {b.id: _on_table(b, radius[b.id]) for b in shot.balls}
    lost = {}
    for b in shot.balls:
        k = lost_in_pocket(b.frames, b.xy_mm, masks[b.id], table, fps)
        if k is not None:
            # The ball dropped there; what the tracker followed afterwards is not it.
            masks[b.id] = masks[b.id] & (b.frames <= b.frames[k])
            lost[b.id] = float(b.frames[k]) + 1.0
    doubtful = _uncertain(shot)
    max_hold = max(MAX_HOLD_FRAMES, int(round(MAX_HOLD_S * fps)))
    fresh = {b.id: _fresh(b, masks[b.id], doubtful.get(b.id, set()), max_hold) for b in shot.balls}
    sigma_all = _pooled_sigma(shot, fresh)
    last_frame = max((int(b.frames[-1]) for b in shot.balls if len(b.frames)), default=0)
    motions: Dict[str, BallMotion] = {}
    infos: Dict[str, BallInfo] = {}
    for b in shot.balls:
        on = fresh[b.id]
        if not np.any(on):
            continue
        t = b.frames[on].astype(np.float64)
        s_own, _ = noise_sigma(t, b.xy_mm[on])
        y = np.column_stack([b.xy_mm[on], b.xy_px[on]])
        r = radius[b.id]
        box = (r, r, table.length_mm - r, table.width_mm - r)
        motions[b.id] = analyse_motion(t, y, max(sigma_all, s_own), r, fps, params, box)
        last_on = float(b.frames[masks[b.id]][-1])
        after = b.frames[(b.frames > last_on)]
        gone = None
        if b.id in lost:
            gone = lost[b.id]
        elif np.any(b.potted & (b.frames > last_on)):
            gone = float(b.frames[b.potted & (b.frames > last_on)][0])
        elif last_on < last_frame - 1 and not len(after):
            gone = last_on + 1.0
        infos[b.id] = BallInfo(radius[b.id], last_on, gone)
        if progress is not None:
            progress(b.id, motions[b.id], infos[b.id])
    strikeable = _strikeable(modality)
    events, cue, unexplained = detect_events(motions, infos, table, fps, event_params, strikeable)
    if cue is None and CUE_BALL_ID in motions and modality.name != "carom":
        cue = CUE_BALL_ID
    smoothed = mark_pots(_smoothed(shot, motions, masks), events, modality)
    summary = _summary(shot, modality, fps, motions, infos, events, cue, sigma_all)
    summary["unexplained_motion"] = list(unexplained)
    return smoothed, events, summary


def _strikeable(modality: Modality) -> Tuple[str, ...]:
    return ("white", "yellow") if modality.name == "carom" else (CUE_BALL_ID,)


def events_so_far(shot: ShotTrack, modality: Modality, motions: Dict[str, BallMotion], infos: Dict[str, BallInfo],
                  fps: Optional[float] = None, event_params: EventParams = EventParams()) -> List[dict]:
    """The events among the balls analysed so far (what ``analyse_shot``'s progress collected:
    ball id -> BallMotion, BallInfo), as ``analyse_shot`` would list them for a shot of those
    balls alone: an unfinished analysis' partial answer. [] when no ball is analysed yet."""
    if not motions:
        return []
    fps = float(shot.fps if fps is None else fps)
    table = _table_frame(shot, modality)
    have = {k: motions[k] for k in motions if k in infos}
    events, _, _ = detect_events(have, {k: infos[k] for k in have}, table, fps, event_params, _strikeable(modality))
    return events


def mark_pots(shot: ShotTrack, events: List[dict], modality: Modality) -> ShotTrack:
    """The shot with every ball the events pot marked potted, when the tracker did not mark it
    at all (it followed the ball into the hole and held it there, on the table as far as it
    knew): from the pot's frame on, potted, held where it was at that frame, sinking to one
    diameter below over 3 frames, so the replay sinks it where the events say it dropped."""
    pots = {e["balls"][0]: e["frame"] for e in events if e["type"] == "pot"}
    balls = []
    for b in shot.balls:
        f = pots.get(b.id)
        if f is None or b.potted.any() or not np.any(b.frames >= f):
            balls.append(b)
            continue
        after = b.frames >= f
        k = int(np.flatnonzero(after)[0])
        xy_px, xy_mm, z, potted = b.xy_px.copy(), b.xy_mm.copy(), b.z_mm.copy(), b.potted.copy()
        xy_px[after], xy_mm[after] = xy_px[k], xy_mm[k]
        depth = 2.0 * modality.ball(b.id).radius_mm
        z[after] = -depth * np.minimum(1.0, (b.frames[after] - f + 1) / 3.0)
        potted[after] = True
        balls.append(BallTrack(b.id, b.colour, b.radius_px, b.frames.copy(), xy_px, xy_mm, z, potted))
    return replace(shot, balls=balls)


def _smoothed(shot: ShotTrack, motions: Dict[str, BallMotion], masks: Dict[str, np.ndarray]) -> ShotTrack:
    balls = []
    for b in shot.balls:
        xy_px, xy_mm = b.xy_px.copy(), b.xy_mm.copy()
        if b.id in motions:
            m = motions[b.id]
            on = masks[b.id]
            idx = np.flatnonzero(on)
            # Fill on-table gaps (lost samples inside the tracked span) from the fit too.
            span = (b.frames >= b.frames[idx[0]]) & (b.frames <= b.frames[idx[-1]]) & ~b.potted
            fit = m.motion.position(b.frames[span].astype(np.float64))
            xy_mm[span] = fit[:, :2]
            xy_px[span] = fit[:, 2:4]
        balls.append(BallTrack(b.id, b.colour, b.radius_px, b.frames.copy(), xy_px, xy_mm, b.z_mm.copy(), b.potted.copy()))
    return replace(shot, balls=balls, extra=dict(shot.extra))


def _speed(v_mm_frame: np.ndarray, fps: float) -> float:
    return float(np.linalg.norm(v_mm_frame) * fps / 1000.0)


def _rolling_speed(m: BallMotion, piece: int, t_start: float, fps: float) -> Optional[float]:
    """Speed (m/s) at which a ball set going at t_start began to roll: the piece's samples
    refitted without its first two frames (where the unseen slide bends the fit), read at the
    end of the slide (a no-spin slide lasts 2 v_roll / (5 mu g))."""
    sel = (m.motion.piece_of(m.t) == piece) & (m.t >= t_start + 2.0)
    if np.sum(sel) < 4:
        return None
    t, y, w = m.t[sel], m.y[sel], m.weights[sel]
    u = t - t[0]
    a = np.column_stack([np.ones_like(u), u, u * u])
    sw = np.sqrt(w)[:, None]
    th, *_ = np.linalg.lstsq(sw * a, sw * y, rcond=None)
    v_mid = float(np.linalg.norm(th[1])) * fps / 1000.0
    t_roll = t_start + 2.0 * v_mid / (5.0 * SLIDE_ACCEL_M_S2) * fps
    return float(np.linalg.norm(th[1] + 2.0 * th[2] * (t_roll - t[0]))) * fps / 1000.0


def _ball_figures(bid: str, m: BallMotion, info: BallInfo, events: List[dict], fps: float) -> dict:
    mot = m.motion
    mine = [e for e in events if bid in e["balls"]]
    pot = next((e for e in mine if e["type"] == "pot"), None)
    t_end = pot["t_s"] * fps if pot else info.last_on_frame
    starts = [bd for bd in m.boundaries if bd.label == START]
    out = {"moved": m.moved, "initial_speed_m_s": 0.0, "peak_speed_m_s": 0.0, "distance_mm": 0.0,
           "cushions": sum(1 for e in mine if e["type"] == "cushion"),
           "collisions": [b for e in mine if e["type"] == "collision" for b in e["balls"] if b != bid],
           "potted": {"pocket": pot["pocket"], "frame": pot["frame"]} if pot else None,
           "start_mm": [round(float(v), 1) for v in mot.position(np.array([m.t[0]]))[0, :2]],
           "end_mm": [round(float(v), 1) for v in mot.position(np.array([t_end]), side="left")[0, :2]],
           "at_rest": bool(mot.kinds[-1] != MOVING and pot is None)}
    if not m.moved:
        return out
    initial = 0.0
    if mot.kinds[0] == MOVING:
        t_first = m.t[0]
        initial = _speed(mot.velocity(np.array([t_first]))[0, :2], fps)
    elif starts:
        t_first = starts[0].tau
        initial = _speed(starts[0].v_right, fps)
        p = int(mot.piece_of(np.array([t_first]))[0])
        n_in = int(np.sum(mot.piece_of(m.t) == p))
        accel = float(np.linalg.norm(2.0 * mot.coef[p, 2, :2])) * fps * fps / 1000.0
        hit = any(e["type"] == "collision" and abs(e["t_s"] * fps - t_first) <= 2.0 for e in mine)
        if hit and n_in >= 4 and accel < ROLLING_BELOW_M_S2:
            # A ball hit from rest slides (no spin) and rolls on at 5/7 of its speed; a slide too
            # short for the frame rate to show leaves only the rolling piece to measure. Its speed
            # is read a little later, clear of the slide the piece's quadratic partly absorbs.
            rolling = _rolling_speed(m, p, t_first, fps)
            if rolling is not None:
                initial = 7.0 / 5.0 * rolling
                out["initial_speed_inferred"] = True
    else:
        t_first = m.t[0]
    out["initial_speed_m_s"] = round(initial, 3)
    ts = np.arange(t_first, max(t_end, t_first) + 1e-9, 0.1)
    if len(ts) > 1:
        v = mot.velocity(ts)[:, :2]
        sp = np.linalg.norm(v, axis=1)
        ends = np.concatenate([mot.taus[(mot.taus >= t_first) & (mot.taus <= t_end)]])
        peaks = [np.max(sp) * fps / 1000.0, initial]
        for side in ("left", "right"):
            if len(ends):
                peaks.append(np.max(np.linalg.norm(mot.velocity(ends, side=side)[:, :2], axis=1)) * fps / 1000.0)
        out["peak_speed_m_s"] = round(float(max(peaks)), 3)
        mid = 0.5 * (sp[1:] + sp[:-1])
        out["distance_mm"] = round(float(np.sum(mid * np.diff(ts))), 1)
        frames = np.arange(int(np.ceil(t_first)), int(np.floor(t_end)) + 1)
        if len(frames):
            fs = np.linalg.norm(mot.velocity(frames.astype(np.float64))[:, :2], axis=1) * fps / 1000.0
            out["speed_m_s"] = [[int(f), round(float(v), 3)] for f, v in zip(frames, fs)]
    return out


def _angle(u: np.ndarray, v: np.ndarray) -> Optional[float]:
    nu, nv = np.linalg.norm(u), np.linalg.norm(v)
    if nu < 1e-9 or nv < 1e-9:
        return None
    return round(float(np.degrees(np.arccos(np.clip(u @ v / (nu * nv), -1.0, 1.0)))), 1)


def _near(m: BallMotion, tau: float, frames: float = 2.0):
    best = None
    for bd in m.boundaries:
        if abs(bd.tau - tau) <= frames and (best is None or abs(bd.tau - tau) < abs(best.tau - tau)):
            best = bd
    return best


def _contact(cue: str, motions: Dict[str, BallMotion], e: dict, fps: float) -> dict:
    obj = [b for b in e["balls"] if b != cue][0]
    tau = e["t_s"] * fps
    out = {"ball": obj, "frame": e["frame"], "x_mm": e["x_mm"], "y_mm": e["y_mm"], "cut_angle_deg": None,
           "cue_deflection_deg": None, "object_speed_m_s": None}
    bc, bo = _near(motions[cue], tau), _near(motions[obj], tau)
    if bc is None:
        return out
    v_in = bc.v_left
    line = motions[obj].motion.position(np.array([tau]))[0, :2] - motions[cue].motion.position(np.array([tau]))[0, :2]
    if bo is not None and bo.label == START:
        line = bo.v_right          # the object ball leaves along the line of centres
        out["object_speed_m_s"] = round(_speed(bo.v_right, fps), 3)
    cut = _angle(v_in, line)
    out["cut_angle_deg"] = None if cut is None else min(cut, 90.0)
    out["cue_deflection_deg"] = _angle(v_in, bc.v_right)
    return out


def _summary(shot: ShotTrack, modality: Modality, fps: float, motions: Dict[str, BallMotion],
             infos: Dict[str, BallInfo], events: List[dict], cue: Optional[str], sigma: float) -> dict:
    balls = {bid: _ball_figures(bid, m, infos[bid], events, fps) for bid, m in motions.items()}
    strike = next((e for e in events if e["type"] == "strike"), None)
    pots = [{"ball": e["balls"][0], "pocket": e["pocket"], "frame": e["frame"]} for e in events if e["type"] == "pot"]
    out = {
        "schema": SUMMARY_SCHEMA,
        "fps": fps,
        "noise_mm": round(sigma, 2),
        "cue_ball": cue,
        "strike": None,
        "first_contact": None,
        "cue_path_after_contact_mm": [],
        "n_collisions": sum(1 for e in events if e["type"] == "collision"),
        "n_cushions": sum(1 for e in events if e["type"] == "cushion"),
        "potted": pots,
        "fouls": [],
        "duration_s": 0.0,
        "balls": balls,
    }
    if events:
        t0 = strike["t_s"] if strike else events[0]["t_s"]
        out["duration_s"] = round(max(e["t_s"] for e in events) - t0, 3)
    cue_events = [e for e in events if cue is not None and cue in e["balls"]]
    if strike is not None:
        sb = balls.get(strike["balls"][0])
        if sb is not None and "speed_m_s" in strike:
            # Struck into a ball before any frame showed it: the speed the collision implies.
            sb["initial_speed_m_s"] = strike["speed_m_s"]
            sb["peak_speed_m_s"] = max(sb["peak_speed_m_s"], strike["speed_m_s"])
            sb["initial_speed_inferred"] = True
        out["strike"] = {"frame": strike["frame"], "ball": strike["balls"][0],
                         "speed_m_s": None if sb is None else sb["initial_speed_m_s"]}
    first = next((e for e in cue_events if e["type"] == "collision"), None)
    if first is not None:
        out["first_contact"] = _contact(cue, motions, first, fps)
        after = [e for e in cue_events if e["t_s"] >= first["t_s"] and e["type"] != "strike"]
        path = [[first["x_mm"], first["y_mm"]]]
        for e in after[1:]:
            if e["type"] == "collision":
                p = motions[cue].motion.position(np.array([e["t_s"] * fps]))[0, :2]
                path.append([round(float(p[0]), 1), round(float(p[1]), 1)])
            else:
                path.append([e["x_mm"], e["y_mm"]])
        out["cue_path_after_contact_mm"] = path
    if modality.name == "carom":
        out["carom"] = _carom(cue, modality, cue_events)
    else:
        fouls = []
        if cue is not None and any(p["ball"] == cue for p in pots):
            fouls.append("cue_ball_potted")
        if strike is not None and cue is not None and first is None:
            fouls.append("no_ball_hit")
        out["fouls"] = fouls
    return out


def _carom(cue: Optional[str], modality: Modality, cue_events: List[dict]) -> dict:
    """Three-cushion reading: cushions by the cue ball before it reaches its second object ball."""
    out = {"first_object": None, "second_object": None, "cushions_before_second": None,
           "cue_cushions": 0, "point_made": False, "both_balls_hit": False}
    if cue is None:
        return out
    objects = [b.id for b in modality.balls if b.id != cue]
    hit: List[str] = []
    cushions = 0
    for e in cue_events:
        if e["type"] == "cushion":
            cushions += 1
        elif e["type"] == "collision":
            other = [b for b in e["balls"] if b != cue][0]
            if other in objects and other not in hit:
                hit.append(other)
                if len(hit) == 2:
                    out["cushions_before_second"] = cushions
    out["cue_cushions"] = cushions
    out["first_object"] = hit[0] if hit else None
    out["second_object"] = hit[1] if len(hit) > 1 else None
    out["both_balls_hit"] = len(hit) == 2
    out["point_made"] = bool(len(hit) == 2 and out["cushions_before_second"] >= 3)
    return out
