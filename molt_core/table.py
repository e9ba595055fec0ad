"""Table, ball and camera models, with presets for the three modalities.

Everything here is a frozen dataclass: pure description, no runtime state. Units are in the
field names (``_mm``, ``_px``). The presets follow the paper's equipment (Section 4.1): a
1854 x 935 mm playing area, 57 mm balls for blackball and carom, 51 mm for snooker, a camera
1853 mm above the baize with a 525 px focal length at 640x480.

Colour identification ranges are HSV in OpenCV's convention (H in [0, 179], S and V in
[0, 255]). A colour may have several ranges (red wraps around H = 0); a pixel matches the
colour when it falls in any of them.
"""
from dataclasses import dataclass, field, replace
from typing import Dict, Optional, Tuple

MODALITIES = ("blackball", "carom", "snooker")

CUE_BALL_ID = "white"


@dataclass(frozen=True)
class HsvRange:
    """One box in HSV space, inclusive bounds, OpenCV scale (H 0-179, S and V 0-255)."""

    h: Tuple[int, int] = (0, 179)
    s: Tuple[int, int] = (0, 255)
    v: Tuple[int, int] = (0, 255)

    def __post_init__(self) -> None:
        for name, (lo, hi), top in (("h", self.h, 179), ("s", self.s, 255), ("v", self.v, 255)):
            if not (0 <= lo <= hi <= top):
                raise ValueError(f"HsvRange.{name}={(lo, hi)} must satisfy 0 <= lo <= hi <= {top}")


@dataclass(frozen=True)
class ColourSpec:
    """A ball colour: its name, how it looks in HSV, and how it is drawn (sRGB 0-1)."""

    name: str
    hsv_ranges: Tuple[HsvRange, ...]
    display_rgb: Tuple[float, float, float]


@dataclass(frozen=True)
class BallSpec:
    """One physical ball. ``id`` is unique in a set (``white``, ``red_3``, ``pink``)."""

    id: str
    colour: str
    radius_mm: float


@dataclass(frozen=True)
class PocketSpec:
    """A pocket as a circle: the hole a ball drops into once its centre passes the circle.

    ``centre_mm`` is in table millimetres (origin at the top-left baize corner, x along the
    long side, y across). ``kind`` is ``corner`` or ``side``. ``setback_mm`` is how far the
    centre lies beyond the cushion line(s), outwards (a corner's beyond both lines; negative:
    onto the cloth); ``outward`` the per-axis direction of that set-back, so the point on the
    cushion lines the pocket belongs to (``line_mm``: ``cushion_point_mm`` when given, exact)
    is ``centre_mm - setback_mm * outward``.
    """

    centre_mm: Tuple[float, float]
    radius_mm: float
    kind: str
    setback_mm: float = 0.0
    outward: Tuple[float, float] = (0.0, 0.0)
    cushion_point_mm: Optional[Tuple[float, float]] = None

    @property
    def line_mm(self) -> Tuple[float, float]:
        """The pocket's point on the cushion lines (a corner, or the middle of a long side)."""
        if self.cushion_point_mm is not None:
            return self.cushion_point_mm
        return (self.centre_mm[0] - self.setback_mm * self.outward[0], self.centre_mm[1] - self.setback_mm * self.outward[1])


