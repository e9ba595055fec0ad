"""Randomised looks (domain randomisation): what a table, its balls, its lamps and its camera
look like, drawn per seed from the ranges real club tables show.

A tier says how hard the camera and the player make the job (noise, compression, flicker,
arm); a look says what this table looks like under it:

- the cloth: one of ``CLOTHS`` (tournament green, olive, blue, red, grey, purple), its hue,
  saturation and value drawn within that cloth's range, times a brightness;
- the balls: each colour's albedo drawn once per set within its real spread (makers and
  wear differ by a few degrees of hue and a tenth of brightness), a small wear difference per
  ball, the set's gloss (new and polished to worn) and each ball's around it;
- 1-4 lamps at random heights (750-1300 mm over the bed) and offsets, which set the shading,
  the highlights, the shadows and the pools of light on the cloth;
- the camera around the tier's figures: exposure time, gain noise, white balance (a colour
  temperature cast and a tint), saturation, JPEG quality, a little defocus, flicker;
- the ball diameter: the game's nominal (the Modality, e.g. the config's) times the set's
  factor within makers' spread (+/-1.5 %), and on blackball tables sometimes the pub set's
  smaller cue ball (1 7/8 in against 2 in object balls).

``draw_look(modality, tier, seed, name)`` is deterministic for its arguments; ``name``
``"tier"`` (or None) is no look at all: the renderer draws the tier's own look, bit for bit as
before looks existed. ``"random"`` draws everything; a cloth name draws everything but the
cloth's family (so ``"blue"`` seed 3 is ``"random"`` seed 3 on a blue cloth).
"""
import colorsys
from dataclasses import asdict, dataclass, replace
from typing import Dict, Optional, Tuple

import numpy as np

from molt_core.sim.tiers import TierParams
from molt_core.table import Modality

# (hue degrees lo, hi), (saturation lo, hi), (value lo, hi) of each cloth as a camera sees it lit
CLOTH_HSV: Dict[str, Tuple[Tuple[float, float], Tuple[float, float], Tuple[float, float]]] = {
    "green": ((125.0, 162.0), (0.72, 0.95), (0.32, 0.50)),    # tournament / English green
    "olive": ((65.0, 95.0), (0.50, 0.80), (0.30, 0.50)),
    "blue": ((198.0, 222.0), (0.72, 0.95), (0.40, 0.62)),     # tournament / electric blue
    "red": ((-12.0, 6.0), (0.70, 0.92), (0.30, 0.55)),        # burgundy to red
    "grey": ((190.0, 230.0), (0.03, 0.15), (0.26, 0.46)),     # steel to charcoal
    "purple": ((265.0, 300.0), (0.45, 0.75), (0.25, 0.45)),
}
CLOTHS: Tuple[str, ...] = tuple(CLOTH_HSV)
LOOKS: Tuple[str, ...] = ("tier", "random") + CLOTHS
# Per set: hue shift (deg), saturation and value factors of each ball colour.
BALL_HUE_DEG = 6.0
BALL_SAT = (0.85, 1.08)
BALL_VAL = (0.82, 1.05)
BALL_WEAR = 0.02            # per-ball value difference within a set
GLOSS = (0.28, 0.85)        # highlight strength of the set (the tier's renderer uses 0.55)
AMBIENT = (0.35, 0.60)      # share of the balls' light from the room (0.45)
LAMP_HEIGHT_MM = (750.0, 1300.0)
DIAMETER_SET = 0.015        # a set's diameter factor within 1 -/+ this
SMALL_CUE_P = 0.3           # blackball: chance of the pub set's small cue ball
SMALL_CUE_FACTOR = 1.875 / 2.0
CLOTH_OFFSET = {"carom": 0, "blackball": 2, "snooker": 4}
LOOK_STREAM = 14            # the seed's stream (the world uses 11, the renderer 12, frames 13)


