"""The ``[game]`` section: which game, on which table, with which balls; and the Modality it builds.

Shortcuts beside the long form (a ball per ``[[game.balls]]`` entry with its id and size):

- ``[game] ball_diameter_mm = 52.3``: every ball of the set at that size;
- ``[[game.balls]] colour = "red", count = 15``: ``red_1`` .. ``red_15`` (one ball: its id is
  its colour unless ``id`` is given; with ``count`` the id, or the colour, is the prefix);
- ``[game.table] preset = "snooker_regulation"``: a named table (``molt_core.table_presets``),
  its size, pockets and ball size, each still overridable by the keys beside it.

Precedence, most specific first: a ball's ``diameter_mm``, ``[game] ball_diameter_mm``, the table
preset's ball size, the modality's. ``game_for_modality`` is what a switch of game (panel, admin
API, ``--modality``) gives: the configured game itself when switching back to it, custom set and
all; another game's preset balls otherwise, on the same table and camera.
"""
import difflib
import re
from typing import Dict, Iterable, List, Optional, Tuple

from pydantic import BaseModel, ConfigDict, Field

from molt_core.table import (
    DISPLAY_RGB,
    MODALITIES,
    BallSpec,
    CameraSpec,
    ColourSpec,
    HsvRange,
    Modality,
    TableSpec,
    modality_preset,
)
from molt_core.table_presets import TABLE_PRESETS

