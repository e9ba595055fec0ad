"""The static table as the camera sees it: baize with texture and nap, markings, pocket holes,
cushions, wooden rails with sights, the floor around, rendered once per clip.

Two height layers are ray-cast exactly: the baize plane (z = 0), where the strip just outside
the baize edge shows the shadowed, undercut cushion face, and the cushion/rail top
(cushion_height_mm above the baize), transparent over the baize and the pocket mouths.
"""
from typing import Tuple

import cv2
import numpy as np

from molt_core.sim.camera import SimCamera
from molt_core.sim.scenario import snooker_spots
from molt_core.table import Modality


def _bgr(rgb) -> np.ndarray:
    return np.array([rgb[2], rgb[1], rgb[0]], dtype=np.float32) * 255.0


def _smooth_noise(rng: np.random.Generator, shape, sigma_xy: Tuple[float, float]) -> np.ndarray:
    """Unit-variance Gaussian noise blurred with (sigma_x, sigma_y) px, float32 (h, w).

    Wide blurs are done on a coarser grid and resized up (same look, a fraction of the cost)."""
    h, w = shape
    sx, sy = float(sigma_xy[0]), float(sigma_xy[1])
    fx, fy = max(1.0, sx / 2.0), max(1.0, sy / 2.0)
    sw, sh = max(2, int(np.ceil(w / fx))), max(2, int(np.ceil(h / fy)))
    n = rng.standard_normal((sh, sw)).astype(np.float32)
    bx, by = sx / fx, sy / fy
    n = cv2.GaussianBlur(n, (int(2 * round(3 * bx) + 1), int(2 * round(3 * by) + 1)), sigmaX=bx, sigmaY=by)
    if (sw, sh) != (w, h):
        n = cv2.resize(n, (w, h), interpolation=cv2.INTER_CUBIC)
    sd = float(n.std())
    return n / sd if sd > 0 else n


