import numpy as np
import pytest

from molt_core.geometry import BaizeGeometry, nominal_geometry, order_corners


def test_order_corners_clockwise_from_top_left():
    pts = np.array([[600, 400], [50, 60], [600, 60], [50, 400]], float)
    c = order_corners(pts)
    assert c.tolist() == [[50, 60], [600, 60], [600, 400], [50, 400]]


def test_order_corners_portrait_table_starts_a_long_side():
    pts = np.array([[100, 20], [300, 20], [300, 460], [100, 460]], float)
    c = order_corners(pts)
    assert np.linalg.norm(c[1] - c[0]) > np.linalg.norm(c[3] - c[0])


def test_homography_round_trip():
    g = nominal_geometry((640, 480), (1854, 935), 0.2833)
    mm = np.array([[0, 0], [1854, 935], [927, 467.5]])
    px = g.mm_to_px(mm)
    assert np.allclose(g.px_to_mm(px), mm, atol=1e-6)
    assert px[2] == pytest.approx([319.5, 239.5], abs=1e-6)
    assert g.px_per_mm() == pytest.approx(0.2833, rel=1e-6)


def test_mask_covers_inside_only():
    g = BaizeGeometry(((100, 100), (500, 100), (500, 300), (100, 300)), (1854, 935))
    m = g.mask((640, 480))
    assert m[200, 300] == 255 and m[50, 50] == 0 and m[200, 550] == 0
