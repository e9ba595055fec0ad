"""The 3D reconstruction of a shot as an X3D 4.0 scene (paper Procedure 8).

Gen_Table: the baize and the rails. A carom table is boxes; on a pocketed table the baize and
the rails are ``Extrusion``s whose cross-sections have the pocket cut-outs (corner pockets an
arc of 0-90 degrees in the baize, side pockets 0-180 degrees; the rails are split at the pocket
centres and cut the same way). Gen_Balls: one ``Sphere`` per ball in its display colour, in a
``Transform`` named ``ball_<id>``. Gen_Animation: one ``PositionInterpolator`` per ball
(``path_<id>``) driven through ``ROUTE``s by one looping ``TimeSensor`` (``clock``) whose cycle
is the shot's duration; keys are frame times normalised to [0, 1].

Coordinates: metres, X3D is y-up. Table x (mm, along the long side from corners_px[0]) is X3D
x, table y is X3D z, height above the baize is X3D y; the baize surface is y = 0, so a ball on
the table has its centre at y = radius. A potted ball sinks below the baize and stays there.
"""
import math
import re
import xml.etree.ElementTree as ET
from typing import Iterable, List, Optional, Sequence, Tuple

import numpy as np

from molt_core.shot import ShotTrack
from molt_core.table import Modality, TableSpec

BAIZE_THICKNESS_MM = 20.0
POTTED_DEPTH_MM = 150.0          # how far below the baize a potted ball is parked
ARC_SEGMENTS = 12                # polygon segments per 90 degrees of pocket arc
_KEEP_TOL_MM = 0.05              # interior keys closer than this to both neighbours are dropped

DOCTYPE = ('<!DOCTYPE X3D PUBLIC "ISO//Web3D//DTD X3D 4.0//EN" '
           '"https://www.web3d.org/specifications/x3d-4.0.dtd">')


def _f(x: float) -> str:
    """A compact decimal (0.1 mm resolution in metres)."""
    s = f"{float(x):.5f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _vec(values: Iterable[float]) -> str:
    return " ".join(_f(v) for v in values)


def _vecs(rows: Iterable[Sequence[float]]) -> str:
    return ", ".join(_vec(r) for r in rows)


def def_name(prefix: str, ball_id: str) -> str:
    """An X3D DEF name for a ball: ``<prefix>_<id>`` with anything but [A-Za-z0-9_] as ``_``."""
    return f"{prefix}_{re.sub(r'[^A-Za-z0-9_]', '_', ball_id)}"


def _arc(cx: float, cy: float, r: float, a0_deg: float, a1_deg: float) -> List[Tuple[float, float]]:
    """Points of an arc in table mm from angle a0 to a1 (degrees, image convention: y down)."""
    n = max(2, int(math.ceil(abs(a1_deg - a0_deg) / 90.0 * ARC_SEGMENTS)))
    out = []
    for k in range(n + 1):
        a = math.radians(a0_deg + (a1_deg - a0_deg) * k / n)
        out.append((cx + r * math.cos(a), cy + r * math.sin(a)))
    return out


def _pocket_arc(table: TableSpec, kind: str, lx: float, ly: float, a0_deg: float, a1_deg: float) -> List[Tuple[float, float]]:
    """The arc ``_arc(lx, ly, r, a0, a1)`` of a pocket whose cushion point is (lx, ly), moved
    with the pocket's set-back: its centre goes beyond the line(s) and each end of the arc, which
    lies on a cushion line or on a split line through the cushion point, slides along that line to
    where the moved circle meets it. With no set-back it is the same arc."""
    r = table.corner_pocket_radius_mm if kind == "corner" else table.side_pocket_radius_mm
    sb = table.corner_pocket_setback_mm if kind == "corner" else table.side_pocket_setback_mm
    if sb == 0.0 or r <= 0.0:
        return _arc(lx, ly, r, a0_deg, a1_deg)
    ox = 0.0 if kind == "side" else (-1.0 if lx == 0.0 else 1.0)
    oy = -1.0 if ly == 0.0 else 1.0
    cx, cy = lx + sb * ox, ly + sb * oy

    def moved(a_deg: float) -> float:
        a = math.radians(a_deg)
        if abs(math.sin(a)) < 1e-9:      # the end is on the horizontal line y = ly
            u = max(-1.0, min(1.0, (ly - cy) / r))
            cands = [math.asin(u), math.pi - math.asin(u)]
        else:                            # on the vertical line x = lx
            u = max(-1.0, min(1.0, (lx - cx) / r))
            cands = [math.acos(u), -math.acos(u)]
        # the solution on the same side as the old end, as the nearest angle to it (mod 360)
        best = min((c + 2.0 * math.pi * k for c in cands for k in (-2, -1, 0, 1, 2)), key=lambda c: abs(c - a))
        return math.degrees(best)

    return _arc(cx, cy, r, moved(a0_deg), moved(a1_deg))