class TableArt:
    """Textures in table millimetres at ``scale`` px/mm, with ``margin_mm`` around the baize."""

    def __init__(self, modality: Modality, rng: np.random.Generator, baize_rgb, scale_px_per_mm: float):
        t = modality.table
        self.modality = modality
        self.scale = float(scale_px_per_mm)
        self.margin = t.cushion_width_mm + t.rail_width_mm + 160.0
        L, W, M, s = t.length_mm, t.width_mm, self.margin, self.scale
        tw, th = int(np.ceil((L + 2 * M) * s)), int(np.ceil((W + 2 * M) * s))
        xs = (np.arange(tw, dtype=np.float32) + 0.5) / s - M
        ys = (np.arange(th, dtype=np.float32) + 0.5) / s - M
        X, Y = np.meshgrid(xs, ys)
        inside = (X >= 0) & (X <= L) & (Y >= 0) & (Y <= W)
        f32 = np.float32
        # --- baize layer ---
        base = _bgr(baize_rgb)
        fine = _smooth_noise(rng, (th, tw), (0.6, 0.6))
        nap = _smooth_noise(rng, (th, tw), (60.0 * s, 0.8))
        broad = _smooth_noise(rng, (th, tw), (120.0 * s, 120.0 * s))
        shade = f32(1.0) + f32(0.035) * fine + f32(0.025) * nap + f32(0.03) * broad + f32(0.02 / max(L, 1.0)) * X - f32(0.01)
        baize = base[None, None, :] * shade[:, :, None]
        self._draw_marks(baize, base, X, Y, inside, rng)
        baize = np.where(inside[:, :, None], baize, base * f32(0.32))  # the shadowed cushion face
        self._draw_markings(baize, base, s, M)
        cut = np.zeros((th, tw), dtype=bool)
        pocket_dark = np.array([14.0, 14.0, 16.0], np.float32)
        for p in t.pockets():
            # the mouth (cushions cut away, jaws) about the pocket's point on the lines, the
            # hole about its centre (set back beyond the line, or onto the cloth, or not)
            rc = 1.35 * p.radius_mm if p.kind == "corner" else p.radius_mm
            lx, ly = p.line_mm
            off = float(np.hypot(p.centre_mm[0] - lx, p.centre_mm[1] - ly))
            sl = self._window((lx, ly), max(rc * 1.2 + 12.0, off + p.radius_mm + 2.0))
            d = np.hypot(X[sl] - lx, Y[sl] - ly)
            dh = d if off == 0.0 else np.hypot(X[sl] - p.centre_mm[0], Y[sl] - p.centre_mm[1])
            cut[sl] |= d < rc
            depth = np.clip(dh / p.radius_mm, 0.0, 1.0)
            m = ((d < rc) & ~inside[sl]) | (dh < p.radius_mm)
            baize[sl] = np.where(m[..., None], pocket_dark * (0.6 + 0.6 * depth[..., None]), baize[sl])
        self.baize = np.clip(baize, 0, 255).astype(np.uint8)
        # --- cushion and rail top layer (with alpha) ---
        cw, rw = t.cushion_width_mm, t.rail_width_mm
        out_dist = np.maximum(np.maximum(-X, X - f32(L)), np.maximum(-Y, Y - f32(W)))  # distance outside the baize box
        cushion = (out_dist > 0) & (out_dist <= cw)
        rail = (out_dist > cw) & (out_dist <= cw + rw)
        floor = np.array([22.0, 24.0, 28.0], np.float32) * (f32(1.0) + f32(0.1) * broad[:, :, None])
        nose = np.clip(f32(1.0) - out_dist / f32(12.0), 0.0, 1.0)  # the lit, rounded cushion nose
        cush = (base * f32(0.82))[None, None, :] * (f32(1.0) + f32(0.25) * nose + f32(0.02) * fine)[:, :, None]
        wood = _bgr(t.rail_rgb)
        long_rail = np.abs(X - f32(L / 2)) / f32(L) < np.abs(Y - f32(W / 2)) / f32(W)
        grain = np.where(long_rail, _smooth_noise(rng, (th, tw), (40.0 * s, 2.0)), _smooth_noise(rng, (th, tw), (2.0, 40.0 * s)))
        rail_pos = (out_dist - f32(cw)) / f32(rw)
        sheen = f32(0.85) + f32(0.35) * np.exp(-((rail_pos - f32(0.35)) / f32(0.25)) ** 2)
        rail_col = wood[None, None, :] * (sheen + f32(0.08) * grain)[:, :, None]
        top = np.where(cushion[:, :, None], cush, np.where(rail[:, :, None], rail_col, floor))
        self._draw_sights(top, X, Y, rail, L, W, cw + rw / 2.0)
        liner_dark = np.array([18.0, 18.0, 20.0], np.float32)
        for p in t.pockets():
            rc = 1.35 * p.radius_mm if p.kind == "corner" else p.radius_mm
            sl = self._window(p.line_mm, rc * 1.2 + 12.0)
            d = np.hypot(X[sl] - p.line_mm[0], Y[sl] - p.line_mm[1])
            liner = (d < rc * 1.2 + 10.0) & (out_dist[sl] > 0)
            shade_l = liner_dark * (1.0 + 0.5 * np.clip(1 - d / (rc * 1.3 + 12), 0, 1)[..., None])
            top[sl] = np.where(liner[..., None], shade_l, top[sl])
        alpha = np.where(inside | cut, f32(0.0), f32(1.0))
        self.top = np.clip(top, 0, 255).astype(np.uint8)
        self.top_alpha = alpha

    def _window(self, centre_mm, radius_mm: float):
        """Texture slices covering a disc (so per-pocket work stays local)."""
        s, M = self.scale, self.margin
        x0 = max(int((centre_mm[0] - radius_mm + M) * s), 0)
        x1 = int((centre_mm[0] + radius_mm + M) * s) + 2
        y0 = max(int((centre_mm[1] - radius_mm + M) * s), 0)
        y1 = int((centre_mm[1] + radius_mm + M) * s) + 2
        return (slice(y0, y1), slice(x0, x1))

    def _draw_marks(self, baize, base, X, Y, inside, rng: np.random.Generator) -> None:
        """A few faint chalk smudges and worn patches: blobs a ball detector must not take for balls."""
        t = self.modality.table
        for _ in range(int(rng.integers(3, 9))):
            cx, cy = rng.uniform(80, t.length_mm - 80), rng.uniform(80, t.width_mm - 80)
            r = rng.uniform(6.0, 22.0)
            s = self.scale
            M = self.margin
            x0, x1 = int((cx - 2 * r + M) * s), int((cx + 2 * r + M) * s) + 1
            y0, y1 = int((cy - 2 * r + M) * s), int((cy + 2 * r + M) * s) + 1
            sl = (slice(max(y0, 0), y1), slice(max(x0, 0), x1))
            d = np.hypot(X[sl] - cx, (Y[sl] - cy) * rng.uniform(0.6, 1.6)) / r
            a = np.clip(1.0 - d, 0.0, 1.0)[..., None] * rng.uniform(0.08, 0.25)
            tint = np.array([200.0, 150.0, 90.0], np.float32) if rng.uniform() < 0.6 else base * 1.25
            baize[sl] = baize[sl] * (1 - a) + tint * a

    def _draw_markings(self, baize: np.ndarray, base: np.ndarray, s: float, M: float) -> None:
        t = self.modality.table
        L, W = t.length_mm, t.width_mm
        line = tuple(float(v) for v in base * 0.55)
        spot = tuple(float(v) for v in np.minimum(base * 1.9 + 40, 255))

        def px(x, y):
            return (int(round((x + M) * s * 16)), int(round((y + M) * s * 16)))
        if self.modality.name == "snooker":
            sp = snooker_spots(L, W)
            bx, rd = sp["baulk_x"], sp["d_radius"]
            cv2.line(baize, px(bx, 0), px(bx, W), line, max(1, int(round(2.0 * s))), cv2.LINE_AA, 4)
            cv2.ellipse(baize, px(bx, W / 2), (int(rd * s * 16), int(rd * s * 16)), 0, 90, 270, line,
                        max(1, int(round(2.0 * s))), cv2.LINE_AA, 4)
            for name in ("yellow", "green", "brown", "blue", "pink", "black"):
                cv2.circle(baize, px(*sp[name]), int(2.5 * s * 16), spot, -1, cv2.LINE_AA, 4)
        elif self.modality.name == "blackball":
            cv2.line(baize, px(0.2 * L, 0), px(0.2 * L, W), line, max(1, int(round(2.0 * s))), cv2.LINE_AA, 4)
            cv2.circle(baize, px(0.75 * L, W / 2), int(2.5 * s * 16), spot, -1, cv2.LINE_AA, 4)
        else:
            for x in (0.25 * L, 0.5 * L, 0.75 * L):
                cv2.circle(baize, px(x, W / 2), int(2.5 * s * 16), spot, -1, cv2.LINE_AA, 4)

    def _draw_sights(self, top, X, Y, rail, L, W, off) -> None:
        pearl = np.array([225.0, 230.0, 235.0], np.float32)
        pts = [(L * k / 8.0, -off) for k in range(1, 8) if k != 4] + [(L * k / 8.0, W + off) for k in range(1, 8) if k != 4]
        pts += [(-off, W * k / 4.0) for k in range(1, 4)] + [(L + off, W * k / 4.0) for k in range(1, 4)]
        s, M = self.scale, self.margin
        rr = int(np.ceil(6.0 * s)) + 1
        for (x, y) in pts:
            cx, cy = int(round((x + M) * s)), int(round((y + M) * s))
            sl = (slice(max(cy - rr, 0), cy + rr + 1), slice(max(cx - rr, 0), cx + rr + 1))
            m = rail[sl] & (np.hypot(X[sl] - x, Y[sl] - y) < 5.0)
            top[sl][m] = pearl

    def tex_coords(self, x_mm: np.ndarray, y_mm: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """Table mm -> texture pixel coordinates (float32, for cv2.remap)."""
        s, M = self.scale, self.margin
        return ((x_mm + M) * s - 0.5).astype(np.float32), ((y_mm + M) * s - 0.5).astype(np.float32)


def render_static(art: TableArt, camera: SimCamera, supersample: int = 2) -> np.ndarray:
    """(h, w, 3) uint8: the empty table through the camera (both layers, lens included),
    rendered at ``supersample`` times the resolution and area-averaged down."""
    w, h = camera.frame_size
    ss = int(supersample)
    u = (np.arange(w * ss, dtype=np.float64) + 0.5) / ss - 0.5
    v = (np.arange(h * ss, dtype=np.float64) + 0.5) / ss - 0.5
    U, V = np.meshgrid(u, v)
    t = art.modality.table
    xb, yb = camera.rays_to_plane(U, V, 0.0)
    xt, yt = camera.rays_to_plane(U, V, -t.cushion_height_mm)
    mxb, myb = art.tex_coords(xb, yb)
    mxt, myt = art.tex_coords(xt, yt)
    base = cv2.remap(art.baize, mxb, myb, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float32)
    top = cv2.remap(art.top, mxt, myt, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).astype(np.float32)
    a = cv2.remap(art.top_alpha, mxt, myt, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=1.0)
    img = base * (1.0 - a[:, :, None]) + top * a[:, :, None]
    if ss > 1:
        img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8)
