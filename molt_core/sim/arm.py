"""The player: a cue, a bridge hand and forearm, the head and shoulders, that come in over the
table before a strike, address the cue ball, strike, follow through and withdraw.

Geometry is in table millimetres with heights above the baize; the renderer projects it
through the camera. A rig's ``pose(t)`` is None while the player is away.
"""
from dataclasses import dataclass
from typing import List, Optional, Tuple

import cv2
import numpy as np

from molt_core.sim.camera import SimCamera

CUE_LENGTH_MM = 1450.0
FAR_MM = 1900.0


def _ease(x: float) -> float:
    x = min(max(x, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


@dataclass(frozen=True)
class ArmRig:
    """One appearance of the player over the table.

    cue_ball_mm: (x, y) where the cue ball sits at address. direction: unit (x, y) of the
    stroke. ball_radius_mm: the cue ball's radius. side: +1 or -1, the side the bridge arm lies.
    t_enter_s .. t_gone_s: arrival starts, address position reached, strike (None: the player
    addresses the ball and walks away without striking), withdrawal starts, gone.
    reach: 1 normal; larger leans further over the table (bigger, closer, more occlusion).
    with_cue: False for an arm reaching over the table without a cue.
    colours: BGR sleeve, skin, hair, shirt. table_mm: baize (length, width); rail_mm: cushion
    plus rail width (the player's body stays near the rail's outer edge). follow_mm: how far
    the tip follows through past the contact point (less than the cue ball travels meanwhile).
    """

    cue_ball_mm: Tuple[float, float]
    direction: Tuple[float, float]
    ball_radius_mm: float
    side: float
    t_enter_s: float
    t_address_s: float
    t_strike_s: Optional[float]
    t_leave_s: float
    t_gone_s: float
    reach: float = 1.0
    with_cue: bool = True
    sleeve_bgr: Tuple[int, int, int] = (60, 40, 30)
    skin_bgr: Tuple[int, int, int] = (120, 150, 205)
    hair_bgr: Tuple[int, int, int] = (25, 30, 40)
    shirt_bgr: Tuple[int, int, int] = (50, 35, 30)
    feather_hz: float = 1.4
    table_mm: Tuple[float, float] = (1854.0, 935.0)
    follow_mm: float = 110.0
    rail_mm: float = 130.0

    def _edge_distance_mm(self) -> float:
        """Distance from the cue ball back along the stroke to the rail's outer edge."""
        d = np.asarray(self.direction, dtype=np.float64)
        d = -d / np.hypot(*d)
        x, y = self.cue_ball_mm
        L, W = self.table_mm
        m = self.rail_mm
        ts = []
        if d[0] > 1e-9:
            ts.append((L + m - x) / d[0])
        elif d[0] < -1e-9:
            ts.append((-m - x) / d[0])
        if d[1] > 1e-9:
            ts.append((W + m - y) / d[1])
        elif d[1] < -1e-9:
            ts.append((-m - y) / d[1])
        return float(min(ts)) if ts else 0.0

    def active(self, t: float) -> bool:
        return self.t_enter_s <= t <= self.t_gone_s

    def tip_gap_mm(self, t: float) -> float:
        """Distance from the cue tip to the cue ball's surface (negative on the follow-through)."""
        feather = 45.0 + 28.0 * np.sin(2.0 * np.pi * self.feather_hz * (t - self.t_address_s))
        ts = self.t_strike_s
        if ts is None:
            return float(feather)
        if t < ts - 0.45:
            return float(feather)
        if t < ts - 0.12:  # slow backswing
            f0 = 45.0 + 28.0 * np.sin(2.0 * np.pi * self.feather_hz * (ts - 0.45 - self.t_address_s))
            return float(f0 + (190.0 - f0) * _ease((t - (ts - 0.45)) / 0.33))
        if t < ts:  # the stroke, accelerating into the ball
            x = (ts - t) / 0.12
            return float(190.0 * x * x)
        return float(-self.follow_mm * _ease((t - ts) / 0.18))

    def offset_mm(self, t: float) -> float:
        """How far the whole player is pulled back along -direction (0 at address)."""
        if t < self.t_address_s:
            return FAR_MM * (1.0 - _ease((t - self.t_enter_s) / max(self.t_address_s - self.t_enter_s, 1e-6)))
        if t > self.t_leave_s:
            return FAR_MM * _ease((t - self.t_leave_s) / max(self.t_gone_s - self.t_leave_s, 1e-6))
        return 0.0

    def parts(self, t: float) -> List[Tuple[str, np.ndarray, np.ndarray, Tuple[int, int, int]]]:
        """Body parts at time t: (kind, (2, 3) end points x, y, height mm, (2,) widths mm, BGR).

        kind is ``capsule`` (a tapered limb with round ends) or ``ellipse`` (end points are the
        centre and a point on the major axis; widths[0] is the minor axis)."""
        if not self.active(t):
            return []
        d = np.asarray(self.direction, dtype=np.float64)
        d = d / np.hypot(*d)
        perp = np.array([-d[1], d[0]]) * self.side
        w = np.asarray(self.cue_ball_mm, dtype=np.float64) - d * self.offset_mm(t)
        r = self.ball_radius_mm
        k = self.reach
        grow = 0.85 + 0.15 * k
        out = []

        def p(v2, hgt):
            return np.array([v2[0], v2[1], hgt])
        bridge = w - d * (r + 230.0)
        if self.with_cue:
            gap = self.tip_gap_mm(t)
            tip = w - d * (r + gap)
            tan = np.tan(np.deg2rad(5.0))
            butt = tip - d * CUE_LENGTH_MM
            joint = tip - d * (CUE_LENGTH_MM * 0.55)
            ferrule = tip - d * 18.0
            h_tip = r + 2.0
            out.append(("capsule", np.array([p(ferrule, h_tip + 18 * tan), p(joint, h_tip + 0.55 * CUE_LENGTH_MM * tan)]), np.array([11.0, 19.0]), (150, 198, 228)))
            out.append(("capsule", np.array([p(joint, h_tip + 0.55 * CUE_LENGTH_MM * tan), p(butt, h_tip + CUE_LENGTH_MM * tan)]), np.array([19.0, 30.0]), (30, 45, 85)))
            out.append(("capsule", np.array([p(tip, h_tip), p(ferrule, h_tip + 18 * tan)]), np.array([10.0, 11.0]), (235, 235, 230)))
            out.append(("capsule", np.array([p(tip + d * 1.0, h_tip), p(tip - d * 3.0, h_tip)]), np.array([10.0, 10.0]), (160, 110, 50)))
            grip = tip - d * 1100.0
            out.append(("ellipse", np.array([p(grip, h_tip + 1100 * tan + 25), p(grip + d * 55, h_tip + 1100 * tan + 25)]), np.array([80.0 * grow, 0.0]), self.skin_bgr))
        # The body stays at the table: at most ~200 mm (more for a bigger reach) inside the
        # rail's outer edge along the line of the stroke; a cue ball too far from the player's
        # rail is played off a rest instead of a hand bridge.
        hd = max(r + 230.0 + 300.0 / k, self._edge_distance_mm() - 200.0 * k)
        use_rest = hd - (r + 230.0) > 700.0
        head = w - d * hd
        chest = head - d * 170.0
        shoulder = chest + perp * 130.0 + d * 40.0
        other_shoulder = chest - perp * 160.0
        hand_h = 40.0
        if not use_rest:
            wrist = bridge - d * 60.0 + perp * 15.0
            elbow = 0.5 * (wrist + shoulder) + perp * 70.0
            out.append(("capsule", np.array([p(wrist, hand_h + 20), p(elbow, 170.0)]), np.array([68.0, 88.0]) * grow, self.sleeve_bgr))
            out.append(("capsule", np.array([p(elbow, 170.0), p(shoulder, 360.0)]), np.array([95.0, 110.0]) * grow, self.sleeve_bgr))
            out.append(("ellipse", np.array([p(bridge + perp * 10.0, hand_h), p(bridge + perp * 10.0 + d * 55.0, hand_h)]), np.array([80.0 * grow, 0.0]), self.skin_bgr))
            for f in (-1.0, -0.35, 0.35, 1.0):
                base = bridge + perp * (10.0 + 30.0 * f) + d * 30.0
                out.append(("capsule", np.array([p(base, hand_h - 10), p(base + d * 35.0 + perp * 12 * f, 12.0)]), np.array([16.0, 13.0]), self.skin_bgr))
        else:
            grip = chest + perp * 200.0 + d * 150.0
            metal = (150, 150, 155)
            out.append(("capsule", np.array([p(bridge + perp * 35.0, 45.0), p(bridge - perp * 35.0, 45.0)]), np.array([14.0, 14.0]), metal))
            out.append(("capsule", np.array([p(bridge, 45.0), p(grip, 300.0)]), np.array([13.0, 16.0]), (40, 40, 45)))
            out.append(("capsule", np.array([p(grip, 300.0), p(shoulder, 360.0)]), np.array([85.0, 105.0]) * grow, self.sleeve_bgr))
            out.append(("ellipse", np.array([p(grip, 300.0), p(grip + d * 50.0, 300.0)]), np.array([75.0 * grow, 0.0]), self.skin_bgr))
        out.append(("capsule", np.array([p(shoulder, 360.0), p(other_shoulder, 360.0)]), np.array([230.0, 230.0]) * grow, self.shirt_bgr))
        out.append(("ellipse", np.array([p(head, 340.0), p(head + d * 110.0, 340.0)]), np.array([160.0 * grow, 0.0]), self.hair_bgr))
        return out


_CAP_N = 6
_CAP_ANG = np.concatenate([np.linspace(np.pi / 2, 3 * np.pi / 2, _CAP_N), np.linspace(-np.pi / 2, np.pi / 2, _CAP_N)])
_ELL_ANG = np.linspace(0.0, 2.0 * np.pi, 20, endpoint=False)


_FIRST_END = np.arange(2 * _CAP_N) < _CAP_N


def _outlines(parts, scales, flatten_shadow: bool = False, centre_xy=(0.0, 0.0)) -> List[np.ndarray]:
    """World outlines (N, 3) (x, y, z down) of every part at every scale, part-major order.

    With flatten_shadow the parts are first dropped onto the baize (their shadows), pushed
    outwards from centre_xy by 12% of their height (lamps above the table)."""
    out = []
    sc = np.asarray(scales, dtype=np.float64)[:, None]
    cap_u = np.stack([np.cos(_CAP_ANG), np.sin(_CAP_ANG)], axis=1)
    ell_u = np.stack([np.cos(_ELL_ANG), np.sin(_ELL_ANG)], axis=1)
    for kind, ends, widths, _ in parts:
        e = ends
        if flatten_shadow:
            e = ends.copy()
            hgt = e[:, 2].copy()
            e[:, 0] += 0.12 * hgt * np.sign(e[:, 0] - centre_xy[0])
            e[:, 1] += 0.12 * hgt * np.sign(e[:, 1] - centre_xy[1])
            e[:, 2] = 0.0
        p0, p1 = e[0], e[1]
        ax = p1[:2] - p0[:2]
        ln = float(np.hypot(ax[0], ax[1]))
        ax = ax / max(ln, 1e-9)
        rot = np.array([[ax[0], ax[1]], [-ax[1], ax[0]]])  # (u, v) -> u * ax + v * perp
        if kind == "ellipse":
            off = (ell_u * np.array([ln, widths[0] / 2.0])) @ rot
            centre = np.broadcast_to(p0, (len(off), 3))
        else:
            half = np.where(_FIRST_END, widths[0], widths[1]) / 2.0
            off = (cap_u * half[:, None]) @ rot
            centre = np.where(_FIRST_END[:, None], p0[None, :], p1[None, :])
        xy = centre[None, :, :2] + sc[:, :, None] * off[None]
        z = np.broadcast_to(-centre[None, :, 2:3], xy.shape[:2] + (1,))
        pts = np.concatenate([xy, z], axis=2)
        out.extend(pts[k] for k in range(len(scales)))
    return out


def _project_all(camera: SimCamera, outlines: List[np.ndarray]) -> List[np.ndarray]:
    """Project many outlines with one camera call."""
    if not outlines:
        return []
    px = camera.project(np.concatenate(outlines, axis=0))
    cuts = np.cumsum([len(o) for o in outlines])[:-1]
    return np.split(px, cuts)


def _fill(img: np.ndarray, poly: np.ndarray, colour, aa: bool = True) -> None:
    pts = np.round(poly * 16.0).astype(np.int32).reshape(-1, 1, 2)
    cv2.fillPoly(img, [pts], colour, cv2.LINE_AA if aa else cv2.LINE_8, 4)


# nested outlines drawn lighter towards the middle: a rounded (cylindrical) look
SHADE_SCALES = (1.0, 0.78, 0.55, 0.3)
SHADE_GAINS = (0.74, 0.86, 0.96, 1.06)


def draw_player(img: np.ndarray, camera: SimCamera, parts, mask: Optional[np.ndarray] = None) -> None:
    """Draw the parts over img (h, w, 3) uint8 in place with a cylindrical shading, their soft
    shadow on the table first; mark covered pixels 255 in mask (h, w) uint8 when given."""
    if not parts:
        return
    h, w = img.shape[:2]
    outlines = _outlines(parts, (1.1,), True, camera.centre_mm[:2]) + _outlines(parts, SHADE_SCALES)
    polys = _project_all(camera, outlines)
    n = len(parts)
    shadow_polys = polys[:n]
    allpts = np.concatenate(shadow_polys, axis=0)
    blur_px = 10.0
    x0 = int(max(0, np.floor(allpts[:, 0].min() - 3 * blur_px)))
    y0 = int(max(0, np.floor(allpts[:, 1].min() - 3 * blur_px)))
    x1 = int(min(w, np.ceil(allpts[:, 0].max() + 3 * blur_px)))
    y1 = int(min(h, np.ceil(allpts[:, 1].max() + 3 * blur_px)))
    if x1 - x0 >= 8 and y1 - y0 >= 8:
        q = 4  # the shadow is soft: draw and blur it at a quarter of the resolution
        sw, sh = (x1 - x0 + q - 1) // q, (y1 - y0 + q - 1) // q
        small = np.zeros((sh, sw), np.uint8)
        for poly in shadow_polys:
            _fill(small, (poly - (x0, y0)) / q, 255, aa=False)
        small = cv2.GaussianBlur(small, (0, 0), blur_px / q)
        big = cv2.resize(small, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
        f = 1.0 - (0.45 / 255.0) * big[:, :, None].astype(np.float32)
        img[y0:y1, x0:x1] = (img[y0:y1, x0:x1] * f + 0.5).astype(np.uint8)
    ns = len(SHADE_SCALES)
    for k, (_, _, _, colour) in enumerate(parts):
        rings = polys[n + ns * k: n + ns * (k + 1)]
        for j, (poly, g) in enumerate(zip(rings, SHADE_GAINS)):
            _fill(img, poly, tuple(int(min(255, c * g)) for c in colour), aa=j == 0)
        if mask is not None:
            _fill(mask, rings[0], 255)
