"""Shots for the store, HTTP and viewer tests, made as realistically as the tree allows.

In order of preference: the simulator's rendered clip tracked by the real offline pipeline
(``molt_core.sim`` + ``molt_core.pipeline``), else the simulator's truth, else (only while those
modules are not yet in the tree) a small kinematic shot made here. The X3D comes from
``molt_core.x3d.shot_to_x3d`` when present, else from a minimal writer here. ``SOURCE`` says
which path was taken, so a test can report it.
"""
import importlib
import math
from typing import Any, Dict, Optional, Tuple

import numpy as np

from appliance.store_thumbnail import render_thumbnail
from molt_core.geometry import nominal_geometry
from molt_core.shot import BallTrack, ShotTrack, shot_to_dict
from molt_core.table import DISPLAY_RGB, modality_preset


def _import(module: str, name: str) -> Optional[Any]:
    """``module.name`` when that part of the tree is there and imports, else None."""
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return None


def _kinematic_shot(modality_name: str, seed: int, fps: float = 20.0) -> ShotTrack:
    """A cue ball rolled at a random heading with rolling friction and cushion bounces (no contacts)."""
    mod = modality_preset(modality_name)
    rng = np.random.default_rng(seed)
    L, W = mod.table.length_mm, mod.table.width_mm
    geom = nominal_geometry((640, 480), (L, W), 0.32)
    n = int(fps * 3.0)
    balls = []
    placed = []
    specs = sorted(mod.balls, key=lambda b: b.id != "white")[:6]
    for k, spec in enumerate(specs):
        while True:
            p = rng.uniform([80, 80], [L - 80, W - 80])
            if all(np.hypot(*(p - q)) > 90 for q in placed):
                break
        placed.append(p)
        xy = np.repeat(p[None, :], n, axis=0)
        if k == 0:
            ang = rng.uniform(0, 2 * math.pi)
            v = np.array([math.cos(ang), math.sin(ang)]) * rng.uniform(900, 1400)
            pos = p.copy()
            r = spec.radius_mm
            for i in range(1, n):
                pos = pos + v / fps
                for ax, top in ((0, L), (1, W)):
                    if pos[ax] < r:
                        pos[ax], v[ax] = 2 * r - pos[ax], -v[ax]
                    if pos[ax] > top - r:
                        pos[ax], v[ax] = 2 * (top - r) - pos[ax], -v[ax]
                v = v * 0.93
                xy[i] = pos
        frames = np.arange(n) + 100
        xy_px = geom.mm_to_px(xy)
        balls.append(BallTrack(spec.id, spec.colour, spec.radius_mm * 0.32, frames, xy_px, xy, np.zeros(n),
                               np.zeros(n, bool)))
    return ShotTrack(mod.name, fps, (640, 480), n, geom.corners(), (L, W), balls,
                     {"start_frame": 100, "end_frame": 100 + n - 1})


def _minimal_x3d(shot: ShotTrack) -> str:
    """X3D 4.0: a baize box, one sphere per ball animated by a TimeSensor and PositionInterpolators."""
    dur = max(shot.n_frames / shot.fps, 0.1)
    L, W = shot.size_mm
    f0 = min(int(b.frames[0]) for b in shot.balls)
    parts = [f'<Transform translation="{L / 2000:.4f} -0.005 {W / 2000:.4f}"><Shape><Appearance><Material '
             f'diffuseColor="0.05 0.45 0.2"/></Appearance><Box size="{L / 1000:.4f} 0.01 {W / 1000:.4f}"/></Shape></Transform>']
    routes = []
    for b in shot.balls:
        rgb = DISPLAY_RGB.get(b.colour, (0.8, 0.8, 0.8))
        keys = " ".join(f"{(int(f) - f0) / shot.fps / dur:.4f}" for f in b.frames)
        vals = ", ".join(f"{x / 1000:.4f} 0.0255 {y / 1000:.4f}" for x, y in b.xy_mm)
        parts.append(f'<Transform DEF="ball_{b.id}" translation="{b.xy_mm[0, 0] / 1000:.4f} 0.0255 '
                     f'{b.xy_mm[0, 1] / 1000:.4f}"><Shape><Appearance><Material diffuseColor="{rgb[0]} {rgb[1]} {rgb[2]}"/>'
                     f'</Appearance><Sphere radius="0.0255"/></Shape></Transform>')
        parts.append(f'<PositionInterpolator DEF="path_{b.id}" key="{keys}" keyValue="{vals}"/>')
        routes.append(f'<ROUTE fromNode="clock" fromField="fraction_changed" toNode="path_{b.id}" toField="set_fraction"/>')
        routes.append(f'<ROUTE fromNode="path_{b.id}" fromField="value_changed" toNode="ball_{b.id}" toField="set_translation"/>')
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<X3D profile="Interchange" version="4.0"><Scene>'
            f'<Viewpoint DEF="top" description="Top" position="{L / 2000:.3f} 2.5 {W / 2000:.3f}" '
            'orientation="1 0 0 -1.5708"/>'
            f'<TimeSensor DEF="clock" cycleInterval="{dur:.3f}" loop="true"/>'
            + "".join(parts) + "".join(routes) + "</Scene></X3D>\n")


def make_shot(seed: int = 0, modality: str = "snooker") -> Tuple[Dict[str, Any], str, bytes, str]:
    """(shot_dict, x3d_text, thumbnail_png, source) for one shot; source names how it was made."""
    mod = modality_preset(modality)
    shot = None
    source = "kinematic"
    simulate_shot = _import("molt_core.sim", "simulate_shot")
    if simulate_shot is not None:
        try:
            clip = simulate_shot(mod, seed, tier="realistic", frame_size=(640, 480), fps=20.0)
            shot, source = clip.truth, "sim-truth"
        except Exception:  # noqa: BLE001 - someone else's work in progress: fall back
            clip = None
        track_frames = _import("molt_core.pipeline", "track_frames")
        options = _import("molt_core.pipeline", "PipelineOptions")
        if clip is not None and track_frames is not None and options is not None:
            try:
                tracked = track_frames(clip.frames, mod, 20.0, options(seed=seed))
                tracked.extra.setdefault("start_frame", clip.truth.extra.get("start_frame"))
                tracked.extra.setdefault("end_frame", clip.truth.extra.get("end_frame"))
                shot, source = tracked, "pipeline"
            except Exception:  # noqa: BLE001
                pass
    if shot is None:
        shot = _kinematic_shot(modality, seed)
    x3d = None
    shot_to_x3d = _import("molt_core.x3d", "shot_to_x3d")
    if shot_to_x3d is not None:
        try:
            x3d = shot_to_x3d(shot, mod)
            source += "+x3d"
        except Exception:  # noqa: BLE001
            x3d = None
    if x3d is None:
        x3d = _minimal_x3d(shot)
    d = shot_to_dict(shot)
    return d, x3d, render_thumbnail(d), source
