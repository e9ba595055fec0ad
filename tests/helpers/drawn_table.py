"""Test helper: draw an overhead billiards table with known geometry (no simulator needed).

The playing area (cushion noses) is mapped to the image by a homography from table mm, so
mild perspective and rotation are exact. Everything is drawn at 4x and averaged down, so
edges are anti-aliased and a ball's centre is known to a small fraction of a pixel.
"""
import functools
from typing import List, Sequence, Tuple

import cv2
import numpy as np

from molt_core.geometry import apply_homography, homography_from_points

SS = 4  # supersampling factor


def table_homography(frame_size: Tuple[int, int], size_mm: Tuple[float, float], px_per_mm: float,
                     rotation_deg: float = 0.0, keystone: float = 0.0, shift_px: Tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """3x3 homography table mm -> image px: centred, rotated, with a keystone (relative
    widening of the bottom edge) for mild perspective."""
    w, h = frame_size
    length, width = size_mm
    hl, hw = length * px_per_mm / 2.0, width * px_per_mm / 2.0
    quad = np.array([[-hl * (1 - keystone), -hw], [hl * (1 - keystone), -hw], [hl * (1 + keystone), hw], [-hl * (1 + keystone), hw]])
    a = np.deg2rad(rotation_deg)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    quad = quad @ rot.T + np.array([(w - 1) / 2.0 + shift_px[0], (h - 1) / 2.0 + shift_px[1]])
    return homography_from_points(np.array([[0, 0], [length, 0], [length, width], [0, width]], float), quad)


def _poly(img: np.ndarray, h_mm: np.ndarray, pts_mm: np.ndarray, colour) -> None:
    px = apply_homography(h_mm, pts_mm) * SS + (SS - 1) / 2.0
    cv2.fillPoly(img, [np.round(px * 16).astype(np.int32)], colour, lineType=cv2.LINE_AA, shift=4)


def draw_table(frame_size: Tuple[int, int] = (640, 480), size_mm: Tuple[float, float] = (1854.0, 935.0),
               px_per_mm: float = 0.2833, rotation_deg: float = 1.5, keystone: float = 0.01,
               baize_bgr=(40, 120, 20), cushion_bgr=(30, 100, 15), rail_bgr=(20, 60, 110), floor_bgr=(25, 25, 25),
               cushion_mm: float = 50.0, rail_mm: float = 80.0, pockets_mm: float = 0.0,
               balls: Sequence[Tuple[float, float, float, Tuple[int, int, int]]] = (),
               halos: Sequence[Tuple[float, float, float]] = (), noise: float = 2.0, seed: int = 0
               ) -> Tuple[np.ndarray, np.ndarray, List[Tuple[float, float]]]:
    """(frame (h, w, 3) uint8 BGR, nose corners (4, 2) px clockwise from top-left, ball
    centres px). balls: (x_mm, y_mm, radius_mm, bgr); halos: (x_mm, y_mm, radius_mm) thin
    bright rings like a projector's; pockets_mm: pocket radius at the six pockets (0: none)."""
    w, h = frame_size
    L, W = size_mm
    hm = table_homography(frame_size, size_mm, px_per_mm, rotation_deg, keystone)
    big = np.zeros((h * SS, w * SS, 3), np.uint8)
    big[:] = floor_bgr
    c, r = cushion_mm, rail_mm
    _poly(big, hm, np.array([[-c - r, -c - r], [L + c + r, -c - r], [L + c + r, W + c + r], [-c - r, W + c + r]]), rail_bgr)
    _poly(big, hm, np.array([[-c, -c], [L + c, -c], [L + c, W + c], [-c, W + c]]), cushion_bgr)
    _poly(big, hm, np.array([[0, 0], [L, 0], [L, W], [0, W]]), baize_bgr)
    if pockets_mm > 0:
        for px_mm in ((0, 0), (L / 2, -pockets_mm * 0.3), (L, 0), (L, W), (L / 2, W + pockets_mm * 0.3), (0, W)):
            ctr = apply_homography(hm, np.array([px_mm], float))[0] * SS + (SS - 1) / 2.0
            cv2.circle(big, tuple(np.round(ctr * 16).astype(int)), int(round(pockets_mm * px_per_mm * SS * 16)),
                       (5, 5, 5), -1, cv2.LINE_AA, 4)
    centres = []
    yy, xx = np.mgrid[0:h * SS, 0:w * SS].astype(np.float32)
    for (x_mm, y_mm, r_mm, bgr) in balls:
        ctr = apply_homography(hm, np.array([[x_mm, y_mm]], float))[0]
        centres.append((float(ctr[0]), float(ctr[1])))
        cs = ctr * SS + (SS - 1) / 2.0
        rad = r_mm * px_per_mm * SS
        x0, x1 = int(cs[0] - rad - 2), int(cs[0] + rad + 3)
        y0, y1 = int(cs[1] - rad - 2), int(cs[1] + rad + 3)
        d = np.sqrt((xx[y0:y1, x0:x1] - cs[0]) ** 2 + (yy[y0:y1, x0:x1] - cs[1]) ** 2)
        inside = d <= rad
        shade = (0.55 + 0.45 * np.sqrt(np.clip(1.0 - (d / rad) ** 2, 0.0, 1.0)))[..., None]  # symmetric limb darkening
        patch = big[y0:y1, x0:x1].astype(np.float32)
        col = np.array(bgr, np.float32)[None, None, :] * shade
        big[y0:y1, x0:x1] = np.where(inside[..., None], col, patch).astype(np.uint8)
    for (x_mm, y_mm, r_mm) in halos:
        ctr = apply_homography(hm, np.array([[x_mm, y_mm]], float))[0] * SS + (SS - 1) / 2.0
        cv2.circle(big, tuple(np.round(ctr * 16).astype(int)), int(round(r_mm * px_per_mm * SS * 16)),
                   (230, 230, 140), max(1, SS), cv2.LINE_AA, 4)
    img = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA).astype(np.float32)
    img = cv2.GaussianBlur(img, (0, 0), 0.6)
    rng = np.random.default_rng(seed)
    img += rng.normal(0.0, noise, img.shape)
    frame = np.clip(np.round(img), 0, 255).astype(np.uint8)
    nose = apply_homography(hm, np.array([[0, 0], [L, 0], [L, W], [0, W]], float))
    return frame, nose, centres


def ball_colours_bgr() -> dict:
    """Plain BGR colours for drawn balls, far from the default HSV range borders."""
    return {"white": (235, 240, 240), "black": (20, 20, 20), "red": (20, 20, 200), "yellow": (30, 210, 230),
            "blue": (200, 60, 20), "pink": (170, 150, 245), "brown": (20, 60, 120), "green": (60, 140, 10)}




@functools.lru_cache(maxsize=8)
def sim_clip(name: str, seed: int, tier: str = "realistic"):
    """A simulator clip (rendering one takes seconds: the test modules share them)."""
    from molt_core.sim import simulate_shot
    return simulate_shot(name, seed, tier=tier)