@dataclass(frozen=True)
class Look:
    """One drawn look. Per-ball tuples follow ``Modality.balls``' order.

    baize_rgb: sRGB 0-1 cloth. ball_rgb: per ball sRGB 0-1 albedo. gloss: per ball highlight
    strength. ambient: share of the balls' light from the room. lamps_mm: (x, y, height above
    the bed) per lamp, table mm; lamp_length_mm: each hood's bar of bulbs along the table. room_light: share of the cloth's light not from the lamps
    (the rest falls off with the lamps' distance). beam: the lamps' hood exponent (cos^beam).
    brightness: mean gain over the bed. shadow_strength: core darkness of one lamp's shadow.
    wb_gains: B, G, R white-balance gains. radius_scale: per ball factor on the nominal radius.
    tier: the tier with the look's exposure, noise, JPEG quality, defocus, flicker and
    saturation.
    """

    name: str
    cloth: str
    baize_rgb: Tuple[float, float, float]
    ball_rgb: Tuple[Tuple[float, float, float], ...]
    gloss: Tuple[float, ...]
    ambient: float
    lamps_mm: Tuple[Tuple[float, float, float], ...]
    room_light: float
    beam: float
    lamp_length_mm: float
    brightness: float
    shadow_strength: float
    wb_gains: Tuple[float, float, float]
    radius_scale: Tuple[float, ...]
    tier: TierParams

    def modality(self, nominal: Modality) -> Modality:
        """The game as this set is: the nominal balls resized by ``radius_scale``."""
        balls = tuple(replace(b, radius_mm=float(b.radius_mm * s)) for b, s in zip(nominal.balls, self.radius_scale))
        return nominal.with_changes(balls=balls)

    def summary(self) -> dict:
        """JSON-ready description (the truth's ``sim.look``), numbers rounded."""
        d = asdict(self)
        d["tier"] = {k: d["tier"][k] for k in ("exposure_s", "noise_sigma", "jpeg_quality", "lens_blur_sigma_px",
                                               "flicker", "saturation")}

        def rnd(v):
            if isinstance(v, float):
                return round(v, 5)
            if isinstance(v, (list, tuple)):
                return [rnd(x) for x in v]
            if isinstance(v, dict):
                return {k: rnd(x) for k, x in v.items()}
            return v
        return rnd(d)


def _hsv_rgb(h_deg: float, s: float, v: float) -> Tuple[float, float, float]:
    r, g, b = colorsys.hsv_to_rgb((h_deg % 360.0) / 360.0, float(np.clip(s, 0.0, 1.0)), float(np.clip(v, 0.0, 1.0)))
    return (float(r), float(g), float(b))


def _rgb_hsv(rgb) -> Tuple[float, float, float]:
    h, s, v = colorsys.rgb_to_hsv(*[float(c) for c in rgb])
    return h * 360.0, s, v


def draw_cloth(rng: np.random.Generator, family: str) -> Tuple[float, float, float]:
    """sRGB 0-1 of a cloth of ``family`` (one of CLOTHS), brightness included."""
    (h0, h1), (s0, s1), (v0, v1) = CLOTH_HSV[family]
    h, s, v = rng.uniform(h0, h1), rng.uniform(s0, s1), rng.uniform(v0, v1)
    return _hsv_rgb(h, s, v * rng.uniform(0.85, 1.15))


def _ball_colours(modality: Modality, rng: np.random.Generator) -> Tuple[Tuple[float, float, float], ...]:
    per_colour = {}
    for name in modality.colour_names():
        h, s, v = _rgb_hsv(modality.colours[name].display_rgb)
        if s < 0.15:  # white and black: a warm or cool tint and their brightness
            v2 = v * rng.uniform(0.88, 1.02) if v > 0.5 else rng.uniform(0.025, 0.09)
            per_colour[name] = _hsv_rgb(rng.uniform(30.0, 60.0), s + rng.uniform(0.0, 0.07), v2)
        else:
            per_colour[name] = _hsv_rgb(h + rng.uniform(-BALL_HUE_DEG, BALL_HUE_DEG), s * rng.uniform(*BALL_SAT),
                                        v * rng.uniform(*BALL_VAL))
    out = []
    for b in modality.balls:
        wear = 1.0 + rng.uniform(-BALL_WEAR, BALL_WEAR)
        out.append(tuple(float(np.clip(c * wear, 0.0, 1.0)) for c in per_colour[b.colour]))
    return tuple(out)


