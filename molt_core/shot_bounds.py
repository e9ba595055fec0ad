"""What the box asks of a shot while it is being tracked: do the balls still roll, where are
they now, did one roll on its own, when did the first leave its place (a mixin of
``molt_core.pipeline.ShotPipeline``, which owns the tracker and the table state these read).

The table state (``TableState``) lives here too: the pipeline's prepared balls, and the state
carried from one shot to the next.
"""
from dataclasses import dataclass
from typing import Any, Optional, Tuple

import numpy as np

from molt_core.geometry import BaizeGeometry

# A ball lost while rolling counts as rolling on for this many frames (ball_motions): the shot
# does not end the moment the tracker loses a mover, nor wait for it forever
LOST_MOVER_FRAMES = 20


@dataclass(frozen=True)
class TableState:
    """What ``prepare`` found: the geometry (undistorted pixels) and the balls to track
    (id, colour, x_px, y_px, radius_px in undistorted pixels)."""

    geom: BaizeGeometry
    balls: Tuple[Tuple[str, str, float, float, float], ...]
    baize_source: str



class ShotBoundaries:
    """Methods over the pipeline's tracker (``_tracker``: a MoltTracker, ``state``: the
    TableState, ``_first``/``_last``: the first and last tracked frame indices, ``frame_size``,
    ``_work``/``_to_source``: the lens mapping)."""

    _tracker: Any
    state: Optional[TableState]
    _first: Optional[int]
    _last: Optional[int]
    frame_size: Tuple[int, int]

    def _tracked(self) -> Any:
        """The tracker's result() (every ball's TrackArrays), assembled once per tracked frame:
        the end of a shot asks rolled_freely and motion_onset of the same frames."""
        key = (self._first, self._last)
        cached = getattr(self, "_tracked_cache", None)
        if cached is None or cached[0] != key:
            cached = (key, self._tracker.result())
            self._tracked_cache = cached
        return cached[1]

    def _work(self, frame: np.ndarray) -> np.ndarray:  # pragma: no cover - the pipeline's
        raise NotImplementedError

    def _to_source(self, xy: np.ndarray) -> np.ndarray:  # pragma: no cover - the pipeline's
        raise NotImplementedError

    def ball_motions(self, lag_frames: int) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
        """How fast each tracked ball moved over about the last ``lag_frames`` source frames:
        (speed (n,) float64 ball radii a frame, NaN for a ball that does not count; xy (n, 2)
        float64 its centre now in source px; radius (n,) float64 px; lost (n,) bool), in the
        reset's ball order; None before the first step. Balls on the table and seen at both
        ends count. A ball not seen now counts only when it was lost while rolling, on one of
        the last LOST_MOVER_FRAMES frames: at the speed it had when last seen, ``lost`` True (a
        ball hidden under an arm at rest, or gone down a pocket, does not count). For deciding,
        frame by frame, that a shot is over."""
        if self._tracker is None or self._last is None or self._first is None or self.state is None \
                or self._last == self._first:
            return None
        now_frame, now = self._tracker.latest(0)
        back = 1
        then_frame, then = self._tracker.latest(back)
        while now_frame - then_frame < lag_frames and then_frame > self._first:
            back += 1
            then_frame, then = self._tracker.latest(back)
        span = max(1, now_frame - then_frame)
        radii = np.array([b[4] for b in self.state.balls], np.float64)
        ok = (now[:, 2] < 0.5) & (then[:, 2] < 0.5) & (now[:, 3] < 0.5) & (then[:, 3] < 0.5)
        speed = np.hypot(now[:, 0] - then[:, 0], now[:, 1] - then[:, 1]) / np.maximum(radii, 0.5) / span
        speed[~ok] = np.nan
        lost = np.zeros(len(speed), bool)
        for i in np.flatnonzero((now[:, 3] >= 0.5) & (now[:, 2] < 0.5)):
            v = self._speed_when_lost(i, now_frame, back, radii[i])
            if v is not None:
                speed[i], lost[i] = v, True
        return speed, self._to_source(np.ascontiguousarray(now[:, :2])), radii, lost

    def _speed_when_lost(self, i: int, now_frame: int, lag_back: int, radius: float) -> Optional[float]:
        """Ball ``i``'s speed (radii a frame) over its last seen records, when it was seen within
        LOST_MOVER_FRAMES of ``now_frame``; None otherwise."""
        assert self._tracker is not None
        b = 1
        while True:
            f, block = self._tracker.latest(b)
            if now_frame - f > LOST_MOVER_FRAMES or (b > 1 and f <= self._first):
                return None
            if block[i, 3] < 0.5 and block[i, 2] < 0.5:
                g, earlier = self._tracker.latest(b + lag_back)
                if f == g or earlier[i, 3] >= 0.5:
                    return None
                return float(np.hypot(block[i, 0] - earlier[i, 0], block[i, 1] - earlier[i, 1])) / max(radius, 0.5) / (f - g)
            b += 1

    def ball_motion(self, lag_frames: int) -> Optional[float]:
        """The fastest counted ball of ``ball_motions`` (radii a frame; 0 when none counts), or
        None before the first step."""
        m = self.ball_motions(lag_frames)
        if m is None:
            return None
        ok = ~np.isnan(m[0])
        return float(m[0][ok].max()) if ok.any() else 0.0

    def table_now(self) -> TableState:
        """The balls where the tracker last reported them (undistorted px), potted ones (and
        any reported off the frame, NaN included) left out: the table state the next shot
        starts from once every ball has stopped."""
        if self._tracker is None or self.state is None:
            raise RuntimeError("start() must be called before table_now()")
        _, now = self._tracker.latest(0)
        w, h = self.frame_size
        balls = tuple((bid, colour, float(now[i, 0]), float(now[i, 1]), float(r))
                      for i, (bid, colour, _, _, r) in enumerate(self.state.balls)
                      if now[i, 2] < 0.5 and 0.0 <= now[i, 0] < w and 0.0 <= now[i, 1] < h)
        return TableState(self.state.geom, balls, self.state.baize_source)

    def without_vanished(self, state: TableState, frame: np.ndarray) -> TableState:
        """``state`` less the balls whose place on ``frame`` (a source frame) is bare cloth
        (``molt_core.carry.drop_vanished``)."""
        from molt_core.carry import drop_vanished
        img = self._work(frame)
        cloth = np.median(img[state.geom.mask((img.shape[1], img.shape[0])) > 0], axis=0)
        return TableState(state.geom, drop_vanished(state.balls, img, cloth), state.baize_source)

    def rolled_freely(self, min_frames: int = 3, min_speed_radii: float = 0.3) -> bool:
        """Whether some ball rolled on its own: seen (not uncertain) on ``min_frames``
        consecutive tracked frames, each at least ``min_speed_radii`` radii a frame from the one
        before. A ball carried by hand is hidden under it while it moves, and a still table
        under a moving arm has no such run: neither is a shot."""
        if self._tracker is None or self.state is None:
            raise RuntimeError("start() must be called before rolled_freely()")
        for tr in self._tracked().values():
            if len(tr.frames) <= min_frames:
                continue
            step = np.hypot(*np.diff(tr.xy_px, axis=0).T) / np.maximum(np.diff(tr.frames), 1)
            fast = (step >= min_speed_radii * tr.radius_px) & ~tr.uncertain[1:] & ~tr.uncertain[:-1] \
                & ~tr.potted[1:]
            run = 0
            for f in fast:
                run = run + 1 if f else 0
                if run >= min_frames:
                    return True
        return False

    def motion_onset(self, min_radii: float = 0.5, hold: int = 3, depart_radii: float = 2.0,
                     movers: Optional[Tuple[str, ...]] = None) -> Optional[int]:
        """The first tracked frame from which some ball leaves the place it had at the reset
        (the strike, when the reset frame was still): ``min_radii`` radii or more from it, seen,
        on that frame and the ``hold`` tracked frames after it, half a radius further away at the
        last of them, and ``depart_radii`` away at some point of the shot. A fit pulled about by
        a cue or an arm over a resting ball hovers near it and comes back; a struck ball goes.
        movers: the ids of the balls a stroke sends off (the cue balls): when given, the onset
        is the first of theirs, and the other balls' only when no mover was seen leaving (a fit
        an arm drags off a resting red does not say when the stroke was). None when no ball has
        left its place."""
        if self._tracker is None or self.state is None:
            raise RuntimeError("start() must be called before motion_onset()")
        tracked = self._tracked()
        if movers:
            # a stroke sends a cue ball off first: the others' fits a player's arm drags about
            # do not say when the shot began (unless no cue ball was seen leaving)
            cue = {k: v for k, v in tracked.items() if k in movers}
            onset = self._onset_of(cue, min_radii, hold, depart_radii)
            if onset is not None:
                return onset
        return self._onset_of(tracked, min_radii, hold, depart_radii)

    @staticmethod
    def _onset_of(tracked: Any, min_radii: float, hold: int, depart_radii: float) -> Optional[int]:
        onset: Optional[int] = None
        for tr in tracked.values():
            if len(tr.frames) < hold + 2:
                continue
            d = np.hypot(*(tr.xy_px - tr.xy_px[0]).T) / max(float(tr.radius_px), 0.5)
            if not (np.nanmax(d[~tr.uncertain], initial=0.0) >= depart_radii):
                continue
            away = (d >= min_radii) & ~tr.uncertain
            for k in np.flatnonzero(away[:len(away) - hold]):
                if away[k:k + hold + 1].all() and d[k + hold] >= d[k] + 0.5:
                    f = int(tr.frames[k])
                    onset = f if onset is None else min(onset, f)
                    break
        return onset
