"""The X3D table's pocket cut-outs follow the pocket setting (TableSpec.*_pocket_setback_mm):
the baize is the playing area minus the parts of the pockets' circles on it, and the rails
with the baize and the holes cover the whole frame."""
import math

import numpy as np
import pytest

from molt_core.table import TableSpec
from molt_core.x3d import baize_outline_mm, rail_outlines_mm


def _area(poly) -> float:
    p = np.asarray(poly, float)
    return 0.5 * abs(float(np.dot(p[:-1, 0], p[1:, 1]) - np.dot(p[1:, 0], p[:-1, 1])))


def _disc_in_box(cx, cy, r, box, n=2000) -> float:
    """Area of the disc inside the axis-aligned box (x0, y0, x1, y1), by midpoint sums over x."""
    x0, y0, x1, y1 = box
    xs = np.linspace(max(cx - r, x0), min(cx + r, x1), n + 1)
    xm = 0.5 * (xs[1:] + xs[:-1])
    h = np.sqrt(np.maximum(r * r - (xm - cx) ** 2, 0.0))
    lo, hi = np.maximum(cy - h, y0), np.minimum(cy + h, y1)
    return float(np.sum(np.maximum(hi - lo, 0.0)) * (xs[1] - xs[0]))


@pytest.mark.parametrize("sc, ss", [(0.0, 0.0), (-5.0, 25.0), (20.0, -30.0)])
def test_cut_outs_follow_the_pockets(sc, ss):
    t = TableSpec(corner_pocket_radius_mm=51.0, side_pocket_radius_mm=47.0, corner_pocket_setback_mm=sc,
                  side_pocket_setback_mm=ss)
    L, W = t.length_mm, t.width_mm
    pockets = t.pockets()
    baize = baize_outline_mm(t)
    # Every point of the outline is on the rectangle's edge or on a pocket's circle.
    for x, y in baize:
        on_edge = min(abs(x), abs(x - L), abs(y), abs(y - W)) < 1e-6
        on_circle = any(abs(math.hypot(x - p.centre_mm[0], y - p.centre_mm[1]) - p.radius_mm) < 1e-6 for p in pockets)
        assert on_edge or on_circle, (x, y)
    # Area: the rectangle minus the pockets' circles inside it (the polygon's chords cost < 1 %).
    holes = sum(_disc_in_box(p.centre_mm[0], p.centre_mm[1], p.radius_mm, (0.0, 0.0, L, W)) for p in pockets)
    assert _area(baize) == pytest.approx(L * W - holes, abs=0.01 * holes)
    # Baize, rails and the holes' parts in the frame tile the frame.
    T = t.cushion_width_mm + t.rail_width_mm
    frame = (L + 2 * T) * (W + 2 * T)
    in_frame = sum(_disc_in_box(p.centre_mm[0], p.centre_mm[1], p.radius_mm, (-T, -T, L + T, W + T)) for p in pockets)
    rails = sum(_area(p) for p in rail_outlines_mm(t))
    assert _area(baize) + rails + in_frame == pytest.approx(frame, abs=0.01 * in_frame)
