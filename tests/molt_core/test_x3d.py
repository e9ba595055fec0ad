import math
import xml.etree.ElementTree as ET
from typing import Sequence

import cv2
import numpy as np
import pytest

from molt_core.shot import BallTrack, ShotTrack
from molt_core.table import modality_preset
from molt_core.x3d import baize_outline_mm, rail_outlines_mm, shot_to_x3d


def rotate(axis_angle: Sequence[float], v: Sequence[float]) -> np.ndarray:
    """Rotate vector ``v`` by an X3D axis-angle rotation (Rodrigues' formula)."""
    k = np.asarray(axis_angle[:3], float)
    k = k / np.linalg.norm(k)
    a = float(axis_angle[3])
    v = np.asarray(v, float)
    return v * math.cos(a) + np.cross(k, v) * math.sin(a) + k * np.dot(k, v) * (1.0 - math.cos(a))


def _area(poly):
    p = np.asarray(poly, float)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _floats(text):
    return [float(t) for t in text.replace(",", " ").split()]


def _shot(modality, n=41, fps=20.0, potted_id=None):
    """A hand-made shot: the white rolls along the table, one ball sinks in the top-left pocket."""
    L, W = modality.table.length_mm, modality.table.width_mm
    s = 0.3  # px per mm
    corners = np.array([[10, 10], [10 + L * s, 10], [10 + L * s, 10 + W * s], [10, 10 + W * s]])
    balls = []
    frames = np.arange(n)
    for k, spec in enumerate(modality.balls):
        xy_mm = np.tile([200.0 + 60.0 * k, 300.0 + 10.0 * (k % 5)], (n, 1))
        z = np.zeros(n)
        potted = np.zeros(n, bool)
        if spec.id == "white":
            xy_mm[:, 0] = np.linspace(300.0, 1500.0, n)
            xy_mm[:, 1] = 500.0
        if spec.id == potted_id:
            xy_mm[:, :] = 30.0                       # reaches the pocket mouth at the pot frame
            xy_mm[:n // 2, 0] = np.linspace(200.0, 30.0, n // 2)
            xy_mm[:n // 2, 1] = np.linspace(200.0, 30.0, n // 2)
            potted[n // 2:] = True
            z[n // 2 - 3:n // 2] = [-5.0, -15.0, -30.0]
        xy_px = corners[0] + xy_mm * s
        balls.append(BallTrack(spec.id, spec.colour, spec.radius_mm * s, frames, xy_px, xy_mm, z, potted))
    return ShotTrack(modality.name, fps, (640, 480), n, corners, (L, W), balls)


@pytest.fixture(scope="module")
def snooker_doc():
    m = modality_preset("snooker")
    text = shot_to_x3d(_shot(m, potted_id="red_1"), m)
    return m, text, ET.fromstring(text.split("\n", 2)[2])


def test_document_is_well_formed_x3d_40(snooker_doc):
    _, text, root = snooker_doc
    assert text.startswith('<?xml version="1.0" encoding="UTF-8"?>\n<!DOCTYPE X3D')
    ET.fromstring(text.encode("utf-8"))  # the whole document, declaration and doctype included
    assert root.tag == "X3D" and root.get("profile") == "Immersive" and root.get("version") == "4.0"
    assert root.find("Scene") is not None and root.find("head/meta[@name='title']") is not None


def test_balls_spheres_colours_and_routes(snooker_doc):
    m, _, root = snooker_doc
    scene = root.find("Scene")
    defs = {e.get("DEF"): e for e in scene.iter() if e.get("DEF")}
    for spec in m.balls:
        tr = defs[f"ball_{spec.id}"]
        sphere = tr.find("Shape/Sphere")
        assert float(sphere.get("radius")) == pytest.approx(spec.radius_mm / 1000.0, abs=1e-5)
        rgb = _floats(tr.find("Shape/Appearance/Material").get("diffuseColor"))
        assert rgb == pytest.approx(m.colours[spec.colour].display_rgb, abs=1e-5)
        assert defs[f"path_{spec.id}"].tag == "PositionInterpolator"
    clocks = scene.findall("TimeSensor")
    assert len(clocks) == 1 and clocks[0].get("DEF") == "clock" and clocks[0].get("loop") == "true"
    assert float(clocks[0].get("cycleInterval")) == pytest.approx(40 / 20.0)
    routes = {(r.get("fromNode"), r.get("fromField"), r.get("toNode"), r.get("toField")) for r in scene.findall("ROUTE")}
    for spec in m.balls:
        assert ("clock", "fraction_changed", f"path_{spec.id}", "set_fraction") in routes
        assert (f"path_{spec.id}", "value_changed", f"ball_{spec.id}", "set_translation") in routes
    for fn, _, tn, _ in routes:
        assert fn in defs and tn in defs


def test_interpolator_keys_and_values_follow_the_track(snooker_doc):
    m, _, root = snooker_doc
    scene = root.find("Scene")
    path = scene.find("PositionInterpolator[@DEF='path_white']")
    keys = np.array(_floats(path.get("key")))
    vals = np.array(_floats(path.get("keyValue"))).reshape(-1, 3)
    assert len(keys) == len(vals) and keys[0] == 0.0 and keys[-1] == 1.0 and np.all(np.diff(keys) >= 0)
    # The white moves every frame: one key per frame, x from 0.3 m to 1.5 m, z = 0.5 m, y = radius.
    assert len(keys) == 41
    assert vals[:, 0] == pytest.approx(np.linspace(0.3, 1.5, 41), abs=1e-5)
    assert vals[:, 2] == pytest.approx(0.5, abs=1e-5)
    assert vals[:, 1] == pytest.approx(0.0255, abs=1e-5)
    # A ball at rest keeps only the end keys.
    still = scene.find("PositionInterpolator[@DEF='path_black']")
    assert _floats(still.get("key")) == [0.0, 1.0]


def test_potted_ball_sinks_below_the_baize(snooker_doc):
    _, _, root = snooker_doc
    path = root.find("Scene/PositionInterpolator[@DEF='path_red_1']")
    keys = np.array(_floats(path.get("key")))
    vals = np.array(_floats(path.get("keyValue"))).reshape(-1, 3)
    y_at = lambda t: vals[np.searchsorted(keys, t), 1]  # noqa: E731
    assert y_at(0.0) == pytest.approx(0.0255, abs=1e-5)
    assert y_at(0.45) < 0.0255                           # sinking (z < 0) just before the pot
    assert y_at(1.0) < -0.1                              # potted: well below the baize
    # Parked at the top-left pocket's centre.
    assert vals[-1, 0] == pytest.approx(0.0, abs=1e-5) and vals[-1, 2] == pytest.approx(0.0, abs=1e-5)


def test_viewpoints_top_and_player(snooker_doc):
    m, _, root = snooker_doc
    vps = {v.get("DEF"): v for v in root.findall("Scene/Viewpoint")}
    assert set(vps) == {"view_top", "view_player"}
    centre = np.array([m.table.length_mm / 2000.0, 0.0, m.table.width_mm / 2000.0])
    for name, v in vps.items():
        eye = np.array(_floats(v.get("position")))
        look = rotate(_floats(v.get("orientation")), (0.0, 0.0, -1.0))
        want = (centre - eye) / np.linalg.norm(centre - eye)
        assert look == pytest.approx(want, abs=1e-4), name
        up = rotate(_floats(v.get("orientation")), (0.0, 1.0, 0.0))
        if name == "view_top":
            assert up == pytest.approx([0.0, 0.0, -1.0], abs=1e-4)   # image top (table y = 0) at the top
        else:
            assert up[1] > 0.5                                          # the player stands upright


def test_pocketed_table_extrusions_cover_the_frame_exactly():
    for name in ("snooker", "blackball"):
        t = modality_preset(name).table
        baize = baize_outline_mm(t)
        rails = rail_outlines_mm(t)
        T = t.cushion_width_mm + t.rail_width_mm
        L, W = t.length_mm, t.width_mm
        rc, rs = t.corner_pocket_radius_mm, t.side_pocket_radius_mm
        holes = 4 * math.pi * rc ** 2 + 2 * math.pi * rs ** 2
        total = _area(baize) + sum(_area(p) for p in rails) + holes
        assert total == pytest.approx((L + 2 * T) * (W + 2 * T), rel=2e-3)
        assert _area(baize) == pytest.approx(L * W - math.pi * rc ** 2 - math.pi * rs ** 2, rel=2e-3)
        # No two pieces overlap and the pocket mouths are open: rasterise at 1 px per mm.
        off = T + 5
        cover = np.zeros((int(W + 2 * off), int(L + 2 * off)), np.uint8)
        shrunk = np.zeros_like(cover)
        for poly in [baize] + rails:
            m = np.zeros_like(cover)
            cv2.fillPoly(m, [np.round((np.asarray(poly) + off) * 4).astype(np.int32)], 1, shift=2)
            cover += m
            shrunk += cv2.erode(m, np.ones((3, 3), np.uint8))
        assert shrunk.max() == 1                             # pieces meet only along their edges
        assert (cover[5:-5, 5:-5] == 0).sum() == pytest.approx(holes, rel=0.05)
        for p in t.pockets():
            x, y = int(p.centre_mm[0] + off), int(p.centre_mm[1] + off)
            assert cover[y, x] == 0, p                       # nothing drawn at a pocket centre
        assert cover[int(W / 2 + off), int(L / 2 + off)] == 1


def test_x3d_uses_the_extrusion_for_pockets_and_boxes_for_carom(snooker_doc):
    _, _, root = snooker_doc
    ex = root.findall(".//Extrusion")
    assert len(ex) == 7                                       # baize + 6 rail pieces
    for e in ex:
        cs = np.array(_floats(e.get("crossSection"))).reshape(-1, 2)
        assert cs[0] == pytest.approx(cs[-1])                 # closed cross-section
        assert e.get("convex") == "false"
    carom = modality_preset("carom")
    root_c = ET.fromstring(shot_to_x3d(_shot(carom), carom).split("\n", 2)[2])
    assert root_c.findall(".//Extrusion") == []
    assert root_c.find(".//Transform[@DEF='baize']/Shape/Box") is not None
    assert len(root_c.findall(".//Transform[@DEF='ball_white']")) == 1


def test_custom_ball_ids_become_valid_def_names():
    m = modality_preset("carom")
    shot = _shot(m)
    shot.balls[0].id = "odd id-1"
    root = ET.fromstring(shot_to_x3d(shot, m).split("\n", 2)[2])
    assert root.find(".//Transform[@DEF='ball_odd_id_1']") is not None
