"""The box's configuration: one TOML file validated by one typed model (extra keys forbidden).

Every number has bounds and its unit in its name. A typo or out-of-range value is a MoltError
naming the file and the key. Runtime state never lives here. Sections:

- ``[game]``: modality and per-game overrides (table, balls, camera, colour ranges)
- ``[source]``, ``[baize]``, ``[lens]``: what the camera is and what the table looks like in it
- ``[tracker]``: MOLT parameters; ``[shot]``: shot detection; ``[store]``: shot store limits
- ``[http]``: viewer/API bind and admin token; ``[panel]``: serial control panel
"""
import os
import sys
from pathlib import Path
from typing import Any, List, Optional, Tuple, get_args

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from appliance.config_game import (  # noqa: F401
    BallConfig,
    CameraConfig,
    GameConfig,
    HsvRangeConfig,
    TableConfig,
    build_modality,
    did_you_mean,
    game_for_modality,
)
from appliance.errors import MoltError
from molt_core.geometry import LensModel
from molt_core.table import Modality

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover - the Nano's Python 3.8
    import tomli as _toml

DEFAULT_CONFIG_PATH = "/etc/molt/molt.toml"
CONFIG_ENV = "MOLT_CONFIG"


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class SourceConfig(_Model):
    # The camera by default: a synthetic table (synth:<modality>) runs only when asked for, and
    # the viewer and /api/status then say "synthetic".
    url: str = Field(default="v4l2:/dev/video0", min_length=1, max_length=4096)
    fourcc: str = Field(default="YUYV", pattern=r"^(MJPG|YUYV)$")
    width_px: int = Field(default=640, ge=160, le=4096)
    height_px: int = Field(default=480, ge=120, le=4096)
    fps: float = Field(default=20.0, gt=0.0, le=240.0)
    buffer_frames: int = Field(default=1, ge=1, le=2)
    reopen_backoff_max_s: float = Field(default=10.0, ge=0.1, le=600.0)
    # None: cameras and endless synthetic tables run live (frames dropped when behind), files are
    # read as fast as they are processed with nothing dropped; true/false forces pacing either way.
    realtime: Optional[bool] = None
    capture_ring_frames: int = Field(default=8, ge=1, le=1000)
    # No frame for this long while connected: the camera counts as stalled (shot aborted, no watchdog).
    stall_timeout_s: float = Field(default=3.0, ge=0.2, le=120.0)


class BaizeConfig(_Model):
    # Manual corners in source pixels, clockwise from top-left; overrides segmentation.
    corners_px: Optional[List[Tuple[float, float]]] = Field(default=None, min_length=4, max_length=4)


class LensConfig(_Model):
    camera_matrix: Optional[List[List[float]]] = None
    dist_coeffs: Optional[List[float]] = None
    frame_size: Optional[Tuple[int, int]] = None


class TrackerConfig(_Model):
    paper_faithful: bool = False
    cue_trackers: int = Field(default=2000, ge=10, le=20000)
    other_trackers: int = Field(default=400, ge=10, le=20000)
    cue_exploration_radius_px: float = Field(default=100.0, ge=2.0, le=1000.0)
    other_exploration_radius_px: float = Field(default=80.0, ge=2.0, le=1000.0)
    alpha: float = Field(default=0.5, ge=0.0, le=1.0)
    seed: int = Field(default=0, ge=0, le=2 ** 31 - 1)


