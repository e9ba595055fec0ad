"""Where pots are decided follows the table's pocket setting (TableSpec.*_pocket_setback_mm):
a ball's centre is on the cloth while inside the cushion lines and outside every pocket's
circle, and a ball the tracker follows into the hole is potted where it crosses the hole's edge."""
import dataclasses

import numpy as np

from molt_core.geometry import BaizeGeometry
from molt_core.insights import analyse_shot
from molt_core.insights.events import TableFrame
from molt_core.insights.pockets import on_cloth
from molt_core.table import TableSpec, modality_preset
from tests.helpers.insights_synth import make_shot


def _with_table(**table):
    mod = modality_preset("blackball")
    return mod.with_changes(table=dataclasses.replace(mod.table, **table))


def _followed_into_the_hole(mod, hole_mm, fps=120.0):
    """The white rolled straight up into the top side pocket (simulated on ``mod``'s table), the
    tracker never marking it potted but holding it at ``hole_mm`` once it dropped, as a real
    tracker follows a ball into the dark hole."""
    shot, truth = make_shot(mod, {"white": (927.0, 500.0)}, "white", (0.0, -600.0), roll_ratio=1.0, fps=fps)
    geom = BaizeGeometry(tuple(map(tuple, np.asarray(shot.corners_px))), shot.size_mm)
    (b,) = shot.balls
    gone = b.potted.copy()
    assert gone.any()
    xy_mm, xy_px = b.xy_mm.copy(), b.xy_px.copy()
    xy_mm[gone] = hole_mm
    xy_px[gone] = geom.mm_to_px(np.asarray([hole_mm], float))[0]
    b = dataclasses.replace(b, xy_mm=xy_mm, xy_px=xy_px, z_mm=np.zeros_like(b.z_mm), potted=np.zeros_like(b.potted))
    pot = next(e for e in truth["events"] if e["type"] == "pot")
    return dataclasses.replace(shot, balls=[b]), pot


def test_on_cloth_follows_the_pockets_set_back():
    centred = TableFrame(1854.0, 935.0, np.array([[927.0, 0.0, 50.0]]))
    set_back = TableFrame(1854.0, 935.0, np.array([[927.0, -30.0, 50.0]]), np.array([[927.0, 0.0]]))
    p = np.array([[927.0, 30.0], [927.0, 19.0], [927.0, -1.0], [700.0, 10.0]])
    assert on_cloth(p, centred).tolist() == [False, False, False, True]
    assert on_cloth(p, set_back).tolist() == [True, False, False, True]


def test_a_set_back_pocket_moves_where_the_pot_is_decided():
    # The ball really drops into a hole centred 15 mm behind the line (reaching 35 mm onto the
    # cloth; more than the ball's radius, so the simulated ball meets no cushion before it).
    real = _with_table(side_pocket_setback_mm=15.0)
    assert real.table.pockets()[4].centre_mm == (927.0, -15.0)
    shot, true_pot = _followed_into_the_hole(real, (927.0, -10.0))
    _, events, _ = analyse_shot(shot, real)
    pots = [e for e in events if e["type"] == "pot"]
    assert [(e["balls"], e["pocket"]) for e in pots] == [(["white"], 4)]
    assert abs(pots[0]["frame"] - true_pot["frame"]) <= 1
    assert 30.0 <= pots[0]["y_mm"] <= 40.0  # the hole's edge, 35 mm in front of the line
    # The same track read with the hole centred on the line (reaching 50 mm onto the cloth):
    # the pot is decided where the ball crossed that circle, 15 mm (3 frames at 0.6 m/s) earlier.
    _, events0, _ = analyse_shot(shot, _with_table())
    pots0 = [e for e in events0 if e["type"] == "pot"]
    assert [(e["balls"], e["pocket"]) for e in pots0] == [(["white"], 4)]
    assert pots0[0]["frame"] <= pots[0]["frame"] - 2
    assert 45.0 <= pots0[0]["y_mm"] <= 55.0


def test_default_pockets_are_centred_on_the_lines():
    for name in ("blackball", "snooker"):
        t = modality_preset(name).table
        assert (t.corner_pocket_setback_mm, t.side_pocket_setback_mm) == (0.0, 0.0)
        L, W = t.length_mm, t.width_mm
        assert [p.centre_mm for p in t.pockets()] == [(0.0, 0.0), (L, 0.0), (L, W), (0.0, W), (L / 2, 0.0), (L / 2, W)]
        assert all(p.line_mm == p.centre_mm for p in t.pockets())
    t = TableSpec(corner_pocket_radius_mm=51.0, side_pocket_radius_mm=45.5, corner_pocket_setback_mm=-5.0,
                  side_pocket_setback_mm=24.0)
    assert [p.centre_mm for p in t.pockets()] == [(5.0, 5.0), (1849.0, 5.0), (1849.0, 930.0), (5.0, 930.0),
                                                  (927.0, -24.0), (927.0, 959.0)]
    assert [p.line_mm for p in t.pockets()][4] == (927.0, 0.0)