BALL_ID_RE = r"^[a-z][a-z0-9_]*$"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def did_you_mean(word: str, names: Iterable[str]) -> str:
    """" (did you mean 'x'?)" for the closest of ``names`` to ``word``, or '' when none is close."""
    close = difflib.get_close_matches(str(word), list(names), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


class HsvRangeConfig(_Model):
    h: Tuple[int, int] = (0, 179)
    s: Tuple[int, int] = (0, 255)
    v: Tuple[int, int] = (0, 255)


class BallConfig(_Model):
    # Default: the colour (one ball), or the prefix of colour_1 .. colour_N (count N).
    id: Optional[str] = Field(default=None, min_length=1, max_length=32, pattern=BALL_ID_RE)
    colour: str = Field(min_length=1, max_length=32)
    # Default: [game] ball_diameter_mm, else the table preset's, else the modality's.
    diameter_mm: Optional[float] = Field(default=None, gt=10.0, le=120.0)
    count: int = Field(default=1, ge=1, le=64)


class TableConfig(_Model):
    # A named table (molt_core.table_presets); the keys below override it.
    preset: Optional[str] = None
    length_mm: Optional[float] = Field(default=None, ge=100.0, le=5000.0)
    width_mm: Optional[float] = Field(default=None, ge=100.0, le=5000.0)
    corner_pocket_diameter_mm: Optional[float] = Field(default=None, ge=0.0, le=400.0)
    side_pocket_diameter_mm: Optional[float] = Field(default=None, ge=0.0, le=400.0)
    # Pocket centre beyond the cushion line(s), outwards (negative: onto the cloth); also bounded
    # by the pocket's size in build_modality (|corner| <= radius / sqrt 2, |side| < radius).
    corner_pocket_setback_mm: Optional[float] = Field(default=None, ge=-200.0, le=200.0)
    side_pocket_setback_mm: Optional[float] = Field(default=None, ge=-200.0, le=200.0)


class CameraConfig(_Model):
    height_mm: Optional[float] = Field(default=None, ge=300.0, le=10000.0)
    focal_px: Optional[float] = Field(default=None, ge=50.0, le=20000.0)
    reference_width_px: Optional[int] = Field(default=None, ge=16, le=8192)


class GameConfig(_Model):
    modality: str = "snooker"
    # Every ball's size (a ball's own diameter_mm wins); default: the table preset's, else the game's.
    ball_diameter_mm: Optional[float] = Field(default=None, gt=10.0, le=120.0)
    table: TableConfig = TableConfig()
    camera: CameraConfig = CameraConfig()
    # A custom ball set replaces the preset's; colours must be preset names or defined below.
    balls: Optional[List[BallConfig]] = None
    # Colour ranges by colour name, replacing the preset's ranges for that colour.
    colours: Dict[str, List[HsvRangeConfig]] = {}
    display_rgb: Dict[str, Tuple[float, float, float]] = {}
    # Default: the modality's (at most the number of balls in a custom set).
    min_balls: Optional[int] = Field(default=None, ge=1, le=64)


def game_for_modality(game: GameConfig, name: str) -> GameConfig:
    """The game section a switch to modality ``name`` plays: the configured one, custom balls and
    ball size kept, when ``name`` is its modality; else ``name``'s preset balls and min_balls on the
    same table, camera and colour ranges. ValueError (with a suggestion) for an unknown name."""
    _check_modality(name, "modality")
    if name == game.modality:
        return game
    return game.model_copy(update={"modality": name, "balls": None, "ball_diameter_mm": None, "min_balls": None})


def _check_modality(name: str, key: str) -> None:
    if name not in MODALITIES:
        raise ValueError(f"{key}: unknown game {name!r}{did_you_mean(name, MODALITIES)}; allowed: "
                         f"{', '.join(MODALITIES)} (a custom ball set goes in [[game.balls]] of one of them)")


def _expand_balls(game: GameConfig, default_radius_mm: float) -> Tuple[BallSpec, ...]:
    out: List[BallSpec] = []
    for i, b in enumerate(game.balls or ()):
        diameter = b.diameter_mm if b.diameter_mm is not None else None
        radius = diameter / 2.0 if diameter is not None else default_radius_mm
        stem = b.id if b.id is not None else b.colour
        ids = [stem] if b.count == 1 else [f"{stem}_{k + 1}" for k in range(b.count)]
        for ball_id in ids:
            if not re.match(BALL_ID_RE, ball_id) or len(ball_id) > 32:
                raise ValueError(f"game.balls[{i}]: ball id {ball_id!r} (from colour {b.colour!r}) must be lower "
                                 f"case letters, digits and _ (at most 32), starting with a letter: give id")
            out.append(BallSpec(ball_id, b.colour, radius))
    seen: Dict[str, int] = {}
    for b in out:
        seen[b.id] = seen.get(b.id, 0) + 1
    dup = sorted(k for k, n in seen.items() if n > 1)
    if dup:
        raise ValueError(f"game.balls: ball ids must be unique; repeated: {', '.join(dup)}")
    return tuple(out)


def _table(game: GameConfig, base: TableSpec) -> Tuple[TableSpec, Optional[float]]:
    """The TableSpec and the preset's ball diameter (None: the modality's)."""
    t = game.table
    preset = None
    if t.preset is not None:
        preset = TABLE_PRESETS.get(t.preset)
        if preset is None:
            raise ValueError(f"game.table.preset: unknown table {t.preset!r}{did_you_mean(t.preset, TABLE_PRESETS)}; "
                             f"allowed: {', '.join(TABLE_PRESETS)}")

    def pick(value: Optional[float], preset_value: Optional[float], base_value: float) -> float:
        if value is not None:
            return value
        return preset_value if preset_value is not None else base_value

    p_len = preset.length_mm if preset else None
    p_wid = preset.width_mm if preset else None
    p_rc = preset.corner_pocket_diameter_mm / 2.0 if preset and preset.corner_pocket_diameter_mm is not None else None
    p_rs = preset.side_pocket_diameter_mm / 2.0 if preset and preset.side_pocket_diameter_mm is not None else None
    rc = pick(t.corner_pocket_diameter_mm / 2.0 if t.corner_pocket_diameter_mm is not None else None, p_rc,
              base.corner_pocket_radius_mm)
    rs = pick(t.side_pocket_diameter_mm / 2.0 if t.side_pocket_diameter_mm is not None else None, p_rs,
              base.side_pocket_radius_mm)
    sc = t.corner_pocket_setback_mm if t.corner_pocket_setback_mm is not None else base.corner_pocket_setback_mm
    ss = t.side_pocket_setback_mm if t.side_pocket_setback_mm is not None else base.side_pocket_setback_mm
    for kind, sb, r, limit in (("corner", sc, rc, 0.5 ** 0.5), ("side", ss, rs, 1.0)):
        if sb != 0.0 and not (abs(sb) <= limit * r if kind == "corner" else abs(sb) < r):
            rule = "at most half the diameter / sqrt(2)" if kind == "corner" else "less than half the diameter"
            raise ValueError(f"game.table.{kind}_pocket_setback_mm={sb}: its size must be {rule} "
                             f"({kind}_pocket_diameter_mm={2.0 * r:g}: within +/-{limit * r:.4g} mm)")
    length = pick(t.length_mm, p_len, base.length_mm)
    width = pick(t.width_mm, p_wid, base.width_mm)
    if width > length:
        raise ValueError(f"game.table: width_mm={width:g} is more than length_mm={length:g} (the long side is the length)")
    table = TableSpec(length_mm=length, width_mm=width, corner_pocket_radius_mm=rc, side_pocket_radius_mm=rs,
                      corner_pocket_setback_mm=sc, side_pocket_setback_mm=ss, baize_rgb=base.baize_rgb)
    return table, (preset.ball_diameter_mm if preset else None)


def build_modality(game: GameConfig) -> Modality:
    """The Modality the game section describes: the preset with every override applied.
    ValueError naming the key (game.modality, game.table.preset, game.balls[i], ...) otherwise."""
    _check_modality(game.modality, "game.modality")
    base = modality_preset(game.modality)
    table, preset_ball_mm = _table(game, base.table)
    c = game.camera
    camera = CameraSpec(
        height_mm=c.height_mm if c.height_mm is not None else base.camera.height_mm,
        focal_px=c.focal_px if c.focal_px is not None else base.camera.focal_px,
        reference_width_px=c.reference_width_px if c.reference_width_px is not None else base.camera.reference_width_px,
    )
    colours = dict(base.colours)
    for name, ranges in game.colours.items():
        try:
            hsv = tuple(HsvRange(r.h, r.s, r.v) for r in ranges)
        except ValueError as exc:
            raise ValueError(f"game.colours.{name}: {exc}") from None
        rgb = game.display_rgb.get(name, DISPLAY_RGB.get(name, (0.5, 0.5, 0.5)))
        colours[name] = ColourSpec(name, hsv, rgb)
    diameter = game.ball_diameter_mm if game.ball_diameter_mm is not None else preset_ball_mm
    radius = diameter / 2.0 if diameter is not None else base.balls[0].radius_mm
    if game.balls is not None:
        balls = _expand_balls(game, radius)
        if not balls:
            raise ValueError("game.balls: the custom set is empty")
        for b in balls:
            if b.colour not in colours:
                raise ValueError(f"game.balls: ball {b.id!r} has colour {b.colour!r} with no range; "
                                 f"known: {', '.join(sorted(colours))}{did_you_mean(b.colour, colours)} "
                                 f"(or add [game.colours.{b.colour}])")
        colours = {k: v for k, v in colours.items() if any(b.colour == k for b in balls)}
        default_min = min(base.min_balls, len(balls))
    else:
        balls = tuple(BallSpec(b.id, b.colour, radius) for b in base.balls) if diameter is not None else base.balls
        default_min = base.min_balls
    min_balls = game.min_balls if game.min_balls is not None else default_min
    if min_balls > len(balls):
        raise ValueError(f"game.min_balls={min_balls}: more than the {len(balls)} balls of the set (1..{len(balls)})")
    return Modality(game.modality, table, balls, colours, camera, min_balls)


def describe_modality(m: Modality) -> str:
    """One line for ``molt config check``: game, balls by colour and size, table, pockets, camera."""
    sizes = sorted({round(2.0 * b.radius_mm, 2) for b in m.balls})
    counts = ", ".join(f"{n} {c}" for c, n in m.count_by_colour().items())
    t = m.table
    pockets = (f"pockets {2 * t.corner_pocket_radius_mm:g}/{2 * t.side_pocket_radius_mm:g} mm" if t.has_pockets
               else "no pockets")
    return (f"{m.name}: {len(m.balls)} balls ({counts}) of {'/'.join(f'{s:g}' for s in sizes)} mm, "
            f"table {t.length_mm:g} x {t.width_mm:g} mm, {pockets}, min_balls {m.min_balls}, "
            f"camera {m.camera.height_mm:g} mm up")