def _lamps(modality: Modality, rng: np.random.Generator) -> Tuple[Tuple[float, float, float], ...]:
    t = modality.table
    k = int(rng.integers(1, 5))
    row_x = rng.uniform(-120.0, 120.0)
    row_y = rng.uniform(-150.0, 150.0)
    out = []
    for j in range(k):
        x = t.length_mm * (j + 0.5) / k + row_x + rng.uniform(-40.0, 40.0)
        if k == 1:
            x += rng.uniform(-200.0, 200.0)
        y = t.width_mm / 2.0 + row_y + rng.uniform(-40.0, 40.0)
        out.append((float(x), float(y), float(rng.uniform(*LAMP_HEIGHT_MM))))
    return tuple(out)


def _camera(tier: TierParams, rng: np.random.Generator) -> Tuple[TierParams, Tuple[float, float, float]]:
    """The tier's camera with the look's figures, and the B, G, R white-balance gains."""
    exposure = tier.exposure_s * float(np.exp(rng.uniform(np.log(0.5), np.log(1.6))))
    noise = tier.noise_sigma * rng.uniform(0.6, 1.7)
    q = tier.jpeg_quality
    jpeg = int(np.clip(round(rng.uniform(q - 25, q + 17)), 30, 95)) if q > 0 else 0
    blur = tier.lens_blur_sigma_px * rng.uniform(0.7, 1.8)
    flicker = tier.flicker * rng.uniform(0.0, 1.3)
    sat = float(min(1.0, tier.saturation * rng.uniform(0.9, 1.08)))
    cast = rng.uniform(-1.0, 1.0) * 0.1 * float(np.sqrt(tier.white_balance / 0.04))
    tint = rng.uniform(-1.0, 1.0) * 0.5 * tier.white_balance
    wb = (float(1.0 - cast), float(1.0 + tint), float(1.0 + cast))   # B, G, R: warm lamps push R up, B down
    cam = replace(tier, exposure_s=float(exposure), noise_sigma=float(noise), jpeg_quality=jpeg,
                  lens_blur_sigma_px=float(blur), flicker=float(flicker), saturation=sat)
    return cam, wb


def _radius_scale(modality: Modality, rng: np.random.Generator) -> Tuple[float, ...]:
    f = 1.0 + rng.uniform(-DIAMETER_SET, DIAMETER_SET)
    small_cue = modality.name == "blackball" and rng.uniform() < SMALL_CUE_P
    return tuple(float(f * (SMALL_CUE_FACTOR if small_cue and b.id == "white" else 1.0)) for b in modality.balls)


def check_look(name: Optional[str]) -> str:
    """The look's name ("tier" for None); ValueError naming the allowed ones."""
    if name is None:
        return "tier"
    if name not in LOOKS:
        raise ValueError(f"unknown look {name!r}; allowed: {', '.join(LOOKS)}")
    return name


def draw_look(modality: Modality, tier: TierParams, seed: int, name: Optional[str] = "random") -> Optional[Look]:
    """The look ``name`` (see LOOKS) of ``seed`` for ``modality`` under ``tier``; None for
    ``"tier"`` / None (the tier's own look). Deterministic for the arguments."""
    name = check_look(name)
    if name == "tier":
        return None
    rng = np.random.default_rng([int(seed), LOOK_STREAM])
    # the family goes round CLOTHS with the seed (any six seeds in a row see every cloth; the
    # games start at different cloths so that a few seeds of each cover them all)
    family = CLOTHS[(int(seed) + CLOTH_OFFSET.get(modality.name, 0)) % len(CLOTHS)] if name == "random" else name
    baize = draw_cloth(rng, family)
    balls = _ball_colours(modality, rng)
    polish = rng.uniform(*GLOSS)
    gloss = tuple(float(polish * rng.uniform(0.85, 1.15)) for _ in modality.balls)
    ambient = float(rng.uniform(*AMBIENT))
    lamps = _lamps(modality, rng)
    room = float(rng.uniform(0.35, 0.6))
    beam = float(rng.uniform(0.3, 1.5))
    bar = float(rng.uniform(0.15, 0.45) * modality.table.length_mm / len(lamps))
    brightness = float(rng.uniform(0.85, 1.12))
    shadow = float(min(0.7, 0.84 / len(lamps)) * rng.uniform(0.8, 1.15))
    cam, wb = _camera(tier, rng)
    scale = _radius_scale(modality, rng)
    return Look(name, family, baize, balls, gloss, ambient, lamps, room, beam, bar, brightness, shadow, wb, scale, cam)
