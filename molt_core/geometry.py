"""Plane geometry between image pixels and table millimetres.

Table millimetres have their origin at the baize corner ``corners_px[0]`` names (top-left in
the image), x along the long side, y across, z up from the baize. Pixel coordinates have
(0, 0) at the centre of the top-left pixel.
"""
from dataclasses import dataclass
from typing import Optional, Tuple

import cv2
import numpy as np


@dataclass(frozen=True)
class LensModel:
    """Pinhole intrinsics and OpenCV distortion coefficients for a given frame size."""

    camera_matrix: Tuple[Tuple[float, float, float], ...]
    dist_coeffs: Tuple[float, ...]
    frame_size: Tuple[int, int]

    def k(self) -> np.ndarray:
        return np.asarray(self.camera_matrix, dtype=np.float64).reshape(3, 3)

    def d(self) -> np.ndarray:
        return np.asarray(self.dist_coeffs, dtype=np.float64).ravel()

    def scaled_to(self, frame_size: Tuple[int, int]) -> "LensModel":
        """The same lens at another resolution (intrinsics scale, distortion does not)."""
        sx = frame_size[0] / self.frame_size[0]
        sy = frame_size[1] / self.frame_size[1]
        k = self.k().copy()
        k[0, :] *= sx
        k[1, :] *= sy
        k[2, :] = (0.0, 0.0, 1.0)
        return LensModel(tuple(map(tuple, k.tolist())), self.dist_coeffs, tuple(frame_size))

    def undistort_points(self, pts_px: np.ndarray) -> np.ndarray:
        """(N, 2) float source pixels -> (N, 2) float64 undistorted pixels (same K)."""
        pts = np.asarray(pts_px, dtype=np.float64).reshape(-1, 1, 2)
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        out = cv2.undistortPoints(pts, self.k(), self.d(), P=self.k())
        return out.reshape(-1, 2)

    def distort_points(self, pts_px: np.ndarray) -> np.ndarray:
        """(N, 2) undistorted pixels -> (N, 2) float64 source pixels."""
        pts = np.asarray(pts_px, dtype=np.float64).reshape(-1, 2)
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        k = self.k()
        norm = np.column_stack([(pts[:, 0] - k[0, 2]) / k[0, 0], (pts[:, 1] - k[1, 2]) / k[1, 1], np.ones(len(pts))])
        out, _ = cv2.projectPoints(norm.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, self.d())
        return out.reshape(-1, 2)


def order_corners(corners_px: np.ndarray) -> np.ndarray:
    """Four points in any order -> (4, 2) float64 clockwise from the top-left (image y down).

    The first corner is the one of the top-left pair that begins a long side, so that x
    along the long side runs from corners[0] to corners[1].
    """
    c = np.asarray(corners_px, dtype=np.float64).reshape(4, 2)
    centre = c.mean(axis=0)
    ang = np.arctan2(c[:, 1] - centre[1], c[:, 0] - centre[0])
    c = c[np.argsort(ang)]  # clockwise in image coordinates (y down), starting near -pi
    start = int(np.argmin(c.sum(axis=1)))
    c = np.roll(c, -start, axis=0)
    if np.linalg.norm(c[1] - c[0]) < np.linalg.norm(c[3] - c[0]):
        # The long side runs down the image: start from the corner after so x follows it.
        c = np.roll(c, -1, axis=0)
    return c


@dataclass(frozen=True)
class BaizeGeometry:
    """The playing area in the (undistorted) image and its mapping to table millimetres."""

    corners_px: Tuple[Tuple[float, float], ...]
    size_mm: Tuple[float, float]
    confidence: float = 1.0

    def corners(self) -> np.ndarray:
        return np.asarray(self.corners_px, dtype=np.float64).reshape(4, 2)

    def mm_corners(self) -> np.ndarray:
        L, W = self.size_mm
        return np.array([[0.0, 0.0], [L, 0.0], [L, W], [0.0, W]])

    def h_px_to_mm(self) -> np.ndarray:
        return homography_from_points(self.corners(), self.mm_corners())

    def h_mm_to_px(self) -> np.ndarray:
        return np.linalg.inv(self.h_px_to_mm())

    def px_to_mm(self, pts_px: np.ndarray) -> np.ndarray:
        """(N, 2) undistorted pixels -> (N, 2) table millimetres."""
        return apply_homography(self.h_px_to_mm(), pts_px)

    def mm_to_px(self, pts_mm: np.ndarray) -> np.ndarray:
        """(N, 2) table millimetres -> (N, 2) undistorted pixels."""
        return apply_homography(self.h_mm_to_px(), pts_mm)

    def px_per_mm(self) -> float:
        """Mean scale along the four sides."""
        c = self.corners()
        L, W = self.size_mm
        sides = [np.linalg.norm(c[1] - c[0]) / L, np.linalg.norm(c[2] - c[1]) / W,
                 np.linalg.norm(c[3] - c[2]) / L, np.linalg.norm(c[0] - c[3]) / W]
        return float(np.mean(sides))

    def diagonal_px(self) -> float:
        c = self.corners()
        return float(max(np.linalg.norm(c[2] - c[0]), np.linalg.norm(c[3] - c[1])))

    def mask(self, frame_size: Tuple[int, int], inset_px: float = 0.0) -> np.ndarray:
        """(h, w) uint8 mask, 255 inside the baize polygon shrunk by ``inset_px``."""
        w, h = frame_size
        c = self.corners()
        if inset_px:
            centre = c.mean(axis=0)
            d = c - centre
            n = np.linalg.norm(d, axis=1, keepdims=True)
            c = centre + d * np.maximum(n - inset_px * 1.4142, 0.0) / np.maximum(n, 1e-9)
        m = np.zeros((h, w), np.uint8)
        cv2.fillConvexPoly(m, np.round(c * 16).astype(np.int32), 255, lineType=cv2.LINE_8, shift=4)
        return m


def homography_from_points(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """3x3 float64 homography mapping four (or more, least squares) src points onto dst."""
    s = np.asarray(src, dtype=np.float64).reshape(-1, 2)
    d = np.asarray(dst, dtype=np.float64).reshape(-1, 2)
    rows = []
    for (x, y), (u, v) in zip(s, d):
        rows.append([x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y, -u])
        rows.append([0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y, -v])
    _, _, vt = np.linalg.svd(np.asarray(rows))
    h = vt[-1].reshape(3, 3)
    return h / h[2, 2]


def apply_homography(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(N, 2) points through a 3x3 homography -> (N, 2) float64."""
    p = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    q = np.column_stack([p, np.ones(len(p))]) @ np.asarray(h, dtype=np.float64).T
    return q[:, :2] / q[:, 2:3]


def nominal_geometry(frame_size: Tuple[int, int], size_mm: Tuple[float, float], px_per_mm: float) -> BaizeGeometry:
    """A baize centred in the frame at the given scale (for synthetic set-ups and fallbacks)."""
    w, h = frame_size
    L, W = size_mm
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    hl, hw = L * px_per_mm / 2.0, W * px_per_mm / 2.0
    corners = ((cx - hl, cy - hw), (cx + hl, cy - hw), (cx + hl, cy + hw), (cx - hl, cy + hw))
    return BaizeGeometry(corners, (float(L), float(W)), 1.0)


def lens_or_none(lens: Optional[LensModel], frame_size: Tuple[int, int]) -> Optional[LensModel]:
    """The lens scaled to this frame size, or None."""
    if lens is None:
        return None
    if tuple(lens.frame_size) == tuple(frame_size):
        return lens
    return lens.scaled_to(frame_size)
