"""Lens models for the overhead camera: chessboard calibration, or one radial term from the
straight cushion edges when there is no calibration.

The paper assumes frames already corrected for lens distortion. With a ``LensModel``
(``molt_core.geometry``) geometry works on undistorted pixels; the shot file keeps source
pixels. Three cases, reported by ``LensEstimate.source``:

- ``calibration``: OpenCV chessboard calibration (``calibrate_chessboard``), full model.
- ``cushion_edges``: no calibration; the cushion noses are straight lines on the real table,
  so the radial coefficient k1 that makes the detected sides straightest is estimated
  (``estimate_k1_from_edges``), with the focal length the camera set-up implies.
- ``none``: neither; millimetres are approximate (``mm_approximate``).

Pixel coordinates have (0, 0) at the centre of the top-left pixel.
"""
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import cv2
import numpy as np

from molt_core.baize.refine import colour_gradients, fit_line, side_edge_points
from molt_core.geometry import LensModel

__all__ = ["ChessboardNotFound", "CalibrationResult", "LensEstimate", "find_chessboard", "calibrate_chessboard",
           "estimate_k1_from_edges", "lens_estimate"]


class ChessboardNotFound(ValueError):
    """An image holds no complete chessboard of the expected size; the message names it."""


@dataclass(frozen=True)
class CalibrationResult:
    """A chessboard calibration: the lens, the overall and per-image RMS reprojection error
    (px), and how many images were used."""

    lens: LensModel
    rms_px: float
    per_image_rms_px: Tuple[float, ...]
    image_count: int


@dataclass(frozen=True)
class LensEstimate:
    """What is known about the lens. ``lens`` is None when nothing is; ``k1`` is the radial
    coefficient in use (0 without a lens); ``residual_px`` is the straightness residual
    (RMS px) of the cushion edges after correction (NaN when not measured);
    ``mm_approximate`` says table millimetres carry the uncorrected distortion."""

    lens: Optional[LensModel]
    source: str
    k1: float
    mm_approximate: bool
    residual_px: float = float("nan")


def _grey(image: np.ndarray) -> np.ndarray:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise ValueError(f"image must be a uint8 grey or BGR array, got {getattr(image, 'shape', None)} "
                         f"{getattr(image, 'dtype', None)}")
    if image.ndim == 3:
        if image.shape[2] != 3:
            raise ValueError(f"image must have 3 channels (BGR), got {image.shape[2]}")
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image


def _check_board(board: Tuple[int, int]) -> Tuple[int, int]:
    try:
        cols, rows = int(board[0]), int(board[1])
    except (TypeError, ValueError, IndexError):
        raise ValueError(f"board must be (columns, rows) of inner corners, got {board!r}") from None
    if not (2 <= cols <= 50 and 2 <= rows <= 50):
        raise ValueError(f"board={board!r}: inner corners per row and column must be in [2, 50]")
    return cols, rows


def find_chessboard(image: np.ndarray, board: Tuple[int, int] = (9, 6)) -> Optional[np.ndarray]:
    """Sub-pixel inner corners (N, 2) float32 of a chessboard with board = (columns, rows)
    inner corners, or None when the whole board is not found."""
    grey = _grey(image)
    cols, rows = _check_board(board)
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(grey, (cols, rows), flags=flags)
    if not found or corners is None or len(corners) != cols * rows:
        return None
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 40, 1e-3)
    corners = cv2.cornerSubPix(grey, corners.astype(np.float32), (5, 5), (-1, -1), criteria)
    return corners.reshape(-1, 2)


def calibrate_chessboard(images: Sequence[np.ndarray], board: Tuple[int, int] = (9, 6), square_mm: float = 25.0,
                         names: Optional[Sequence[str]] = None, fix_k3: bool = True) -> CalibrationResult:
    """OpenCV calibration from several views of a flat chessboard.

    images: uint8 grey or BGR frames, all the same size. board: inner corners (columns,
    rows). square_mm: side of one square. names: labels for error messages (default
    ``image 1``, ``image 2``...). fix_k3: keep the sixth-order radial term at 0 (a few
    views rarely constrain it, and a free k3 bends the model badly outside the boards).
    Raises ChessboardNotFound naming the first image without
    a board, ValueError for fewer than 3 images or mixed sizes.
    """
    cols, rows = _check_board(board)
    if not (0.1 <= float(square_mm) <= 1000.0):
        raise ValueError(f"square_mm={square_mm} must be in [0.1, 1000]")
    images = list(images)
    labels = list(names) if names is not None else [f"image {i + 1}" for i in range(len(images))]
    if len(labels) != len(images):
        raise ValueError(f"{len(labels)} names for {len(images)} images")
    if len(images) < 3:
        raise ValueError(f"calibration needs at least 3 views of the board, got {len(images)}")
    size = None
    obj = np.zeros((cols * rows, 3), np.float32)
    obj[:, :2] = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * float(square_mm)
    obj_pts, img_pts = [], []
    for image, label in zip(images, labels):
        grey = _grey(image)
        if size is None:
            size = (grey.shape[1], grey.shape[0])
        elif (grey.shape[1], grey.shape[0]) != size:
            raise ValueError(f"{label}: {grey.shape[1]}x{grey.shape[0]} differs from the first image's {size[0]}x{size[1]}")
        corners = find_chessboard(grey, (cols, rows))
        if corners is None:
            raise ChessboardNotFound(f"{label}: no {cols}x{rows} chessboard (inner corners) found")
        obj_pts.append(obj)
        img_pts.append(corners.reshape(-1, 1, 2))
    flags = cv2.CALIB_FIX_K3 if fix_k3 else 0
    rms, k, d, rvecs, tvecs = cv2.calibrateCamera(obj_pts, img_pts, size, None, None, flags=flags)
    per_image = []
    for o, p, r, t in zip(obj_pts, img_pts, rvecs, tvecs):
        proj, _ = cv2.projectPoints(o, r, t, k, d)
        per_image.append(float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - p.reshape(-1, 2)) ** 2, axis=1)))))
    lens = LensModel(tuple(tuple(float(v) for v in row) for row in k), tuple(float(v) for v in d.ravel()), size)
    return CalibrationResult(lens, float(rms), tuple(per_image), len(images))


