"""A simulated table rendered frame by frame on demand, for the daemon's synthetic camera.

    table = LiveTable("snooker", seed=3)            # endless: shots keep coming
    table = LiveTable("snooker", seed=3, style="club")   # the next player leaning in at once, ...
    frame = table.next_frame()                      # (h, w, 3) uint8 BGR, or None at the end

With a finite ``shots`` the frames are exactly those of ``simulate_session`` with the same
arguments (the schedule and the renderer are shared). Memory stays bounded: shots long past
are forgotten.
"""
from typing import List, Optional, Tuple, Union

import numpy as np

from molt_core.sim.club import ClubOptions
from molt_core.sim.session import FrameMaker, build_scene, make_planner
from molt_core.sim.truth import shot_bounds
from molt_core.table import Modality

PLAN_AHEAD_S = 12.0
TAIL_S = 2.0


class LiveTable:
    """Iterator of rendered frames of an (endless when shots is None) session."""

    def __init__(self, modality: Union[str, Modality], seed: int, shots: Optional[int] = None, tier: str = "realistic",
                 frame_size: Tuple[int, int] = (640, 480), fps: float = 20.0, look: Optional[str] = None,
                 style: str = "calm", club: Optional[ClubOptions] = None):
        if shots is not None and (isinstance(shots, bool) or not isinstance(shots, (int, np.integer)) or not (1 <= int(shots) <= 100)):
            raise ValueError(f"shots={shots!r} must be None (endless) or an integer in [1, 100]")
        self.modality, self.tier, self._world, self._renderer = build_scene(modality, seed, tier, frame_size, fps, look=look)
        self.fps = float(fps)
        self.frame_size = self._renderer.frame_size
        self._planner = make_planner(self._world, self.fps, None if shots is None else int(shots), style, club)
        self._maker = FrameMaker(self._world, self._renderer, seed)
        self.frame_index = 0
        self._bounds: List[Tuple[int, int]] = []

    @property
    def shot_frames(self) -> List[Tuple[int, int]]:
        """(start_frame, end_frame) of every shot planned so far (frame indices of this table)."""
        return list(self._bounds)

    def _plan(self, t: float) -> None:
        w = self._world
        while not self._planner.done() and w.horizon_s < t + PLAN_AHEAD_S:
            self._planner.plan_next()
            self._bounds.append(shot_bounds(w.shots[-1], self.fps))

    def next_frame(self) -> Optional[np.ndarray]:
        """The next frame, (h, w, 3) uint8 BGR, or None once a finite session has ended."""
        i = self.frame_index
        t = i / self.fps
        self._plan(t)
        if self._planner.done() and i > int(np.floor((self._world.horizon_s + TAIL_S) * self.fps)):
            return None
        img, _ = self._maker.frame(i)
        self.frame_index += 1
        if i % 200 == 0:
            self._world.forget_before(t - 10.0)
        return img

    def __iter__(self):
        return self

    def __next__(self) -> np.ndarray:
        f = self.next_frame()
        if f is None:
            raise StopIteration
        return f