class ShotConfig(_Model):
    still_time_s: float = Field(default=1.0, ge=0.1, le=30.0)
    preroll_s: float = Field(default=1.0, ge=0.0, le=10.0)
    max_shot_s: float = Field(default=60.0, ge=1.0, le=600.0)
    # Share of baize pixels changed (against the frame motion_lag_frames back) above which the
    # table is moving; below half of it, still again.
    motion_threshold: float = Field(default=0.0004, gt=0.0, le=1.0)
    motion_lag_frames: int = Field(default=3, ge=1, le=30)
    pixel_threshold_levels: int = Field(default=18, ge=1, le=255)
    downscale_width_px: int = Field(default=320, ge=32, le=4096)
    # Share of a settled ball's disc that must look like bare baize for the ball to count as gone.
    ball_moved_threshold: float = Field(default=0.3, ge=0.01, le=1.0)
    baize_tolerance_levels: int = Field(default=30, ge=1, le=255)
    start_frames: int = Field(default=3, ge=1, le=30)
    arm_radius_mm: float = Field(default=300.0, ge=10.0, le=3000.0)
    arm_threshold: float = Field(default=0.01, gt=0.0, le=1.0)
    arm_hold_s: float = Field(default=3.0, ge=0.0, le=60.0)
    # Whole-frame brightness step (relative) that means the lights changed, and the hold-off after it.
    lights_step: float = Field(default=0.06, ge=0.001, le=10.0)
    lights_holdoff_s: float = Field(default=1.0, ge=0.0, le=60.0)
    # Most balls "leaving" at once (with at least bump_min_balls on the table): the camera moved.
    bump_share: float = Field(default=0.6, ge=0.0, le=1.0)
    bump_min_balls: int = Field(default=3, ge=1, le=100)
    # ... or the whole picture (rails, pockets, cloth) moved this far (source px): the camera moved.
    bump_shift_px: float = Field(default=2.0, ge=0.1, le=1000.0)
    # Bounded ring from the frame loop to the tracking thread; when full, frames are dropped.
    tracking_ring_frames: int = Field(default=64, ge=2, le=10000)
    # Seconds between retries of a failed table detection (baize or balls not found).
    table_retry_s: float = Field(default=2.0, ge=0.1, le=600.0)
    # Shot insights (events, smoothed replay) at the end of each shot; off lists shots sooner.
    insights: bool = True
    # Seconds from the end decision to the shot's listing: the analysis gets what the save (as
    # long as the last few took) leaves of it, else the shot is stored partial (raw tracks,
    # completed in place when the analysis ends); 0 stores every shot first, then completes it.
    analysis_budget_s: float = Field(default=0.8, ge=0.0, le=600.0)


class StoreConfig(_Model):
    state_dir: str = "/var/lib/molt"
    max_shots: int = Field(default=1000, ge=1, le=1000000)
    max_bytes: int = Field(default=2_000_000_000, ge=1_000_000, le=10 ** 13)
    min_free_bytes: int = Field(default=200_000_000, ge=0, le=10 ** 13)


PLACEHOLDER_TOKEN = "change-me-to-16+-characters"  # deploy/molt.toml.example's, refused


class HttpConfig(_Model):
    host: str = "0.0.0.0"
    port: int = Field(default=8080, ge=1, le=65535)
    admin_token: Optional[str] = Field(default=None, min_length=16, max_length=256)
    max_body_bytes: int = Field(default=65536, ge=256, le=10_000_000)
    # Host names served besides the box's own (localhost, its host name and <name>.local, its
    # addresses); ["*"] serves any Host (no DNS-rebinding guard).
    allowed_hosts: List[str] = Field(default=[], max_length=64)
    # Open sockets before the oldest idle one is closed, and the seconds a connection has to send
    # a request's line and headers (appliance.http.connections).
    max_connections: int = Field(default=256, ge=16, le=8000)
    header_timeout_s: float = Field(default=10.0, ge=0.5, le=300.0)
    max_event_streams_per_client: int = Field(default=4, ge=1, le=64)

    @field_validator("admin_token")
    @classmethod
    def _not_the_placeholder(cls, v: Optional[str]) -> Optional[str]:
        if v is not None and (v == PLACEHOLDER_TOKEN or v.lower().startswith("change-me")):
            raise ValueError("is the example's placeholder; set a secret of 16 or more characters of your own "
                             "(e.g. the output of: openssl rand -hex 16)")
        return v

    @field_validator("allowed_hosts")
    @classmethod
    def _host_names(cls, v: List[str]) -> List[str]:
        for h in v:
            if not (1 <= len(h) <= 253) or any(c.isspace() or c in "/?#@" for c in h):
                raise ValueError(f"{h!r} is not a host name or address (no spaces, '/', '?', '#', '@'; 1..253 chars)")
        return v


class PanelConfig(_Model):
    port: Optional[str] = None  # a device path or any pyserial URL; None: no panel
    baud: int = Field(default=115200, ge=1200, le=4_000_000)
    reopen_backoff_max_s: float = Field(default=10.0, ge=0.1, le=600.0)


