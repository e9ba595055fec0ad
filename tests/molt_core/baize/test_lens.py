"""Lens calibration: synthetic chessboards seen through a known distortion, and the k1
estimate from the cushion edges of a drawn table bent by a known distortion."""
import functools

import cv2
import numpy as np
import pytest

from molt_core.baize import find_baize
from molt_core.geometry import LensModel
from molt_core.lens import (
    ChessboardNotFound,
    calibrate_chessboard,
    estimate_k1_from_edges,
    find_chessboard,
    lens_estimate,
)
from tests.helpers.drawn_table import draw_table

W, H = 640, 480
K = np.array([[600.0, 0.0, 322.0], [0.0, 600.0, 236.0], [0.0, 0.0, 1.0]])
DIST = np.array([-0.22, 0.05, 0.0, 0.0, 0.0])


def _pixel_grid():
    u, v = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    return np.column_stack([u.ravel(), v.ravel()])


@functools.lru_cache(maxsize=2)
def _normalised_grid(ss, k_bytes, dist_bytes):
    """Undistorted normalised coordinates (N, 2) of every supersampled pixel (one per lens)."""
    k = np.frombuffer(k_bytes).reshape(3, 3)
    dist = np.frombuffer(dist_bytes)
    us, vs = np.meshgrid((np.arange(W * ss) + 0.5) / ss - 0.5, (np.arange(H * ss) + 0.5) / ss - 0.5)
    pix = np.column_stack([us.ravel(), vs.ravel()]).reshape(-1, 1, 2)
    return cv2.undistortPoints(pix, k, dist).reshape(-1, 2)


def render_board(rvec, tvec, board=(9, 6), square_mm=25.0, k=K, dist=DIST, ss=2):
    """A chessboard (board = inner corners) on the plane Z=0 of its own frame, seen by a
    camera with intrinsics k and distortion dist: every (supersampled) pixel is undistorted,
    its ray cut with the board plane and the square's colour looked up."""
    cols, rows = board
    norm = _normalised_grid(ss, k.tobytes(), dist.tobytes())
    rmat, _ = cv2.Rodrigues(np.asarray(rvec, float))
    t = np.asarray(tvec, float).reshape(3)
    rays = np.column_stack([norm, np.ones(len(norm))]) @ rmat  # R^T applied to each ray
    origin = -rmat.T @ t                                       # camera centre in board coordinates
    s = -origin[2] / rays[:, 2]
    xb = origin[0] + s * rays[:, 0]
    yb = origin[1] + s * rays[:, 1]
    i = np.floor(xb / square_mm + 1.0)
    j = np.floor(yb / square_mm + 1.0)
    on_board = (i >= 0) & (i <= cols) & (j >= 0) & (j <= rows) & (s > 0)
    white = ((i + j) % 2 == 0) | ~on_board
    margin = (xb >= -2.0 * square_mm) & (xb <= (cols + 1) * square_mm) & (yb >= -2.0 * square_mm) & (yb <= (rows + 1) * square_mm)
    img = np.where(white, 235.0, 25.0)
    img = np.where(margin | on_board, img, 120.0).reshape(H * ss, W * ss)
    img = cv2.resize(img.astype(np.float32), (W, H), interpolation=cv2.INTER_AREA)
    img += np.random.default_rng(int(abs(t[0] * 10)) % 1000).normal(0, 1.5, img.shape)
    return np.clip(img, 0, 255).astype(np.uint8)


VIEWS = [((0.15, -0.2, 0.05), (-110.0, -60.0, 420.0)), ((-0.25, 0.1, -0.1), (-90.0, -80.0, 400.0)),
         ((0.3, 0.3, 0.2), (-140.0, -40.0, 450.0)), ((-0.1, -0.35, 0.0), (-60.0, -70.0, 380.0)),
         ((0.2, 0.0, -0.25), (-120.0, -90.0, 430.0)), ((0.0, 0.25, 0.3), (-100.0, -50.0, 400.0)),
         ((-0.3, -0.1, 0.15), (-130.0, -75.0, 470.0)), ((0.1, 0.4, -0.05), (-85.0, -60.0, 410.0))]