def baize_outline_mm(table: TableSpec) -> List[Tuple[float, float]]:
    """The baize polygon in table mm, closed (first point repeated).

    Corner pockets remove a quarter disc about the corner (an arc of 90 degrees), side pockets
    a half disc about the middle of the long cushion (180 degrees). Angles are in the image
    convention (y down), so 90 degrees points into the baize from the top cushion. A pocket set
    back (``TableSpec.*_pocket_setback_mm``) cuts its circle about the moved centre instead:
    the part of it on the cloth.
    """
    L, W = table.length_mm, table.width_mm
    pts: List[Tuple[float, float]] = []
    pts += _pocket_arc(table, "corner", 0.0, 0.0, 90.0, 0.0)
    pts += _pocket_arc(table, "side", L / 2.0, 0.0, 180.0, 0.0)
    pts += _pocket_arc(table, "corner", L, 0.0, 180.0, 90.0)
    pts += _pocket_arc(table, "corner", L, W, 270.0, 180.0)
    pts += _pocket_arc(table, "side", L / 2.0, W, 360.0, 180.0)
    pts += _pocket_arc(table, "corner", 0.0, W, 0.0, -90.0)
    pts.append(pts[0])
    return _dedupe(pts)


def _dedupe(pts: List[Tuple[float, float]]) -> List[Tuple[float, float]]:
    """Drop consecutive repeats (a zero-radius arc collapses to one point)."""
    out = [pts[0]]
    for p in pts[1:]:
        if abs(p[0] - out[-1][0]) > 1e-9 or abs(p[1] - out[-1][1]) > 1e-9:
            out.append(p)
    return out


def rail_outlines_mm(table: TableSpec) -> List[List[Tuple[float, float]]]:
    """The rails of a pocketed table as closed polygons in table mm.

    The frame around the baize (``cushion_width_mm + rail_width_mm`` wide) is split at the six
    pocket centres; each piece is cut by the circles of the pockets at its ends (the outer
    half disc at side pockets, 0-180 degrees; the outer parts at the corners; a set-back pocket's
    circle about its moved centre). The corner squares belong to the long rails.
    """
    L, W = table.length_mm, table.width_mm
    T = table.cushion_width_mm + table.rail_width_mm
    top_left = [(-T, -T), (L / 2.0, -T)]
    top_left += _pocket_arc(table, "side", L / 2.0, 0.0, 270.0, 180.0)
    top_left += _pocket_arc(table, "corner", 0.0, 0.0, 0.0, -180.0)
    top_left += [(-T, 0.0), (-T, -T)]
    top_right = [(L / 2.0, -T), (L + T, -T), (L + T, 0.0)]
    top_right += _pocket_arc(table, "corner", L, 0.0, 0.0, -180.0)
    top_right += _pocket_arc(table, "side", L / 2.0, 0.0, 0.0, -90.0)
    top_right += [(L / 2.0, -T)]
    left = [(-T, 0.0)]
    left += _pocket_arc(table, "corner", 0.0, 0.0, 180.0, 90.0)
    left += _pocket_arc(table, "corner", 0.0, W, 270.0, 180.0)
    left += [(-T, W), (-T, 0.0)]

    def flip_y(poly):
        return [(x, W - y) for x, y in poly]

    def flip_x(poly):
        return [(L - x, y) for x, y in poly]

    pieces = [top_left, top_right, flip_y(top_left), flip_y(top_right), left, flip_x(left)]
    return [_dedupe(p) for p in pieces]


