"""The tracked shot in memory, and its ``molt-shot/1`` dictionary form (docs/shot-format.md).

A ``ShotTrack`` holds, for every ball, one sample per tracked frame. Pixel coordinates are in
the source frames as given; millimetres are table millimetres (see ``geometry``). Reading and
writing files is the appliance's job: these functions only build and check dictionaries.
"""
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Tuple

import numpy as np

SCHEMA = "molt-shot/1"
STATES = ("on_table", "potted")


@dataclass
class BallTrack:
    """One ball through the shot.

    frames: (N,) int64 source frame indices, increasing. xy_px, xy_mm: (N, 2) float64.
    z_mm: (N,) float64, 0 on the baize, negative while sinking into a pocket.
    potted: (N,) bool. radius_px: the ball's radius in source pixels.
    """

    id: str
    colour: str
    radius_px: float
    frames: np.ndarray
    xy_px: np.ndarray
    xy_mm: np.ndarray
    z_mm: np.ndarray
    potted: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.frames)
        self.frames = np.asarray(self.frames, dtype=np.int64).reshape(n)
        self.xy_px = np.asarray(self.xy_px, dtype=np.float64).reshape(n, 2)
        self.xy_mm = np.asarray(self.xy_mm, dtype=np.float64).reshape(n, 2)
        self.z_mm = np.asarray(self.z_mm, dtype=np.float64).reshape(n)
        self.potted = np.asarray(self.potted, dtype=bool).reshape(n)

    def potted_frame(self) -> Optional[int]:
        """First frame at which the ball is reported potted, or None."""
        idx = np.flatnonzero(self.potted)
        return int(self.frames[idx[0]]) if len(idx) else None


@dataclass
class ShotTrack:
    """Every ball's path through a shot, plus the frame and table description."""

    modality: str
    fps: float
    frame_size: Tuple[int, int]
    n_frames: int
    corners_px: np.ndarray
    size_mm: Tuple[float, float]
    balls: List[BallTrack]
    extra: Dict[str, Any] = field(default_factory=dict)

    def ball(self, ball_id: str) -> BallTrack:
        for b in self.balls:
            if b.id == ball_id:
                return b
        raise KeyError(ball_id)


def _r(x: float, nd: int = 3) -> float:
    return float(round(float(x), nd))


def shot_to_dict(shot: ShotTrack) -> Dict[str, Any]:
    """The ``molt-shot/1`` dictionary of a shot (extra keys from ``shot.extra`` merged in)."""
    balls = []
    for b in shot.balls:
        track = []
        for i in range(len(b.frames)):
            track.append({
                "frame": int(b.frames[i]),
                "x_px": _r(b.xy_px[i, 0]), "y_px": _r(b.xy_px[i, 1]),
                "x_mm": _r(b.xy_mm[i, 0], 2), "y_mm": _r(b.xy_mm[i, 1], 2), "z_mm": _r(b.z_mm[i], 2),
                "state": "potted" if b.potted[i] else "on_table",
            })
        balls.append({"id": b.id, "colour": b.colour, "radius_px": _r(b.radius_px), "track": track})
    out: Dict[str, Any] = {
        "schema": SCHEMA,
        "modality": shot.modality,
        "fps": float(shot.fps),
        "frame_size": [int(shot.frame_size[0]), int(shot.frame_size[1])],
        "n_frames": int(shot.n_frames),
        "baize": {
            "corners_px": [[_r(x), _r(y)] for x, y in np.asarray(shot.corners_px).reshape(4, 2)],
            "size_mm": [float(shot.size_mm[0]), float(shot.size_mm[1])],
        },
        "balls": balls,
    }
    for k, v in shot.extra.items():
        if k not in out:
            out[k] = v
    return out


class ShotFormatError(ValueError):
    """A dictionary that is not a valid molt-shot/1 shot; the message names the key."""


def _need(d: Dict[str, Any], key: str, where: str) -> Any:
    if not isinstance(d, dict) or key not in d:
        raise ShotFormatError(f"{where}: missing key {key!r}")
    return d[key]


def shot_from_dict(d: Dict[str, Any]) -> ShotTrack:
    """Parse and check a ``molt-shot/1`` dictionary; raises ShotFormatError naming the key."""
    if not isinstance(d, dict):
        raise ShotFormatError("shot: top level is not an object")
    schema = _need(d, "schema", "shot")
    if schema != SCHEMA:
        raise ShotFormatError(f"shot: schema is {schema!r}, expected {SCHEMA!r}")
    fs = _need(d, "frame_size", "shot")
    if not (isinstance(fs, list) and len(fs) == 2):
        raise ShotFormatError("shot: frame_size must be [w, h]")
    baize = _need(d, "baize", "shot")
    corners = np.asarray(_need(baize, "corners_px", "baize"), dtype=np.float64)
    if corners.shape != (4, 2):
        raise ShotFormatError("baize: corners_px must be four [x, y] pairs")
    size = _need(baize, "size_mm", "baize")
    balls = []
    for i, bd in enumerate(_need(d, "balls", "shot")):
        where = f"balls[{i}]"
        track = _need(bd, "track", where)
        n = len(track)
        frames = np.zeros(n, np.int64)
        xy_px = np.zeros((n, 2))
        xy_mm = np.zeros((n, 2))
        z = np.zeros(n)
        potted = np.zeros(n, bool)
        for j, p in enumerate(track):
            w = f"{where}.track[{j}]"
            frames[j] = int(_need(p, "frame", w))
            xy_px[j] = (float(_need(p, "x_px", w)), float(_need(p, "y_px", w)))
            xy_mm[j] = (float(_need(p, "x_mm", w)), float(_need(p, "y_mm", w)))
            z[j] = float(_need(p, "z_mm", w))
            state = _need(p, "state", w)
            if state not in STATES:
                raise ShotFormatError(f"{w}: state {state!r} not one of {STATES}")
            potted[j] = state == "potted"
        balls.append(BallTrack(str(_need(bd, "id", where)), str(_need(bd, "colour", where)),
                               float(_need(bd, "radius_px", where)), frames, xy_px, xy_mm, z, potted))
    known = {"schema", "modality", "fps", "frame_size", "n_frames", "baize", "balls"}
    extra = {k: v for k, v in d.items() if k not in known}
    return ShotTrack(str(_need(d, "modality", "shot")), float(_need(d, "fps", "shot")), (int(fs[0]), int(fs[1])),
                     int(_need(d, "n_frames", "shot")), corners, (float(size[0]), float(size[1])), balls, extra)