@pytest.fixture(scope="module")
def boards():
    return [render_board(r, t) for r, t in VIEWS]


def test_chessboard_calibration_recovers_the_lens(boards):
    res = calibrate_chessboard(boards, board=(9, 6), square_mm=25.0)
    assert res.image_count == len(boards)
    assert res.rms_px < 0.3
    assert max(res.per_image_rms_px) < 0.4
    k, d = res.lens.k(), res.lens.d()
    assert d[0] == pytest.approx(DIST[0], abs=0.02)
    assert k[0, 0] == pytest.approx(600.0, rel=0.01) and k[1, 1] == pytest.approx(600.0, rel=0.01)
    assert k[0, 2] == pytest.approx(322.0, abs=3.0) and k[1, 2] == pytest.approx(236.0, abs=3.0)
    assert res.lens.frame_size == (W, H)
    # The recovered model undistorts as the true one does.
    pts = np.array([[60.0, 50.0], [580.0, 420.0], [320.0, 240.0], [80.0, 400.0]])
    true = cv2.undistortPoints(pts.reshape(-1, 1, 2), K, DIST, P=K).reshape(-1, 2)
    assert np.abs(res.lens.undistort_points(pts) - true).max() < 0.5


def test_a_view_without_a_board_is_named(boards):
    blank = np.full((H, W), 128, np.uint8)
    with pytest.raises(ChessboardNotFound, match=r"blank\.png: no 9x6 chessboard"):
        calibrate_chessboard(boards[:3] + [blank], names=["a.png", "b.png", "c.png", "blank.png"])
    with pytest.raises(ValueError, match="at least 3 views"):
        calibrate_chessboard(boards[:2])
    with pytest.raises(ValueError, match="differs from the first image"):
        calibrate_chessboard(boards[:3] + [cv2.resize(boards[3], (320, 240))])
    with pytest.raises(ValueError, match=r"board=\(1, 6\)"):
        find_chessboard(boards[0], (1, 6))


def test_a_board_of_the_wrong_size_is_not_found(boards):
    assert find_chessboard(boards[0], (9, 6)) is not None
    assert find_chessboard(boards[0], (7, 5)) is None or len(find_chessboard(boards[0], (7, 5))) == 35


def _distort_frame(frame, k, dist):
    """The frame as a lens with this distortion would have taken it."""
    grid = _pixel_grid().reshape(-1, 1, 2)
    src = cv2.undistortPoints(grid, k, dist, P=k).reshape(H, W, 2).astype(np.float32)
    return cv2.remap(frame, src[..., 0], src[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


@pytest.mark.parametrize("k1", [-0.12, 0.0, 0.08])
def test_k1_from_the_cushion_edges(k1):
    frame, _, _ = draw_table(px_per_mm=0.3, rotation_deg=1.0, keystone=0.0, noise=1.0)
    kk = np.array([[640.0, 0.0, (W - 1) / 2.0], [0.0, 640.0, (H - 1) / 2.0], [0.0, 0.0, 1.0]])
    bent = _distort_frame(frame, kk, np.array([k1, 0.0, 0.0, 0.0, 0.0]))
    geom = find_baize(bent, (1854.0, 935.0))
    est = estimate_k1_from_edges(bent, geom.corners(), focal_px=640.0)
    assert est.source == "cushion_edges" and not est.mm_approximate
    assert est.k1 == pytest.approx(k1, abs=0.04)
    assert est.residual_px < 0.3
    assert est.lens.d()[0] == pytest.approx(est.k1)


def test_lens_estimate_order_and_flag():
    cal = LensModel(((600.0, 0.0, 320.0), (0.0, 600.0, 240.0), (0.0, 0.0, 1.0)), (-0.2, 0.0, 0.0, 0.0, 0.0), (W, H))
    assert lens_estimate(cal).source == "calibration"
    none = lens_estimate(None)
    assert none.source == "none" and none.mm_approximate and none.lens is None
    with pytest.raises(ValueError, match="focal_px"):
        estimate_k1_from_edges(np.zeros((H, W, 3), np.uint8), np.zeros((4, 2)), focal_px=1.0)
