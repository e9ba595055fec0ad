"""The simulated overhead camera: pinhole with a small yaw, tilt and off-centre position,
optional radial (barrel) distortion, and the exact projection the renderer and the truth share.

World frame: table millimetres (x along the long side, y across, origin at the baize corner
that appears top-left), z pointing *down* into the table (so the baize is z = 0 and a ball
centre on the baize is at z = -radius). Pixels: (0, 0) is the centre of the top-left pixel.
"""
from dataclasses import dataclass, replace
from typing import Tuple

import numpy as np

from molt_core.geometry import LensModel
from molt_core.table import Modality


@dataclass(frozen=True)
class SimCamera:
    """Intrinsics (focal_px, cx, cy), pose (rotation r_wc world->camera, centre_mm) and the
    radial distortion k1, k2 (OpenCV's model) for one frame size."""

    frame_size: Tuple[int, int]
    focal_px: float
    cx: float
    cy: float
    rot: Tuple[Tuple[float, float, float], ...]
    centre_mm: Tuple[float, float, float]
    k1: float = 0.0
    k2: float = 0.0

    @staticmethod
    def for_modality(modality: Modality, frame_size: Tuple[int, int], yaw_deg: float, offset_mm: Tuple[float, float],
                     tilt_deg: Tuple[float, float] = (0.0, 0.0), principal_offset_px: Tuple[float, float] = (0.0, 0.0),
                     k1: float = 0.0, k2: float = 0.0) -> "SimCamera":
        """A camera at the modality's CameraSpec height above the table centre (plus offset_mm),
        looking down, turned by yaw_deg about the vertical and tilted by tilt_deg (about x, y)."""
        w, h = int(frame_size[0]), int(frame_size[1])
        if not (64 <= w <= 8192 and 48 <= h <= 8192):
            raise ValueError(f"frame_size={frame_size} must be within [64, 8192] x [48, 8192] px")
        cam = modality.camera
        f = cam.focal_px * w / float(cam.reference_width_px)
        t = modality.table
        cx = (w - 1) / 2.0 + principal_offset_px[0]
        cy = (h - 1) / 2.0 + principal_offset_px[1]
        yaw = np.deg2rad(yaw_deg)
        ax, ay = np.deg2rad(tilt_deg[0]), np.deg2rad(tilt_deg[1])
        rz = np.array([[np.cos(yaw), np.sin(yaw), 0.0], [-np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        rx = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(ax), np.sin(ax)], [0.0, -np.sin(ax), np.cos(ax)]])
        ry = np.array([[np.cos(ay), 0.0, -np.sin(ay)], [0.0, 1.0, 0.0], [np.sin(ay), 0.0, np.cos(ay)]])
        r = rx @ ry @ rz
        centre = (t.length_mm / 2.0 + offset_mm[0], t.width_mm / 2.0 + offset_mm[1], -cam.height_mm)
        return SimCamera((w, h), float(f), float(cx), float(cy), tuple(map(tuple, r.tolist())), centre, float(k1), float(k2))

    def r(self) -> np.ndarray:
        return np.asarray(self.rot, dtype=np.float64)

    def k(self) -> np.ndarray:
        return np.array([[self.focal_px, 0.0, self.cx], [0.0, self.focal_px, self.cy], [0.0, 0.0, 1.0]])

    def moved(self, dx_mm: float, dy_mm: float, yaw_deg: float) -> "SimCamera":
        """This camera knocked on its mount: its centre moved by (dx_mm, dy_mm) over the table and
        turned by yaw_deg about the vertical (the lens and the sensor unchanged)."""
        a = np.deg2rad(float(yaw_deg))
        rz = np.array([[np.cos(a), np.sin(a), 0.0], [-np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        r = self.r() @ rz
        c = (self.centre_mm[0] + float(dx_mm), self.centre_mm[1] + float(dy_mm), self.centre_mm[2])
        return replace(self, rot=tuple(map(tuple, r.tolist())), centre_mm=c)

    def lens(self) -> LensModel:
        """The lens as molt_core.geometry sees it (K and OpenCV distortion k1, k2, p1, p2, k3)."""
        return LensModel(tuple(map(tuple, self.k().tolist())), (self.k1, self.k2, 0.0, 0.0, 0.0), self.frame_size)

    def to_camera(self, pts_mm: np.ndarray) -> np.ndarray:
        """(..., 3) world mm -> (..., 3) camera frame mm (z = depth along the optical axis)."""
        p = np.asarray(pts_mm, dtype=np.float64)
        return (p - np.asarray(self.centre_mm)) @ self.r().T

    def distort_normalised(self, xn: np.ndarray, yn: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        r2 = xn * xn + yn * yn
        g = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
        return xn * g, yn * g

    def undistort_normalised(self, xd: np.ndarray, yd: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Inverse of distort_normalised by fixed-point iteration (exact to ~1e-9 for |k1| < 0.2)."""
        xn, yn = np.array(xd, dtype=np.float64), np.array(yd, dtype=np.float64)
        if self.k1 == 0.0 and self.k2 == 0.0:
            return xn, yn
        for _ in range(20):
            r2 = xn * xn + yn * yn
            g = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
            xn, yn = xd / g, yd / g
        return xn, yn

    def project(self, pts_mm: np.ndarray) -> np.ndarray:
        """(..., 3) world mm -> (..., 2) float64 source pixels (distortion included)."""
        pc = self.to_camera(pts_mm)
        z = pc[..., 2]
        xn, yn = pc[..., 0] / z, pc[..., 1] / z
        xd, yd = self.distort_normalised(xn, yn)
        return np.stack([self.focal_px * xd + self.cx, self.focal_px * yd + self.cy], axis=-1)

    def project_plane(self, pts_xy_mm: np.ndarray, z_mm: float = 0.0) -> np.ndarray:
        """(..., 2) table mm on the plane z = z_mm (z down) -> (..., 2) source pixels."""
        p = np.asarray(pts_xy_mm, dtype=np.float64)
        full = np.concatenate([p, np.full(p.shape[:-1] + (1,), float(z_mm))], axis=-1)
        return self.project(full)

    def sphere_radius_px(self, centres_mm: np.ndarray, radius_mm: float) -> np.ndarray:
        """(..., 3) sphere centres -> (...,) apparent radius in pixels (f * r / depth)."""
        pc = self.to_camera(centres_mm)
        return self.focal_px * radius_mm / pc[..., 2]

    def rays_to_plane(self, u: np.ndarray, v: np.ndarray, z_mm: float) -> Tuple[np.ndarray, np.ndarray]:
        """Source pixel coordinates (any shape) -> table (x, y) mm where their rays meet z = z_mm."""
        xd = (np.asarray(u, dtype=np.float64) - self.cx) / self.focal_px
        yd = (np.asarray(v, dtype=np.float64) - self.cy) / self.focal_px
        xn, yn = self.undistort_normalised(xd, yd)
        r = self.r()
        # ray direction in world = R^T [xn, yn, 1]
        dx = r[0, 0] * xn + r[1, 0] * yn + r[2, 0]
        dy = r[0, 1] * xn + r[1, 1] * yn + r[2, 1]
        dz = r[0, 2] * xn + r[1, 2] * yn + r[2, 2]
        s = (z_mm - self.centre_mm[2]) / dz
        return self.centre_mm[0] + s * dx, self.centre_mm[1] + s * dy

    def baize_corners_px(self, length_mm: float, width_mm: float) -> np.ndarray:
        """(4, 2) projected baize corners, clockwise from the one at table (0, 0) (top-left)."""
        mm = np.array([[0.0, 0.0], [length_mm, 0.0], [length_mm, width_mm], [0.0, width_mm]])
        return self.project_plane(mm, 0.0)