def _straightness(sides: Sequence[np.ndarray], k1: float, k: np.ndarray) -> float:
    """RMS distance (px) of the undistorted side points from their own best lines."""
    d = np.array([k1, 0.0, 0.0, 0.0, 0.0])
    res = []
    for pts in sides:
        und = cv2.undistortPoints(pts.reshape(-1, 1, 2), k, d, P=k).reshape(-1, 2)
        c = und.mean(axis=0)
        _, _, vt = np.linalg.svd(und - c, full_matrices=False)
        normal = np.array([-vt[0, 1], vt[0, 0]])
        res.append((und - c) @ normal)
    r = np.concatenate(res)
    return float(np.sqrt(np.mean(r * r)))


def estimate_k1_from_edges(frame_bgr: np.ndarray, corners_px: np.ndarray, focal_px: Optional[float] = None,
                           k1_range: Tuple[float, float] = (-0.6, 0.6)) -> LensEstimate:
    """One radial coefficient from the straightness of the four cushion noses.

    frame_bgr: (h, w, 3) uint8 source frame. corners_px: (4, 2) the baize corners found in
    it (around the quadrilateral). focal_px: focal length in px at this frame's size (the
    camera set-up's; default the frame width, a typical overhead lens). The principal point
    is taken at the frame centre. Edge points are sampled along each side at sub-pixel
    precision (outliers such as balls against the cushion dropped), and k1 (OpenCV's radial
    term on normalised coordinates) is searched for the least RMS distance of the corrected
    points from straight lines. Returns a LensEstimate with source ``cushion_edges``, or
    ``none`` (k1 0, millimetres approximate) when the sides give too few points.
    """
    if not isinstance(frame_bgr, np.ndarray) or frame_bgr.ndim != 3 or frame_bgr.dtype != np.uint8:
        raise ValueError(f"frame_bgr must be an (h, w, 3) uint8 array, got {getattr(frame_bgr, 'shape', None)}")
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    h, w = frame_bgr.shape[:2]
    f = float(focal_px) if focal_px is not None else float(w)
    if not (0.1 * w <= f <= 20.0 * w):
        raise ValueError(f"focal_px={focal_px} must be between 0.1 and 20 frame widths ({w} px)")
    k = np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
    gx, gy = colour_gradients(frame_bgr)
    window = max(3.0, 0.006 * max(h, w))
    sides = []
    for i in range(4):
        pts = side_edge_points(gx, gy, c[i], c[(i + 1) % 4], window, end_margin=0.06, step_px=2.0)
        fit = fit_line(pts)
        if fit is None:
            continue
        _, _, _, keep = fit
        # Keep the points near the straight fit loosely: the bow of a distorted edge is signal.
        if np.count_nonzero(keep) >= 20:
            sides.append(pts)
    if len(sides) < 3:
        return LensEstimate(None, "none", 0.0, True)
    lo, hi = k1_range
    grid = np.linspace(lo, hi, 61)
    costs = [_straightness(sides, g, k) for g in grid]
    best = float(grid[int(np.argmin(costs))])
    a, b = max(lo, best - (hi - lo) / 60.0), min(hi, best + (hi - lo) / 60.0)
    for _ in range(40):  # golden-section refinement of the bracket
        m1, m2 = a + 0.382 * (b - a), a + 0.618 * (b - a)
        if _straightness(sides, m1, k) < _straightness(sides, m2, k):
            b = m2
        else:
            a = m1
    k1 = (a + b) / 2.0
    lens = LensModel(tuple(map(tuple, k.tolist())), (k1, 0.0, 0.0, 0.0, 0.0), (w, h))
    return LensEstimate(lens, "cushion_edges", float(k1), False, _straightness(sides, k1, k))


def lens_estimate(calibrated: Optional[LensModel], edges: Optional[LensEstimate] = None) -> LensEstimate:
    """The lens to use: a calibration if there is one, else the cushion-edge estimate, else
    none (millimetres approximate)."""
    if calibrated is not None:
        return LensEstimate(calibrated, "calibration", float(calibrated.d()[0]) if len(calibrated.d()) else 0.0, False)
    if edges is not None and edges.lens is not None:
        return edges
    return LensEstimate(None, "none", 0.0, True)