@dataclass(frozen=True)
class TableSpec:
    """The playing area (baize inside the cushion noses) and the frame around it."""

    length_mm: float = 1854.0
    width_mm: float = 935.0
    corner_pocket_radius_mm: float = 0.0
    side_pocket_radius_mm: float = 0.0
    cushion_width_mm: float = 50.0
    rail_width_mm: float = 80.0
    cushion_height_mm: float = 37.0
    baize_rgb: Tuple[float, float, float] = (0.05, 0.45, 0.2)
    rail_rgb: Tuple[float, float, float] = (0.35, 0.18, 0.08)
    # Where the pocket holes sit: the centre's distance beyond the cushion line (a corner's
    # beyond both lines), outwards; negative puts it onto the cloth. 0 (the default) is the
    # circle centred on the line. Bounded so that the hole still opens onto the cloth and
    # covers its cushion point: |corner| <= radius / sqrt 2, |side| < radius.
    corner_pocket_setback_mm: float = 0.0
    side_pocket_setback_mm: float = 0.0

    def __post_init__(self) -> None:
        if not (100.0 <= self.length_mm <= 5000.0):
            raise ValueError(f"TableSpec.length_mm={self.length_mm} must be in [100, 5000]")
        if not (100.0 <= self.width_mm <= self.length_mm):
            raise ValueError(f"TableSpec.width_mm={self.width_mm} must be in [100, length_mm]")
        for name in ("corner_pocket_radius_mm", "side_pocket_radius_mm"):
            value = getattr(self, name)
            if not (0.0 <= value <= 200.0):
                raise ValueError(f"TableSpec.{name}={value} must be in [0, 200]")
        for kind, limit in (("corner", 0.5 ** 0.5), ("side", 1.0)):
            sb = getattr(self, f"{kind}_pocket_setback_mm")
            r = getattr(self, f"{kind}_pocket_radius_mm")
            ok = sb == 0.0 or (abs(sb) <= limit * r if kind == "corner" else abs(sb) < r)
            if not ok:  # NaN fails too
                rule = "|value| <= radius / sqrt(2)" if kind == "corner" else "|value| < radius"
                raise ValueError(f"TableSpec.{kind}_pocket_setback_mm={sb} must satisfy {rule} "
                                 f"({kind}_pocket_radius_mm={r}: within +/-{limit * r:.4g} mm)")

    @property
    def has_pockets(self) -> bool:
        return self.corner_pocket_radius_mm > 0.0 or self.side_pocket_radius_mm > 0.0

    def pockets(self) -> Tuple[PocketSpec, ...]:
        """The six pockets (none for a carom table), corners then sides, clockwise from top-left."""
        if not self.has_pockets:
            return ()
        L, W = self.length_mm, self.width_mm
        rc, rs = self.corner_pocket_radius_mm, self.side_pocket_radius_mm
        sc, ss = self.corner_pocket_setback_mm, self.side_pocket_setback_mm

        def at(x: float, y: float, r: float, kind: str, sb: float, ox: float, oy: float) -> PocketSpec:
            return PocketSpec((x + sb * ox, y + sb * oy), r, kind, sb, (ox, oy), (x, y))

        out = [
            at(0.0, 0.0, rc, "corner", sc, -1.0, -1.0),
            at(L, 0.0, rc, "corner", sc, 1.0, -1.0),
            at(L, W, rc, "corner", sc, 1.0, 1.0),
            at(0.0, W, rc, "corner", sc, -1.0, 1.0),
        ]
        if rs > 0.0:
            out += [at(L / 2.0, 0.0, rs, "side", ss, 0.0, -1.0), at(L / 2.0, W, rs, "side", ss, 0.0, 1.0)]
        return tuple(out)


@dataclass(frozen=True)
class CameraSpec:
    """The overhead camera: height of the optical centre above the baize and focal length.

    ``focal_px`` is at ``reference_width_px``; at other resolutions it scales with the width.
    """

    height_mm: float = 1853.0
    focal_px: float = 525.0
    reference_width_px: int = 640

    def __post_init__(self) -> None:
        if not (300.0 <= self.height_mm <= 10000.0):
            raise ValueError(f"CameraSpec.height_mm={self.height_mm} must be in [300, 10000]")
        if not (50.0 <= self.focal_px <= 20000.0):
            raise ValueError(f"CameraSpec.focal_px={self.focal_px} must be in [50, 20000]")

    def px_per_mm(self, frame_width_px: int) -> float:
        """Approximate image scale on the baize plane for a frame of the given width."""
        return self.focal_px * (frame_width_px / self.reference_width_px) / self.height_mm


@dataclass(frozen=True)
class Modality:
    """A game: its table, its balls, the colours they come in and where the camera sits."""

    name: str
    table: TableSpec
    balls: Tuple[BallSpec, ...]
    colours: Dict[str, ColourSpec] = field(hash=False, compare=True)
    camera: CameraSpec = CameraSpec()
    min_balls: int = 1

    def __post_init__(self) -> None:
        ids = [b.id for b in self.balls]
        if len(set(ids)) != len(ids):
            raise ValueError(f"Modality {self.name!r}: ball ids are not unique: {ids}")
        for b in self.balls:
            if b.colour not in self.colours:
                raise ValueError(f"Modality {self.name!r}: ball {b.id!r} has unknown colour {b.colour!r}")
        if not (1 <= self.min_balls <= len(self.balls)):
            raise ValueError(f"Modality {self.name!r}: min_balls={self.min_balls} must be in [1, {len(self.balls)}]")

    def ball(self, ball_id: str) -> BallSpec:
        for b in self.balls:
            if b.id == ball_id:
                return b
        raise KeyError(ball_id)

    def colour_names(self) -> Tuple[str, ...]:
        """Distinct colours of the set, in order of first appearance."""
        seen = []
        for b in self.balls:
            if b.colour not in seen:
                seen.append(b.colour)
        return tuple(seen)

    def count_by_colour(self) -> Dict[str, int]:
        out: Dict[str, int] = {}
        for b in self.balls:
            out[b.colour] = out.get(b.colour, 0) + 1
        return out

    def with_changes(self, **changes) -> "Modality":
        return replace(self, **changes)