class MoltConfig(_Model):
    game: GameConfig = GameConfig()
    source: SourceConfig = SourceConfig()
    baize: BaizeConfig = BaizeConfig()
    lens: LensConfig = LensConfig()
    tracker: TrackerConfig = TrackerConfig()
    shot: ShotConfig = ShotConfig()
    store: StoreConfig = StoreConfig()
    http: HttpConfig = HttpConfig()
    panel: PanelConfig = PanelConfig()


def _model_at(loc) -> Optional[type]:
    """The model class a validation error's location (less its last part) points into."""
    model: Any = MoltConfig
    for part in loc:
        if isinstance(part, int):
            continue
        fields = getattr(model, "model_fields", None)
        if fields is None or part not in fields:
            return None
        model = _model_in(fields[part].annotation)
        if model is None:
            return None
    return model


def _model_in(annotation: Any) -> Optional[type]:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in get_args(annotation):  # Optional[...], List[...], Dict[str, ...]
        found = _model_in(arg)
        if found is not None:
            return found
    return None


def _format_errors(path: str, exc: ValidationError) -> str:
    parts = []
    for err in exc.errors():
        loc = tuple(err.get("loc", ()))
        key = ".".join(str(p) for p in loc)
        if err.get("type") == "extra_forbidden":
            model = _model_at(loc[:-1])
            hint = did_you_mean(loc[-1], model.model_fields) if model is not None else ""
            parts.append(f"unknown key {key!r}{hint}")
        else:
            parts.append(f"{key}: {err.get('msg')} (got {err.get('input')!r})")
    return f"{path}: " + "; ".join(parts)


def parse_config(data: dict, path: str = "<config>") -> MoltConfig:
    """Validate a parsed TOML document; MoltError names the file and the key."""
    try:
        cfg = MoltConfig.model_validate(data)
    except ValidationError as exc:
        raise MoltError(_format_errors(path, exc)) from None
    try:
        build_modality(cfg.game)
        build_lens(cfg.lens)
    except ValueError as exc:
        raise MoltError(f"{path}: {exc}") from None
    return cfg


def load_config(path: Optional[str] = None, required: bool = False) -> MoltConfig:
    """Load the config from ``path``, else $MOLT_CONFIG, else /etc/molt/molt.toml if present.

    A missing default file means the built-in defaults; a missing named file is an error.
    """
    named = path or os.environ.get(CONFIG_ENV)
    p = Path(named or DEFAULT_CONFIG_PATH)
    if not p.exists():
        if named or required:
            raise MoltError(f"{p}: config file not found")
        return MoltConfig()
    try:
        data = _toml.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise MoltError(f"{p}: cannot read config: {exc}") from None
    except _toml.TOMLDecodeError as exc:
        raise MoltError(f"{p}: not valid TOML: {exc}") from None
    return parse_config(data, str(p))


def config_and_modality(config_path: Optional[str], modality: Optional[str]) -> Tuple["MoltConfig", Modality]:
    """The config file (or the defaults when None) and the Modality it describes, ``modality``
    (a command's --modality) replacing its game.modality when given. Raises MoltError naming the
    file or the flag."""
    cfg = load_config(config_path) if config_path else MoltConfig()
    game = cfg.game
    try:
        if modality is not None:
            try:
                game = game_for_modality(game, modality)
            except ValueError as exc:
                raise MoltError(f"--modality {modality!r}: {exc}") from None
        return cfg, build_modality(game)
    except ValueError as exc:
        raise MoltError(f"{config_path or 'config'}: {exc}") from None


def build_lens(lens: LensConfig) -> Optional[LensModel]:
    if lens.camera_matrix is None and lens.dist_coeffs is None:
        return None
    if lens.camera_matrix is None or lens.dist_coeffs is None or lens.frame_size is None:
        raise ValueError("lens: camera_matrix, dist_coeffs and frame_size must be given together")
    if len(lens.camera_matrix) != 3 or any(len(r) != 3 for r in lens.camera_matrix):
        raise ValueError("lens.camera_matrix must be 3x3")
    return LensModel(tuple(tuple(r) for r in lens.camera_matrix), tuple(lens.dist_coeffs), tuple(lens.frame_size))
