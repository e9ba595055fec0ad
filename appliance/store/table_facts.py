"""The table facts a shot file carries beside its tracks: each ball's radius in mm and the pocket
holes in table mm (docs/shot-format.md: ``balls[].radius_mm``, ``baize.pockets``), so a reader
(the viewer's 2D view, the trajectory picture) needs neither the config nor a guess."""
from typing import Any, Dict

from molt_core.table import Modality


def pockets_mm(modality: Modality) -> list:
    """[{"kind", "x_mm", "y_mm", "radius_mm"}] of the table's pocket holes (none on a carom table)."""
    return [{"kind": p.kind, "x_mm": round(float(p.centre_mm[0]), 2), "y_mm": round(float(p.centre_mm[1]), 2),
             "radius_mm": round(float(p.radius_mm), 2)} for p in modality.table.pockets()]


def add_table_facts(record: Dict[str, Any], modality: Modality) -> Dict[str, Any]:
    """Set ``balls[].radius_mm`` (balls of the set; others keep none) and ``baize.pockets`` in
    ``record`` (a molt-shot/1 dict, changed in place and returned)."""
    radii = {b.id: b.radius_mm for b in modality.balls}
    for ball in record.get("balls", ()):
        r = radii.get(ball.get("id"))
        if r is not None:
            ball["radius_mm"] = round(float(r), 3)
    baize = record.setdefault("baize", {})
    baize["pockets"] = pockets_mm(modality)
    return record


__all__ = ["add_table_facts", "pockets_mm"]