def _look_at(eye: Sequence[float], target: Sequence[float]) -> Tuple[float, float, float, float]:
    """X3D orientation (axis x, y, z, angle rad) of a viewer at ``eye`` looking at ``target``,
    with the world's +y as up (X3D viewers look along their local -z, up +y)."""
    e = np.asarray(eye, float)
    f = np.asarray(target, float) - e
    f /= np.linalg.norm(f)
    up = np.array([0.0, 1.0, 0.0])
    r = np.cross(f, up)
    if np.linalg.norm(r) < 1e-9:              # looking straight down or up: keep x to the right
        r = np.array([1.0, 0.0, 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    m = np.column_stack([r, u, -f])           # local axes -> world
    return _axis_angle(m)


def _axis_angle(m: np.ndarray) -> Tuple[float, float, float, float]:
    """A 3x3 rotation matrix as (axis x, y, z, angle rad)."""
    cos_a = max(-1.0, min(1.0, (float(np.trace(m)) - 1.0) / 2.0))
    angle = math.acos(cos_a)
    if angle < 1e-9:
        return (0.0, 0.0, 1.0, 0.0)
    if math.pi - angle < 1e-6:
        # Near 180 degrees: the axis is the column of (m + I) / 2 with the largest norm.
        b = (m + np.eye(3)) / 2.0
        k = int(np.argmax(np.diag(b)))
        axis = b[:, k] / math.sqrt(max(b[k, k], 1e-12))
    else:
        axis = np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / (2.0 * math.sin(angle))
    axis = axis / np.linalg.norm(axis)
    return (float(axis[0]), float(axis[1]), float(axis[2]), float(angle))


def _material(parent: ET.Element, rgb: Sequence[float], shininess: float = 0.2) -> None:
    app = ET.SubElement(parent, "Appearance")
    ET.SubElement(app, "Material", diffuseColor=_vec(rgb), specularColor="0.3 0.3 0.3", shininess=_f(shininess))


def _extrusion(parent: ET.Element, outline_mm: List[Tuple[float, float]], y0_mm: float, y1_mm: float,
               rgb: Sequence[float], name: str) -> None:
    shape = ET.SubElement(parent, "Shape", DEF=name)
    _material(shape, rgb, 0.05)
    # crossSection lies in the local XZ plane: (table x, table y) in metres; the spine is
    # straight up, so the cross-section keeps its orientation.
    ET.SubElement(shape, "Extrusion", crossSection=_vecs((x / 1000.0, y / 1000.0) for x, y in outline_mm),
                  spine=_vecs([(0.0, y0_mm / 1000.0, 0.0), (0.0, y1_mm / 1000.0, 0.0)]),
                  convex="false", solid="false", beginCap="true", endCap="true", creaseAngle="0.5")


def _box(parent: ET.Element, centre_mm: Sequence[float], size_mm: Sequence[float], rgb: Sequence[float], name: str) -> None:
    tr = ET.SubElement(parent, "Transform", DEF=name, translation=_vec(c / 1000.0 for c in centre_mm))
    shape = ET.SubElement(tr, "Shape")
    _material(shape, rgb, 0.05)
    ET.SubElement(shape, "Box", size=_vec(s / 1000.0 for s in size_mm))


def _table(scene: ET.Element, table: TableSpec) -> None:
    """Gen_Table: baize, rails, the table body and (pocketed tables) the pocket bags."""
    L, W = table.length_mm, table.width_mm
    T = table.cushion_width_mm + table.rail_width_mm
    top = table.cushion_height_mm
    group = ET.SubElement(scene, "Group", DEF="table")
    if table.has_pockets:
        _extrusion(group, baize_outline_mm(table), -BAIZE_THICKNESS_MM, 0.0, table.baize_rgb, "baize")
        for k, poly in enumerate(rail_outlines_mm(table)):
            _extrusion(group, poly, -BAIZE_THICKNESS_MM, top, table.rail_rgb, f"rail_{k + 1}")
        for k, pocket in enumerate(table.pockets()):
            x, y = pocket.centre_mm
            tr = ET.SubElement(group, "Transform", DEF=f"pocket_{k + 1}",
                               translation=_vec((x / 1000.0, -(BAIZE_THICKNESS_MM + 90.0) / 1000.0, y / 1000.0)))
            shape = ET.SubElement(tr, "Shape")
            _material(shape, (0.02, 0.02, 0.02), 0.0)
            ET.SubElement(shape, "Cylinder", radius=_f(pocket.radius_mm / 1000.0), height="0.18")
    else:
        _box(group, (L / 2.0, -BAIZE_THICKNESS_MM / 2.0, W / 2.0), (L, BAIZE_THICKNESS_MM, W), table.baize_rgb, "baize")
        h = top + BAIZE_THICKNESS_MM
        yc = top - h / 2.0
        _box(group, (L / 2.0, yc, -T / 2.0), (L + 2 * T, h, T), table.rail_rgb, "rail_1")
        _box(group, (L / 2.0, yc, W + T / 2.0), (L + 2 * T, h, T), table.rail_rgb, "rail_2")
        _box(group, (-T / 2.0, yc, W / 2.0), (T, h, W), table.rail_rgb, "rail_3")
        _box(group, (L + T / 2.0, yc, W / 2.0), (T, h, W), table.rail_rgb, "rail_4")
    body_h = 500.0
    _box(group, (L / 2.0, -200.0 - body_h / 2.0, W / 2.0), (L + 2 * T, body_h, W + 2 * T), table.rail_rgb, "body")


def _ball_keys(frames: np.ndarray, xyz_m: np.ndarray, f0: int, span: int) -> Tuple[np.ndarray, np.ndarray]:
    """Normalised keys in [0, 1] and (N, 3) values, with interior keys of resting stretches dropped."""
    keys = (frames.astype(np.float64) - f0) / float(span) if span > 0 else np.zeros(len(frames))
    keep = np.ones(len(keys), bool)
    if len(keys) > 2:
        same_prev = np.all(np.abs(xyz_m[1:-1] - xyz_m[:-2]) <= _KEEP_TOL_MM / 1000.0, axis=1)
        same_next = np.all(np.abs(xyz_m[1:-1] - xyz_m[2:]) <= _KEEP_TOL_MM / 1000.0, axis=1)
        keep[1:-1] = ~(same_prev & same_next)
    keys, vals = keys[keep], xyz_m[keep]
    # Hold the first and last positions over the whole cycle.
    if keys[0] > 0.0:
        keys, vals = np.concatenate([[0.0], keys]), np.vstack([vals[:1], vals])
    if keys[-1] < 1.0:
        keys, vals = np.concatenate([keys, [1.0]]), np.vstack([vals, vals[-1:]])
    return np.clip(keys, 0.0, 1.0), vals


def _ball_positions_m(ball, radius_mm: float, table: TableSpec) -> np.ndarray:
    """(N, 3) X3D positions in metres of one BallTrack: on the table at height radius + z_mm;
    potted, parked below the baize at the nearest pocket (or where it was last seen)."""
    x = ball.xy_mm[:, 0].copy()
    z = ball.xy_mm[:, 1].copy()
    y = radius_mm + np.minimum(ball.z_mm, 0.0)
    pockets = table.pockets()
    if ball.potted.any():
        idx = np.flatnonzero(ball.potted)
        px, py = x[idx[0]], z[idx[0]]
        if pockets:
            d = [math.hypot(px - p.centre_mm[0], py - p.centre_mm[1]) for p in pockets]
            k = int(np.argmin(d))
            if d[k] <= 3.0 * max(pockets[k].radius_mm, radius_mm):
                px, py = pockets[k].centre_mm
        x[idx], z[idx] = px, py
        y[idx] = np.minimum(y[idx], -POTTED_DEPTH_MM)
    return np.column_stack([x, y, z]) / 1000.0


def shot_to_x3d(shot: ShotTrack, modality: Modality, title: Optional[str] = None) -> str:
    """The X3D 4.0 XML document (a str) reconstructing ``shot`` on ``modality``'s table.

    Pass the smoothed track (``analyse_shot``'s first result, ``ShotPipeline.smoothed``) when
    there is one: the animation replays exactly the positions given. Ball radii come from the
    modality (``radius_mm``); balls unknown to it use ``radius_px`` at the shot's scale.
    """
    table = modality.table
    L, W = table.length_mm, table.width_mm
    T = table.cushion_width_mm + table.rail_width_mm
    x3d = ET.Element("X3D", profile="Immersive", version="4.0")
    x3d.set("xmlns:xsd", "http://www.w3.org/2001/XMLSchema-instance")
    x3d.set("xsd:noNamespaceSchemaLocation", "https://www.web3d.org/specifications/x3d-4.0.xsd")
    head = ET.SubElement(x3d, "head")
    name = title or f"molt {shot.modality} shot"
    ET.SubElement(head, "meta", name="title", content=name)
    ET.SubElement(head, "meta", name="generator", content="molt_core.x3d")
    scene = ET.SubElement(x3d, "Scene")
    ET.SubElement(scene, "WorldInfo", title=name)
    ET.SubElement(scene, "NavigationInfo", type='"EXAMINE" "ANY"', headlight="true")
    ET.SubElement(scene, "Background", skyColor="0.12 0.12 0.14")

    centre = (L / 2000.0, 0.0, W / 2000.0)
    fov = 0.7854
    h_top = ((L + 2 * T) / 2000.0) / math.tan(fov / 2.0) * 1.1
    top_eye = (centre[0], h_top, centre[2])
    ET.SubElement(scene, "Viewpoint", DEF="view_top", description="Top view", fieldOfView=_f(fov),
                  position=_vec(top_eye), orientation=_vec((1.0, 0.0, 0.0, -math.pi / 2.0)),
                  centerOfRotation=_vec(centre))
    player_eye = (-(T + 750.0) / 1000.0, 1.45, centre[2])
    ET.SubElement(scene, "Viewpoint", DEF="view_player", description="Player's view", fieldOfView=_f(fov),
                  position=_vec(player_eye), orientation=_vec(_look_at(player_eye, centre)),
                  centerOfRotation=_vec(centre))
    ET.SubElement(scene, "DirectionalLight", direction="-0.3 -1 -0.2", intensity="0.6")
    _table(scene, table)

    all_frames = np.concatenate([b.frames for b in shot.balls] + [np.zeros(0, np.int64)])
    f0 = int(all_frames.min()) if len(all_frames) else 0
    f1 = int(all_frames.max()) if len(all_frames) else 0
    span = f1 - f0
    duration = span / float(shot.fps) if span > 0 else 1.0
    ET.SubElement(scene, "TimeSensor", DEF="clock", cycleInterval=_f(duration), loop="true")
    scale = _shot_px_per_mm(shot)
    routes = []
    for b in shot.balls:
        try:
            radius_mm = modality.ball(b.id).radius_mm
        except KeyError:
            radius_mm = b.radius_px / scale
        colour = modality.colours.get(b.colour)
        rgb = colour.display_rgb if colour is not None else (0.5, 0.5, 0.5)
        bname, pname = def_name("ball", b.id), def_name("path", b.id)
        if len(b.frames):
            pos = _ball_positions_m(b, radius_mm, table)
            keys, vals = _ball_keys(b.frames, pos, f0, span)
        else:
            keys, vals = np.array([0.0, 1.0]), np.array([[0.0, -POTTED_DEPTH_MM / 1000.0, 0.0]] * 2)
        tr = ET.SubElement(scene, "Transform", DEF=bname, translation=_vec(vals[0]))
        shape = ET.SubElement(tr, "Shape")
        _material(shape, rgb, 0.6)
        ET.SubElement(shape, "Sphere", radius=_f(radius_mm / 1000.0))
        ET.SubElement(scene, "PositionInterpolator", DEF=pname, key=_vec(keys), keyValue=_vecs(vals))
        routes.append(("clock", "fraction_changed", pname, "set_fraction"))
        routes.append((pname, "value_changed", bname, "set_translation"))
    for fn, ff, tn, tf in routes:
        ET.SubElement(scene, "ROUTE", fromNode=fn, fromField=ff, toNode=tn, toField=tf)
    _indent(x3d)
    body = ET.tostring(x3d, encoding="unicode")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + DOCTYPE + "\n" + body + "\n"


def _shot_px_per_mm(shot: ShotTrack) -> float:
    c = np.asarray(shot.corners_px, float).reshape(4, 2)
    L, W = shot.size_mm
    sides = [np.linalg.norm(c[1] - c[0]) / L, np.linalg.norm(c[2] - c[1]) / W,
             np.linalg.norm(c[3] - c[2]) / L, np.linalg.norm(c[0] - c[3]) / W]
    return float(max(np.mean(sides), 1e-6))


def _indent(elem: ET.Element, level: int = 0) -> None:
    """Pretty-print in place (ElementTree.indent is Python 3.9+)."""
    pad = "\n" + "  " * level
    if len(elem):
        if not (elem.text or "").strip():
            elem.text = pad + "  "
        for child in elem:
            _indent(child, level + 1)
        if not (child.tail or "").strip():
            child.tail = pad
    if level and not (elem.tail or "").strip():
        elem.tail = pad