# The paper's HSV ranges (Section 3.1.3), kept verbatim for the paper-faithful configuration.
PAPER_HSV: Dict[str, Tuple[HsvRange, ...]] = {
    "red": (HsvRange(h=(120, 179), s=(180, 255), v=(100, 200)),),
    "yellow": (HsvRange(h=(15, 30), v=(160, 255)),),
    "black": (HsvRange(v=(0, 50)),),
    "white": (HsvRange(s=(0, 50)),),
    "pink": (HsvRange(h=(130, 179), v=(190, 255)),),
    "brown": (HsvRange(h=(0, 50), s=(0, 150), v=(0, 180)),),
    "blue": (HsvRange(h=(90, 140), s=(150, 255), v=(150, 200)),),
    "green": (HsvRange(h=(80, 100), s=(150, 255)),),
}

# Defaults we ship: the paper's ranges widened where real footage and renders showed them
# too tight (red wraps round H=0; white needs brightness as well as low saturation, or grey
# cushions pass; green and blue ranges are made disjoint from a green or blue baize by V/S).
DEFAULT_HSV: Dict[str, Tuple[HsvRange, ...]] = {
    "red": (HsvRange(h=(0, 8), s=(120, 255), v=(60, 255)), HsvRange(h=(165, 179), s=(120, 255), v=(60, 255))),
    "yellow": (HsvRange(h=(15, 35), s=(90, 255), v=(140, 255)),),
    "black": (HsvRange(v=(0, 60)),),
    "white": (HsvRange(s=(0, 60), v=(170, 255)),),
    "pink": (HsvRange(h=(150, 179), s=(40, 170), v=(170, 255)), HsvRange(h=(0, 8), s=(40, 119), v=(170, 255))),
    "brown": (HsvRange(h=(0, 20), s=(100, 255), v=(40, 150)),),
    "blue": (HsvRange(h=(95, 130), s=(120, 255), v=(60, 255)),),
    "green": (HsvRange(h=(55, 90), s=(120, 255), v=(40, 200)),),
}

DISPLAY_RGB: Dict[str, Tuple[float, float, float]] = {
    "white": (0.95, 0.95, 0.92),
    "black": (0.05, 0.05, 0.05),
    "red": (0.80, 0.05, 0.05),
    "yellow": (0.95, 0.80, 0.10),
    "green": (0.05, 0.50, 0.20),
    "brown": (0.45, 0.25, 0.10),
    "blue": (0.10, 0.20, 0.80),
    "pink": (0.95, 0.55, 0.65),
}


def colour_specs(names, hsv: Optional[Dict[str, Tuple[HsvRange, ...]]] = None) -> Dict[str, ColourSpec]:
    """ColourSpecs for the named colours from a table of ranges (the shipped defaults by default)."""
    table = DEFAULT_HSV if hsv is None else hsv
    return {n: ColourSpec(n, table[n], DISPLAY_RGB[n]) for n in names}


def _numbered(colour: str, count: int, radius_mm: float) -> Tuple[BallSpec, ...]:
    return tuple(BallSpec(f"{colour}_{i + 1}", colour, radius_mm) for i in range(count))


def modality_preset(name: str, paper_hsv: bool = False) -> Modality:
    """The built-in preset for ``blackball``, ``carom`` or ``snooker``.

    ``paper_hsv`` selects the paper's colour ranges instead of the shipped ones.
    """
    hsv = PAPER_HSV if paper_hsv else DEFAULT_HSV
    if name == "blackball":
        r = 28.5
        balls = (BallSpec("white", "white", r), BallSpec("black", "black", r)) + _numbered("red", 7, r) + _numbered("yellow", 7, r)
        table = TableSpec(corner_pocket_radius_mm=50.0, side_pocket_radius_mm=50.0)
        return Modality(name, table, balls, colour_specs(["white", "black", "red", "yellow"], hsv), min_balls=2)
    if name == "carom":
        r = 28.5
        balls = (BallSpec("white", "white", r), BallSpec("yellow", "yellow", r), BallSpec("red", "red", r))
        table = TableSpec(baize_rgb=(0.08, 0.25, 0.55))
        return Modality(name, table, balls, colour_specs(["white", "yellow", "red"], hsv), min_balls=3)
    if name == "snooker":
        r = 25.5
        colours = ("yellow", "green", "brown", "blue", "pink", "black")
        balls = _numbered("red", 15, r) + tuple(BallSpec(c, c, r) for c in colours) + (BallSpec("white", "white", r),)
        table = TableSpec(corner_pocket_radius_mm=43.0, side_pocket_radius_mm=45.0)
        return Modality(name, table, balls, colour_specs(["red", "yellow", "green", "brown", "blue", "pink", "black", "white"], hsv), min_balls=2)
    raise ValueError(f"unknown modality {name!r}; allowed: {', '.join(MODALITIES)}")
