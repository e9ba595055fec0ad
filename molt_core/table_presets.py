"""Named tables: the playing areas of common equipment, beside the paper's.

A preset gives the playing area (inside the cushion noses), the pocket holes and, where the
game fixes it, the ball size played on that table. ``None`` keeps the modality's own value
(its pockets, its balls). The modality presets in ``molt_core.table`` all use the paper's
1854 x 935 mm table (``paper``).

Sizes:
- ``snooker_regulation``: the WPBSA's 11 ft 8.5 in x 5 ft 10 in (3569 x 1778 mm), 52.5 mm balls;
  the pocket holes of the snooker modality (86 mm corners, 90 mm sides).
- ``pool_9ft`` / ``pool_8ft``: WPA playing areas 100 x 50 in (2540 x 1270 mm) and 88 x 44 in
  (2235 x 1118 mm), 57.15 mm (2 1/4 in) balls, pocket holes 114 mm (corner mouth 4.5 in) and
  127 mm (side mouth 5 in).
- ``carom_match``: the UMB match table, 2840 x 1420 mm, no pockets, 61.5 mm balls.
"""
from dataclasses import dataclass
from typing import Dict, Optional


@dataclass(frozen=True)
class TablePreset:
    """A named table. ``None`` fields keep the modality preset's value."""

    name: str
    description: str
    length_mm: float
    width_mm: float
    corner_pocket_diameter_mm: Optional[float] = None
    side_pocket_diameter_mm: Optional[float] = None
    ball_diameter_mm: Optional[float] = None


TABLE_PRESETS: Dict[str, TablePreset] = {p.name: p for p in (
    TablePreset("paper", "the paper's table, 1854 x 935 mm (every modality's default)", 1854.0, 935.0),
    TablePreset("snooker_regulation", "regulation snooker, 3569 x 1778 mm, 52.5 mm balls", 3569.0, 1778.0,
                86.0, 90.0, 52.5),
    TablePreset("pool_9ft", "9 ft pool, 2540 x 1270 mm, 57.15 mm balls", 2540.0, 1270.0, 114.0, 127.0, 57.15),
    TablePreset("pool_8ft", "8 ft pool, 2235 x 1118 mm, 57.15 mm balls", 2235.0, 1118.0, 114.0, 127.0, 57.15),
    TablePreset("carom_match", "match carom, 2840 x 1420 mm, no pockets, 61.5 mm balls", 2840.0, 1420.0,
                0.0, 0.0, 61.5),
)}
