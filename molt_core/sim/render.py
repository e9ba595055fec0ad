"""The overhead camera's view of a table: static table, shaded motion-blurred balls with lamp
shadows, the player, then the camera's optics and sensor (lens blur, vignetting, uneven
light, 50 Hz flicker on a rolling shutter, noise) and the MJPEG round trip.

``SceneRenderer.render`` takes ball centres in world millimetres at the exposure's sub-sample
times, so the blur is the true path; ``ball_pixels`` gives the exact projected centres (the
truth uses the same function).
"""
import copy
from typing import Optional, Tuple

import cv2
import numpy as np

from molt_core.sim import kernels
from molt_core.sim.arm import draw_player
from molt_core.sim.camera import SimCamera
from molt_core.sim.looks import Look
from molt_core.sim.table_art import TableArt, render_static
from molt_core.sim.tiers import TierParams
from molt_core.table import Modality

LAMP_HEIGHT_MM = 1000.0
ROLLING_READOUT_S = 0.028
SHADOW_SUBSAMPLES = 6
ROOM_LIGHT = 0.15   # the room's light on the bed, as a share of the lamps' mean (with lamps off)
CANOPY_LAMPS = 4    # hoods over a tier's table (lamps switched off one by one)


def choose_camera(modality: Modality, frame_size: Tuple[int, int], tier: TierParams, rng: np.random.Generator) -> SimCamera:
    """A seeded camera: 1-3 degree yaw either way, a few cm off-centre, a fraction of a degree
    of tilt, the principal point a few px off, and the tier's barrel distortion."""
    yaw = float(rng.uniform(1.0, 3.0) * rng.choice([-1.0, 1.0]))
    off = (float(rng.uniform(-60.0, 60.0)), float(rng.uniform(-35.0, 35.0)))
    tilt = (float(rng.uniform(-0.6, 0.6)), float(rng.uniform(-0.6, 0.6)))
    pp = (float(rng.uniform(-4.0, 4.0)), float(rng.uniform(-3.0, 3.0)))
    return SimCamera.for_modality(modality, frame_size, yaw, off, tilt, pp, k1=tier.k1)


def default_baize_rgb(modality: Modality, rng: np.random.Generator) -> Tuple[float, float, float]:
    """The modality's cloth, with blackball tables drawn green or blue by the seed and a small
    seeded variation of shade."""
    base = np.asarray(modality.table.baize_rgb, dtype=np.float64)
    if modality.name == "blackball" and rng.uniform() < 0.5:
        base = np.array([0.06, 0.28, 0.58])
    base = np.clip(base * rng.uniform(0.92, 1.08, 3), 0.0, 1.0)
    return (float(base[0]), float(base[1]), float(base[2]))


