"""An offline harness for the frame loop: a video played through ``FrameLoop`` frame by frame,
with a stand-in tracker whose table detection is real but answers late, and frames dropped on
purpose, so the tests can ask what load does to shot detection without a loaded machine.

``play(path, delay_frames=..., drop=...)`` returns the shots the frame loop started and ended
(``start_frame``, ``end_frame`` of each ``ShotMeta``), the frames each shot was fed, and a log of
the table requests. ``delay_frames``: how many source frames after a table request its result
reaches the frame loop (a busy tracker); ``drop``: source frame indices the frame loop never sees
(the capture ring dropped them).
"""
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Iterable, List, Optional, Set, Tuple

from appliance.config import MoltConfig, parse_config
from appliance.daemon import default_pipeline_factory
from appliance.daemon.frame_loop import FrameLoop
from appliance.daemon.tracking import TableFailed, table_found_from
from appliance.sources import open_source
from molt_core.table import modality_preset


@dataclass
class PlayedShot:
    start_frame: int
    end_frame: int = -1
    end_reason: str = ""
    first_fed: int = -1       # index of the reset frame the tracker started from
    fed: List[int] = field(default_factory=list)
    settled_at: List[int] = field(default_factory=list)   # last frame fed when the balls looked still


class DelayedTracker:
    """The TrackingWorker's frame-loop interface: ``request_table`` detects the table at once
    (a real ``ShotPipeline.prepare``) but the result is handed back ``delay_frames`` source
    frames later by ``due``; shots are recorded, not tracked."""

    def __init__(self, cfg: MoltConfig, delay_frames: int = 0,
                 delay_for: Optional[Callable[[int], int]] = None) -> None:
        self.cfg = cfg
        self.delay_frames = int(delay_frames)
        self.delay_for = delay_for
        self._make = default_pipeline_factory(cfg)
        self._pipeline: Any = None
        self._pending: List[Tuple[int, Any]] = []
        self.requests: List[Tuple[int, int]] = []   # (requested at, delivered at)
        self.shots: List[PlayedShot] = []
        self._current: Optional[PlayedShot] = None

    def configure(self, modality: Any, fps: float, frame_size: Tuple[int, int], corners_px: Any = None) -> None:
        self._pipeline = self._make(modality, fps, frame_size, corners_px)

    def request_table(self, frame: Any, refind_baize: bool = False, still: bool = True) -> None:
        t0 = time.monotonic()
        try:
            prepared = self._pipeline.prepare(frame.image)
            result: Any = table_found_from(self._pipeline, prepared, frame, time.monotonic() - t0)
        except ValueError as exc:
            result = TableFailed(int(frame.index), str(exc))
        delay = self.delay_for(int(frame.index)) if self.delay_for is not None else self.delay_frames
        self._pending.append((int(frame.index) + delay, result))
        self.requests.append((int(frame.index), int(frame.index) + delay))

    def due(self, source_index: int) -> List[Any]:
        out = [r for at, r in self._pending if at <= source_index]
        self._pending = [(at, r) for at, r in self._pending if at > source_index]
        return out

    def start_shot(self, frames: List[Any], start_frame: Optional[int] = None) -> None:
        self._current = PlayedShot(-1, first_fed=int(frames[0].index), fed=[int(f.index) for f in frames])
        self.shots.append(self._current)

    def settling(self, end_frame: int = -1) -> None:
        if self._current is not None:
            self._current.settled_at.append(self._current.fed[-1])

    def moving_again(self) -> None:
        pass

    def motion_at(self, frame_index: int, timeout: float = 0.0) -> Tuple[bool, Any]:
        return True, None  # not tracked: the frame loop judges the end by the picture

    def feed(self, frame: Any) -> bool:
        if self._current is not None:
            self._current.fed.append(int(frame.index))
        return True

    def end_shot(self, meta: Any, frame: Any = None) -> None:
        if frame is not None:  # nothing tracked, so no table state to carry
            self._pending.append((int(frame.index), TableFailed(int(frame.index), "not tracked")))
        shot = self._current if self._current is not None else PlayedShot(-1)
        shot.start_frame, shot.end_frame, shot.end_reason = int(meta.start_frame), int(meta.end_frame), meta.end_reason
        if self._current is None:
            self.shots.append(shot)
        self._current = None


def session_config(modality: str = "snooker", **shot: Any) -> MoltConfig:
    return parse_config({"game": {"modality": modality}, "shot": dict({"insights": False}, **shot)}, "harness")


def play(path: str, delay_frames: int = 0, drop: Iterable[int] = (), cfg: Optional[MoltConfig] = None,
         delay_for: Optional[Callable[[int], int]] = None, fps: float = 20.0) -> Dict[str, Any]:
    """Play ``path`` (any source URL or video path) through a FrameLoop; see the module docstring."""
    cfg = cfg or session_config()
    dropped: Set[int] = set(int(i) for i in drop)
    tracker = DelayedTracker(cfg, delay_frames, delay_for)
    modality = modality_preset(cfg.game.modality)
    loop: Optional[FrameLoop] = None
    with open_source(path if ":" in path else f"file:{path}") as src:
        for frame in src:
            if loop is None:
                loop = FrameLoop(cfg, modality, fps, (frame.image.shape[1], frame.image.shape[0]), tracker,
                                 None, None, path)
            for result in tracker.due(int(frame.index)):
                loop.on_result(result)
            if int(frame.index) in dropped:
                continue
            loop.on_frame(frame)
    assert loop is not None, f"{path}: no frame"
    # the end of the stream: results still due are delivered, then what is in progress ends
    for result in tracker.due(10 ** 9):
        loop.on_result(result)
    loop.end_now("end_of_stream")
    done = [s for s in tracker.shots if s.end_frame >= 0]
    return {"shots": [(s.start_frame, s.end_frame) for s in done], "played": done, "requests": tracker.requests,
            "loop": loop}