class SceneRenderer:
    """Renders frames of one table under one camera and tier (deterministic for the seed)."""

    def __init__(self, modality: Modality, tier: TierParams, frame_size: Tuple[int, int], fps: float,
                 rng: np.random.Generator, camera: Optional[SimCamera] = None, baize_rgb=None, look: Optional[Look] = None):
        """look: a drawn ``looks.Look`` (its cloth, balls, lamps and camera figures replace the
        tier's; ``modality`` should then be ``look.modality(nominal)``), or None for the tier's
        own look (the renders of before looks existed, bit for bit)."""
        self.modality = modality
        self.look = look
        if look is not None:
            tier = look.tier
        self.tier = tier
        self.fps = float(fps)
        self.camera = camera if camera is not None else choose_camera(modality, frame_size, tier, rng)
        if look is not None and baize_rgb is None:
            baize_rgb = look.baize_rgb
        self.baize_rgb = baize_rgb if baize_rgb is not None else default_baize_rgb(modality, rng)
        self.exposure_s = min(tier.exposure_s, 0.9 / self.fps)
        w, h = self.camera.frame_size
        self.frame_size = (w, h)
        scale = 2.0 * modality.camera.px_per_mm(w)
        self.art = TableArt(modality, rng, self.baize_rgb, scale)
        self.static = render_static(self.art, self.camera)
        self.radius_mm = np.array([b.radius_mm for b in modality.balls], dtype=np.float64)
        t = modality.table
        if look is None:
            self.albedo = np.array([[c * 255.0 for c in reversed(modality.colours[b.colour].display_rgb)] for b in modality.balls])
            jit = rng.uniform(-60.0, 60.0, 4)
            self.lamps = np.array([[0.3 * t.length_mm + jit[0], 0.5 * t.width_mm + jit[1], -LAMP_HEIGHT_MM],
                                   [0.7 * t.length_mm + jit[2], 0.5 * t.width_mm + jit[3], -LAMP_HEIGHT_MM]])
            self.gain = self._gain_map(rng)
        else:
            self.albedo = np.array([[c * 255.0 for c in reversed(rgb)] for rgb in look.ball_rgb])
            self.lamps = np.array([[x, y, -hgt] for x, y, hgt in look.lamps_mm], dtype=np.float64)
            self.gain = self._lamp_gain_map(look)
        self.mains_hz = 50.0 + float(rng.uniform(-0.08, 0.08))
        self.flicker_phase = float(rng.uniform(0.0, 2.0 * np.pi))
        pad = 24
        self.noise = self._noise_banks(rng, h + pad, w + pad) if tier.noise_sigma > 0 else np.zeros((2, h + pad, w + pad, 3), np.float32)
        self._pad = pad
        # the camera's white balance and colour rendering (webcams wash colours out a little)
        if look is None:
            self.shadow_strength = 0.42
            wb = 1.0 + rng.uniform(-1.0, 1.0, 3) * tier.white_balance
        else:
            self.shadow_strength = look.shadow_strength
            wb = np.asarray(look.wb_gains, dtype=np.float64)
        self.colour = np.array([wb[0], wb[1], wb[2], tier.saturation], dtype=np.float32)
        self._lamp_maps: dict = {}

    def moved(self, shift: Tuple[float, float, float]) -> "SceneRenderer":
        """This renderer with its camera knocked by shift = (dx mm, dy mm, yaw degrees)
        (``SimCamera.moved``): the same table, balls, lamps, sensor and noise, seen from there."""
        r = copy.copy(self)
        r.camera = self.camera.moved(*shift)
        r.static = render_static(self.art, r.camera)
        if self.look is not None:
            r.gain = r._lamp_gain_map(self.look)
        r._lamp_maps = {}
        return r

    def canopy_mm(self) -> np.ndarray:
        """(k, 3) the lamps over the table (x, y, z down, mm) that can be switched one by one:
        a look's own; the tiers' (whose two ``lamps`` give the balls their highlights and
        shadows) hang CANOPY_LAMPS hoods along the table, 1 m up."""
        if self.look is not None:
            return self.lamps
        t = self.modality.table
        xs = (np.arange(CANOPY_LAMPS) + 0.5) / CANOPY_LAMPS * t.length_mm
        return np.array([[x, 0.5 * t.width_mm, -LAMP_HEIGHT_MM] for x in xs])

    def _lamps_off_map(self, off: Tuple[int, ...]) -> np.ndarray:
        """(h, w) float32 gain of the frame with lamps ``off`` (of ``canopy_mm``, modulo their
        number) switched off: each lamp lights the
        bed as cos^beam(angle off vertical) * cos(incidence) / distance^2 (a bar of bulbs along
        the table), the room adds ROOM_LIGHT of the mean; the frame's light scales by the share
        the lamps still on give."""
        key = off
        if key in self._lamp_maps:
            return self._lamp_maps[key]
        off = tuple(k % len(self.canopy_mm()) for k in off)
        w, h = self.frame_size
        y, x = np.mgrid[0:h, 0:w].astype(np.float64)
        bx, by = self.camera.rays_to_plane(x, y, 0.0)
        beam = 1.0 if self.look is None else float(self.look.beam)
        bar = 600.0 if self.look is None else float(self.look.lamp_length_mm)
        each = []
        for lx, ly, lz in self.canopy_mm():
            e = np.zeros((h, w))
            for dx in np.linspace(-0.5, 0.5, 5) * bar:
                d2 = (bx - lx - dx) ** 2 + (by - ly) ** 2 + lz * lz
                e += (abs(lz) / np.sqrt(d2)) ** (beam + 1.0) * (lz * lz) / d2
            each.append(e)
        total = sum(each)
        room = ROOM_LIGHT * float(total.mean())
        on = sum(e for k, e in enumerate(each) if k not in off) if len(set(off)) < len(each) else 0.0
        g = (self.gain * ((on + room) / (total + room))).astype(np.float32)
        self._lamp_maps[key] = np.ascontiguousarray(g)
        return self._lamp_maps[key]

    @staticmethod
    def _noise_banks(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
        """(2, h, w, 3) float32 unit-variance noise, correlated over ~1.5 px and partly shared
        between channels, as demosaicing leaves sensor noise (so it survives JPEG as real
        camera noise does)."""
        out = np.empty((2, h, w, 3), np.float32)
        for b in range(2):
            lum = rng.standard_normal((h, w)).astype(np.float32)
            chroma = rng.standard_normal((h, w, 3)).astype(np.float32)
            n = 0.75 * lum[:, :, None] + 0.66 * chroma
            n = cv2.GaussianBlur(n, (5, 5), 0.8)
            out[b] = n / n.std()
        return out

    # ----- static light -----
    def _gain_map(self, rng: np.random.Generator) -> np.ndarray:
        w, h = self.frame_size
        y, x = np.mgrid[0:h, 0:w].astype(np.float32)
        cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
        r2 = ((x - cx) ** 2 + (y - cy) ** 2) / (cx ** 2 + cy ** 2)
        g = 1.0 - self.tier.vignetting * r2
        u = self.tier.uneven_light
        if u > 0:
            ang = rng.uniform(0, 2 * np.pi)
            lin = ((x - cx) * np.cos(ang) + (y - cy) * np.sin(ang)) / max(cx, cy)
            bx, by = rng.uniform(0.2, 0.8) * w, rng.uniform(0.2, 0.8) * h
            blob = np.exp(-((x - bx) ** 2 + (y - by) ** 2) / (2 * (0.25 * w) ** 2))
            g = g * (1.0 + u * (0.5 * lin + blob - 0.4))
        return np.ascontiguousarray(g.astype(np.float32))

    def _lamp_gain_map(self, look: Look) -> np.ndarray:
        """(h, w) float32 light over the frame from the look's lamps: each lamp's light on the
        bed falls off as cos^beam(angle off vertical) * cos(incidence) / distance^2, plus the
        room's share; normalised to the look's brightness over the bed, times the tier's
        vignetting."""
        w, h = self.frame_size
        y, x = np.mgrid[0:h, 0:w].astype(np.float64)
        bx, by = self.camera.rays_to_plane(x, y, 0.0)
        e = np.zeros((h, w))
        for lx, ly, hgt in look.lamps_mm:
            # a hood is a bar of bulbs, not a point: five along the table
            for dx in np.linspace(-0.5, 0.5, 5) * look.lamp_length_mm:
                d2 = (bx - lx - dx) ** 2 + (by - ly) ** 2 + hgt * hgt
                cos = hgt / np.sqrt(d2)
                e += cos ** (look.beam + 1.0) * (hgt * hgt) / d2
        t = self.modality.table
        on_bed = (bx >= 0) & (bx <= t.length_mm) & (by >= 0) & (by <= t.width_mm)
        mean = float(e[on_bed].mean()) if on_bed.any() else float(e.mean())
        light = look.room_light + (1.0 - look.room_light) * e / max(mean, 1e-12)
        cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
        r2 = ((x - cx) ** 2 + (y - cy) ** 2) / (cx ** 2 + cy ** 2)
        g = look.brightness * light * (1.0 - self.tier.vignetting * r2)
        return np.ascontiguousarray(g.astype(np.float32))

    def row_gain(self, t_mid_s: float, light_gain: float = 1.0) -> np.ndarray:
        """(h,) float32: 100 Hz lamp flicker averaged over each row's exposure (rolling shutter)."""
        w, h = self.frame_size
        a = self.tier.flicker
        rows = np.full(h, light_gain, dtype=np.float32)
        if a <= 0:
            return rows
        om = 2.0 * np.pi * 2.0 * self.mains_hz
        x = om * self.exposure_s / 2.0
        damp = np.sin(x) / x
        t_row = t_mid_s + (np.arange(h) / h - 0.5) * ROLLING_READOUT_S
        return (rows * (1.0 + a * damp * np.cos(om * t_row + self.flicker_phase))).astype(np.float32)

    # ----- balls -----
    def ball_pixels(self, centres_mm: np.ndarray) -> np.ndarray:
        """(..., 3) ball centres (world mm, z down) -> (..., 2) source px, lens included."""
        return self.camera.project(centres_mm)

    def _shading(self, centres_mid: np.ndarray) -> np.ndarray:
        """(n, 3) centres -> (n, 9) kernel shading rows: mean lamp direction and the two
        lamps' highlight positions on the unit disc (camera frame, z towards the camera).
        Under a look: every lamp in the mean direction, the highlights of the two nearest
        lamps (the second off the disc when there is one lamp), the look's gloss and ambient."""
        r = self.camera.r()
        flip = np.array([1.0, 1.0, -1.0])

        def unit(v):
            return v / np.linalg.norm(v, axis=-1, keepdims=True)
        view = unit(((np.asarray(self.camera.centre_mm)[None] - centres_mid) @ r.T) * flip)
        ls = [unit(((lamp[None] - centres_mid) @ r.T) * flip) for lamp in self.lamps]
        out = np.zeros((len(centres_mid), kernels.N_SHADE))
        # the lamps are broad hoods and the room adds light from above: soft, mostly vertical
        up = np.array([0.0, 0.0, 1.0])
        if self.look is None:
            out[:, 0:3] = unit(ls[0] + ls[1] + 2.5 * up[None])
            out[:, 3:5] = unit(ls[0] + view)[:, :2]
            out[:, 5:7] = unit(ls[1] + view)[:, :2]
            out[:, 7] = 0.55
            out[:, 8] = 0.45
            return out
        k = len(ls)
        out[:, 0:3] = unit(sum(ls) * (2.0 / k) + 2.5 * up[None])
        dist = np.stack([np.linalg.norm(centres_mid - lamp[None], axis=1) for lamp in self.lamps], axis=1)
        order = np.argsort(dist, axis=1)
        halves = np.stack([unit(l_ + view)[:, :2] for l_ in ls], axis=1)   # (n, k, 2)
        rows = np.arange(len(centres_mid))
        out[:, 3:5] = halves[rows, order[:, 0]]
        out[:, 5:7] = halves[rows, order[:, 1]] if k > 1 else 10.0   # off the disc: no second highlight
        out[:, 7] = np.asarray(self.look.gloss, dtype=np.float64)
        out[:, 8] = self.look.ambient
        return out

    def ball_layers(self, centres_mm: np.ndarray, vis: np.ndarray, bright: np.ndarray, shrink: np.ndarray):
        """Kernel inputs from (n, S, 3) world centres and (n, S) visibility, brightness and
        radius factor: (n, S, 5) balls, (n, S, K, 3) shadows, (n, 9) shading."""
        n, S = centres_mm.shape[:2]
        px = self.camera.project(centres_mm)
        rad = np.empty((n, S))
        for i in range(n):
            rad[i] = self.camera.sphere_radius_px(centres_mm[i], self.radius_mm[i])
        balls = np.empty((n, S, 5))
        balls[..., 0:2] = px
        balls[..., 2] = rad * shrink
        balls[..., 3] = vis
        balls[..., 4] = bright
        K = len(self.lamps)
        shadows = np.empty((n, S, K, 3))
        for k, lamp in enumerate(self.lamps):
            hl = -lamp[2]
            hb = np.maximum(-centres_mm[..., 2], 0.0)
            t = hl / np.maximum(hl - hb, 1.0)
            sxy = lamp[None, None, :2] + (centres_mm[..., :2] - lamp[None, None, :2]) * t[..., None]
            sp = self.camera.project_plane(sxy, 0.0)
            shadows[..., k, 0:2] = sp
            shadows[..., k, 2] = rad * t * 0.95
        mid = centres_mm[:, S // 2, :]
        return np.ascontiguousarray(balls), np.ascontiguousarray(shadows), self._shading(mid)

    # ----- frames -----
    def render(self, centres_mm: np.ndarray, vis: np.ndarray, bright: np.ndarray, shrink: np.ndarray,
               t_mid_s: float, player_parts=None, light_gain: float = 1.0, rng: Optional[np.random.Generator] = None,
               mask: Optional[np.ndarray] = None, lamps_off: Tuple[int, ...] = ()) -> np.ndarray:
        """One frame, (h, w, 3) uint8 BGR, exactly as an MJPEG decoder returns it (for tiers with
        compression). centres_mm: (n, S, 3) at S sub-sample times spread over the exposure;
        vis, bright, shrink: (n, S). player_parts: ArmRig.parts(t) or None. mask: (h, w) uint8
        filled with 255 where the player covers the table. lamps_off: indices of ``lamps``
        switched off (their light and the balls' shadows from them gone)."""
        img = self.static.copy()
        balls, shadows, shade = self.ball_layers(centres_mm, vis, bright, shrink)
        S = shadows.shape[1]
        sub = np.unique(np.linspace(0, S - 1, min(S, SHADOW_SUBSAMPLES)).round().astype(int))  # shadows are soft
        # a look's lamps cast the shadows; the tiers' two shadow lamps stand for the whole canopy
        lit = [k for k in range(shadows.shape[2]) if self.look is None or k not in lamps_off]
        kernels.draw_shadows(img, np.ascontiguousarray(shadows[:, sub][:, :, lit]),
                             np.ascontiguousarray((vis * bright)[:, sub], dtype=np.float64),
                             self.shadow_strength)
        kernels.draw_balls(img, balls, shade, self.albedo)
        if player_parts:
            draw_player(img, self.camera, player_parts, mask)
        if self.tier.lens_blur_sigma_px > 0:
            # a look's defocus can be wider than the tiers' 3 x 3 taps hold
            ksize = (3, 3) if self.look is None else (0, 0)
            img = cv2.GaussianBlur(img, ksize, self.tier.lens_blur_sigma_px)
        out = np.empty_like(img)
        p = self._pad
        if rng is not None:
            offs = rng.integers(0, p, 4).astype(np.int64)
        else:
            offs = np.zeros(4, np.int64)
        gain = self._lamps_off_map(tuple(sorted(lamps_off))) if lamps_off else self.gain
        kernels.sensor(img, gain, self.row_gain(t_mid_s, light_gain), self.noise, offs, float(self.tier.noise_sigma),
                       self.colour, out)
        if self.tier.jpeg_quality > 0:
            ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(self.tier.jpeg_quality)])
            if not ok:
                raise RuntimeError("render: JPEG encoding failed")
            out = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        return out
