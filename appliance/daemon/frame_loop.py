"""The frame loop: every captured frame through motion, the shot detector and the pre-roll ring.

It runs on the daemon's main thread. For each frame it measures motion (``MotionMeter``),
advances the ``ShotDetector``, keeps a RAM pre-roll ring (so the strike is always in the shot)
and routes frames to the tracking thread: during a shot every frame; while the balls are
settling the frames are held back and sent only if motion resumes, so when the shot ends only
the reconstruction remains (and the tracker is told the moment the balls look still, so it
reconstructs meanwhile). Between shots it asks the tracking thread to detect the table on a
still frame; the result becomes the meter's reference for the next start (and its baize mask).

Timing never changes a decision: frames that arrive while a table detection is in flight wait
(up to TABLE_HOLD_S) and are then measured against its result, as if the detection had been
instant; a result that comes back after frames stopped waiting is used only if the table stayed
still since its frame. Switched lights keep the reference (the balls did not move).
"""
import logging
import time
from collections import deque
from dataclasses import dataclass, replace
from typing import Any, Deque, List, Optional, Tuple

import numpy as np

from appliance.config import MoltConfig
from appliance.daemon.differencing import MotionMeter, MotionParams, SettledBall
from appliance.daemon.shots import ARMED, IDLE, SETTLING, SHOT, ShotDetector, ShotParams
from appliance.daemon.tracking import (
    HandMoved,
    OverrunEnded,
    ShotFailed,
    ShotSaved,
    TableFailed,
    TableFound,
    TrackingWorker,
)
from appliance.store.record import ShotMeta
from molt_core.geometry import BaizeGeometry
from molt_core.pipeline import still_image
from molt_core.table import CUE_BALL_ID, Modality

log = logging.getLogger(__name__)

CORNER_MOVE_PX = 8.0  # the baize found again further than this from the old one: the camera moved
TABLE_HOLD_S = 3.0    # frames wait at most this long for a table detection in flight
GAP_FRAMES = 10       # frames missing between two that reach the loop: the camera was away
MOTION_WAIT_S = 2.0   # a shot frame waits at most this long for the tracker's ball motion
START_MARGIN = 20     # frames tracked before the detected start, at most (see _start_shot)
WINDOW_CHANGED = 0.05  # a tracked ball counts as moving only if this share of its window changed
# With no table state and no still table (power-on with a player at the table), the balls are
# detected on the per-pixel median of this many frames, every MEDIAN_STEP-th of the last ones:
# a player moving over the table is gone from it, the balls that stay are there.
MEDIAN_FRAMES = 9
MEDIAN_STEP = 2


def wall_time(t_monotonic: float) -> float:
    """A monotonic timestamp as Unix time (s)."""
    return time.time() - (time.monotonic() - t_monotonic)


def detector_params(cfg: MoltConfig, fps: float) -> ShotParams:
    s = cfg.shot
    return ShotParams(fps=fps, still_time_s=s.still_time_s, max_shot_s=s.max_shot_s,
                          motion_threshold=s.motion_threshold, motion_lag_frames=s.motion_lag_frames,
                          ball_moved_threshold=s.ball_moved_threshold, start_frames=s.start_frames,
                          bump_share=s.bump_share, bump_min_balls=s.bump_min_balls, bump_shift_px=s.bump_shift_px,
                          arm_threshold=s.arm_threshold,
                          arm_hold_s=s.arm_hold_s, lights_step=s.lights_step, lights_holdoff_s=s.lights_holdoff_s)


def motion_params(cfg: MoltConfig, px_per_mm: float, ball_radius_mm: float = 28.0) -> MotionParams:
    s = cfg.shot
    return MotionParams(downscale_width_px=s.downscale_width_px, pixel_threshold=s.pixel_threshold_levels,
                        lag_frames=s.motion_lag_frames, baize_tolerance=s.baize_tolerance_levels,
                        arm_radius_px=max(1.0, s.arm_radius_mm * px_per_mm), moved_threshold=s.ball_moved_threshold,
                        ball_radius_px=max(1.0, ball_radius_mm * px_per_mm))


def cue_ids(modality: Modality) -> Tuple[str, ...]:
    return ("white", "yellow") if modality.name == "carom" else (CUE_BALL_ID,)


def frame_geometry(frame_size: Tuple[int, int], modality: Modality) -> BaizeGeometry:
    """The whole frame as a provisional baize until the real one is found."""
    w, h = frame_size
    return BaizeGeometry(((0.0, 0.0), (w - 1.0, 0.0), (w - 1.0, h - 1.0), (0.0, h - 1.0)),
                         (modality.table.length_mm, modality.table.width_mm), 0.0)


def warm_motion_kernels(cfg: MoltConfig, modality: Modality) -> None:
    """Load (or compile) the motion meter's kernels on a small drawn table before the camera
    starts: the first real frame then takes a millisecond, not the second or so that fills the
    capture ring while the kernels load."""
    import numpy as np
    size = (160, 120)
    meter = MotionMeter(size, frame_geometry(size, modality), motion_params(cfg, modality.camera.px_per_mm(size[0])))
    img = np.full((size[1], size[0], 3), (40, 120, 30), np.uint8)
    ball = img.copy()
    ball[50:62, 70:82] = 230
    meter.measure(img)
    meter.set_reference(ball, [SettledBall(76.0, 56.0, 6.0, True)])
    for frame in (ball, img, ball, img):
        meter.measure(frame)


@dataclass
class _Shot:
    start_frame: int
    wall_start: float
    last_index: int
    free_run: int = 0     # the current run of frames with a ball-like region rolling clear of any arm
    free_frames: int = 0  # the longest such run


class FrameLoop:
    """Per-frame logic of the daemon (no threads of its own; the daemon calls ``on_frame``).

    cfg: the config; modality: the game; fps, frame_size: the source's; tracker: the
    TrackingWorker; status, bus: what the box publishes; source_url: for shot.json.
    """

    def __init__(self, cfg: MoltConfig, modality: Modality, fps: float, frame_size: Tuple[int, int],
                 tracker: TrackingWorker, status: Any, bus: Any, source_url: str = "") -> None:
        self.cfg = cfg
        self.modality = modality
        self.fps = float(fps)
        self.frame_size = (int(frame_size[0]), int(frame_size[1]))
        self.tracker = tracker
        self.status = status
        self.bus = bus
        self.source_url = source_url
        self.dparams = detector_params(cfg, self.fps)
        self.detector = ShotDetector(self.dparams)
        self.geom: BaizeGeometry = frame_geometry(self.frame_size, modality)
        self.meter = MotionMeter(self.frame_size, self.geom, motion_params(cfg, modality.camera.px_per_mm(self.frame_size[0])))
        # The tracker starts from the frame before the detected start, which is at most
        # start_window + start_lookback frames before the frame confirming it; preroll_s (the
        # configured pre-roll) is kept if longer. Each frame is 0.9 MB at 640x480.
        needed = self.dparams.start_window + self.dparams.start_lookback_frames + self.dparams.motion_lag_frames + 2
        # ... tracking begins START_MARGIN frames earlier, and a power-on median spans
        # MEDIAN_FRAMES * MEDIAN_STEP frames
        needed = max(needed + START_MARGIN, MEDIAN_FRAMES * MEDIAN_STEP)
        self.preroll: Deque[Any] = deque(maxlen=max(needed, int(round(cfg.shot.preroll_s * self.fps))))
        self.shot: Optional[_Shot] = None
        self.table_generation = 0
        self.table_pending: Optional[int] = None  # generation of the request in flight
        self.table_known = False
        self.next_table_frame = -1
        self.refind_requested = False
        self.last_index = -1
        self.frames_seen = 0
        self.shots_started = 0
        self.table_failures = 0
        self.last_table: Optional[TableFound] = None
        self._table_frame = -1  # the frame the meter's settled state was taken on
        # Frames that arrive while a table detection is in flight wait here, so that the shot
        # detector sees them with the state taken on the still frame before them, however long
        # the detection took (a busy box): its decisions never depend on the tracker's timing.
        self.held: Deque[Any] = deque()
        self.hold_limit = max(1, int(round(TABLE_HOLD_S * self.fps)))
        self.holds_abandoned = 0
        self._holding = False
        self._request_still_since: Optional[int] = None
        self._confirmed_generation = -1
        self._confirm_due = False  # the table state was not taken on a still table: confirm it on one
        self._awaiting_carry = False
        self._awaiting: Deque[Tuple[Any, Any, float]] = deque()  # shot frames waiting for the tracker
        self.wait_for_tracker = False  # block on it (a file read as fast as it is tracked)
        self._settle_sent = False
        self.hand_moves = 0
        tracker.motion_lag_frames = self.dparams.motion_lag_frames
        tracker.configure(modality, self.fps, self.frame_size, cfg.baize.corners_px)

    # -- helpers -----------------------------------------------------------------------------

    def _set_state(self, state: str) -> None:
        if self.status is not None:
            self.status.update(state=state)

    def _publish(self, kind: str, data: Optional[dict] = None) -> None:
        if self.bus is not None:
            self.bus.publish(kind, data or {})

    def invalidate_table(self, refind: bool = False, keep_reference: bool = False) -> None:
        """The settled state is stale (shot, lights, bump, operator): detect the table again.

        keep_reference: the balls are where they were (lights switched), so the meter keeps
        comparing with the old state until the fresh one arrives."""
        self.table_generation += 1
        self.table_known = False
        if not keep_reference:
            self.meter.clear_reference()
        if refind:
            self.refind_requested = True

    @property
    def in_shot(self) -> bool:
        return self.shot is not None

    # -- per frame -----------------------------------------------------------------------------

    def on_frame(self, frame: Any) -> None:
        """One frame (appliance.sources.Frame of this loop's size, index increasing)."""
        if self.last_index >= 0 and int(frame.index) - self.last_index > GAP_FRAMES and self.shot is None:
            # the camera was away (unplugged, reopened): frames before the gap are no picture
            # of the table now, for a median or a comparison
            self.preroll.clear()
            self.meter.reset_history()
        self.last_index = int(frame.index)
        self.frames_seen += 1
        if self._holding:
            self.held.append((frame, None))
            if len(self.held) > self.hold_limit:
                # The detection takes too long: go on without it. Its result is taken only if
                # the table has stayed still since its frame (see _on_table).
                self.holds_abandoned += 1
                log.warning("table detection still running after %d frames: frames no longer wait for it",
                            len(self.held))
                self.release_held()
            return
        self._process(frame)

    def poll(self) -> None:
        """Decide on the shot frames whose tracking has come back since (the daemon calls it
        between frames and results)."""
        self._drain(block=False)

    def _ball_motion(self, motions: Any, index: int) -> Optional[float]:
        """The fastest tracked ball (radii a frame) whose window changed in the picture too
        on frame ``index``, from the tracker's (speeds, centres, radii); None without a figure."""
        if motions is None:
            return None
        speed, xy, radius, lost = motions
        speed = np.nan_to_num(np.asarray(speed, np.float64), nan=0.0)
        lost = np.asarray(lost, bool)
        cand = (speed > self.dparams.ball_still_radii * self.dparams.still_hysteresis) & ~lost
        if not cand.any():
            return float(speed.max()) if len(speed) else 0.0
        changed = np.zeros(len(speed))
        changed[cand] = self.meter.window_change(np.asarray(xy)[cand], np.asarray(radius)[cand], index)
        # a ball lost while rolling has no window to look at: its speed when last seen stands
        moving = np.where((changed >= WINDOW_CHANGED) | lost, speed, np.minimum(speed, 0.0))
        return float(moving.max())

    def release_held(self) -> None:
        """Process the frames that waited for a table detection (now, in order)."""
        self._holding = False
        while self.held and not self._holding:
            self._process(*self.held.popleft())

    def _process(self, frame: Any, sample: Any = None) -> None:
        idx = int(frame.index)
        if sample is None:
            self.meter.judge_rollers = self.shot is not None
            sample = self.meter.measure(frame.image, idx if self.shot is not None else None)
        if self.shot is not None:
            # During a shot every frame is tracked, and whether the shot goes on is the balls'
            # motion as tracked on this very frame: the frame waits (in order) until the tracker
            # has handled it, so the decision never depends on how far behind the tracker runs;
            # a camera is never held up for it (a file source is: nothing is dropped there).
            self.shot.last_index = idx
            self.tracker.feed(frame)
            self._awaiting.append((frame, sample, time.monotonic()))
            self._drain(block=self.wait_for_tracker)
            return
        self._step(frame, sample)

    def _drain(self, block: bool) -> None:
        """Decide, in order, on the shot frames the tracker has handled (waiting for it when
        ``block``); a frame the tracker has not reached after MOTION_WAIT_S is judged by the
        picture alone. Frames after the shot's end go on as frames between shots."""
        while self._awaiting and not self._holding:
            frame, sample, t_fed = self._awaiting[0]
            left = MOTION_WAIT_S - (time.monotonic() - t_fed)
            ready, motions = self.tracker.motion_at(int(frame.index), max(0.0, left) if block else 0.0)
            if not ready and time.monotonic() - t_fed < MOTION_WAIT_S:
                return
            self._awaiting.popleft()
            if self.shot is not None:
                sample = replace(sample, ball_motion=self._ball_motion(motions, int(frame.index)))
                free = max(sample.ball_blob, sample.roller_blob) >= self.dparams.blob_threshold
                self.shot.free_run = self.shot.free_run + 1 if free else 0
                self.shot.free_frames = max(self.shot.free_frames, self.shot.free_run)
            self._step(frame, sample)
        if self._holding and self._awaiting:
            # the shot ended: the frames after it wait (measured already) for the carried state
            self.held.extendleft(reversed([(f, s) for f, s, _ in self._awaiting]))
            self._awaiting.clear()

    def _step(self, frame: Any, sample: Any) -> None:
        idx = int(frame.index)
        events = self.detector.update(idx, sample)
        self.preroll.append(frame)
        for ev in events:
            if ev.kind == "shot_start":
                self._start_shot(ev.frame, frame, continued=bool(ev.data.get("continued")))
            elif ev.kind == "shot_end":
                self._end_shot(ev.frame, ev.data.get("reason", "still"), frame, overrun=bool(ev.data.get("overrun")))
            elif ev.kind in ("lights", "bumped"):
                log.info("%s at frame %d: the table state will be taken again", ev.kind, idx)
                self.invalidate_table(refind=ev.kind == "bumped", keep_reference=ev.kind == "lights")
                self._publish(ev.kind, {"frame": idx})
            elif ev.kind == "armed":
                self._set_state("armed")
            elif ev.kind == "disarmed":
                self._set_state("idle")
        if self.shot is not None:
            if self.detector.state == SETTLING and not self._settle_sent:
                since = self.detector.still_since_frame
                if since is not None:  # the balls just stopped: reconstruct meanwhile
                    self.tracker.settling(max(self.shot.start_frame, since))
                self._settle_sent = True
            elif self.detector.state == SHOT and self._settle_sent:
                self.tracker.moving_again()
                self._settle_sent = False
        self._maybe_request_table(frame)

    def _start_shot(self, start: int, frame: Any, continued: bool = False) -> None:
        # Tracking begins START_MARGIN frames before the detected start: a cue lying over the
        # cue ball's spot after the strike hides that it left, and the tracker then tells when
        # the first ball moved (the shot's start is refined to that). The overrun of a shot
        # cut at the limit goes on from the state carried on the frame of the cut.
        # (a follow-through arm can lie over the cue ball's spot for most of a second; never from
        # before the frame the table state was taken on: the balls were elsewhere then)
        lo = max(start - 1 - START_MARGIN, self._table_frame)
        frames = [frame] if continued else [f for f in self.preroll if f.index >= lo]
        if not frames:
            frames = [frame]
        at_start = next((f for f in frames if f.index >= start), frames[-1])
        self.shot = _Shot(start, wall_time(getattr(at_start, "t_monotonic", time.monotonic())),
                          int(frame.index))
        self.shots_started += 1
        self.invalidate_table()
        self._settle_sent = False
        self.tracker.start_shot(frames, start)
        self._set_state("shot")
        if continued:
            log.info("frame %d: the balls still move at the limit; followed on to where they stop, not stored", start)
            return
        self._publish("shot_start", {"start_frame": start})
        log.info("shot started at frame %d (confirmed at %d)", start, frame.index)

    def _end_shot(self, end: int, reason: str, frame: Any, declared: Optional[float] = None,
                  overrun: bool = False) -> None:
        shot = self.shot
        if shot is None:
            return
        end = max(end, shot.start_frame)
        end_t = next((f.t_monotonic for f in self.preroll if f.index == end), getattr(frame, "t_monotonic", time.monotonic()))
        if declared is None:
            # The end is decided on this frame: the shot ended (physically) when it was captured,
            # however long it then waited in the rings.
            declared = float(getattr(frame, "t_monotonic", None) or time.monotonic())
        meta = ShotMeta(shot.start_frame, end, shot.wall_start, wall_time(end_t), reason, self.source_url,
                        declared_monotonic=declared, free_roll_frames=shot.free_frames,
                        max_shot_s=float(self.cfg.shot.max_shot_s), overrun=overrun)
        # The next shot starts from where the balls are now: the tracker carries its state over,
        # checked on this frame (a ball crawling on after the end moved on since), and the frames
        # wait for it (as for a detection).
        self.invalidate_table()
        self.table_pending = self.table_generation
        self._request_still_since = None
        self._holding = True
        self._awaiting_carry = True
        self.tracker.end_shot(meta, frame)
        self.shot = None
        self._set_state("processing")
        if overrun:
            log.info("frames %d-%d, after a shot cut at the limit: the balls came to rest (%s); not stored",
                     shot.start_frame, end, reason)
            return
        self._publish("shot_end", {"start_frame": shot.start_frame, "end_frame": end, "reason": reason,
                                   "declared_at": round(wall_time(declared), 4)})
        log.info("shot ended at frame %d (%s), declared at %d; a ball rolled clear on %d frames running", end, reason,
                 frame.index if frame is not None else -1, shot.free_frames)

    def end_now(self, reason: str) -> bool:
        """End the shot in progress without waiting for a still table (camera lost, stop, end of
        stream); returns whether there was one. Frames still waiting for a table detection are
        processed first, and the shot frames the tracker has handled are decided on."""
        self.release_held()
        self._drain(block=True)
        if self.shot is None:
            self.detector.abort()
            return False
        last = self.shot.last_index
        since = self.detector.still_since_frame
        if self.detector.state == SETTLING and since is not None:
            last = max(self.shot.start_frame, since)
        overrun = self.detector.overrun
        self.detector.abort()
        self._end_shot(last, reason, self.preroll[-1] if self.preroll else None, overrun=overrun)
        self.invalidate_table()
        return True

    def _maybe_request_table(self, frame: Any) -> None:
        """Between shots: detect the table when there is no state (on a still table, or, with
        someone moving at it, on the median of the last frames), and confirm a carried state
        once the table is still."""
        if self.table_pending is not None or self.shot is not None:
            return
        if self.detector.state not in (IDLE, ARMED) or frame.index < self.next_table_frame:
            return
        still = self.detector.table_still
        frames = list(self.preroll)[::-1][::MEDIAN_STEP][:MEDIAN_FRAMES]
        if self.table_known:
            carried = self.last_table is not None and self.last_table.carried
            if still and (carried or self._confirm_due) and self._confirmed_generation != self.table_generation:
                self._confirmed_generation = self.table_generation   # confirmed on a still table
                self._confirm_due = False
            else:
                return
        elif not still:
            if self.detector.in_holdoff(int(frame.index)):
                return  # the picture is settling after a bump or switched lights
            # with someone at the table soon after (the next player leaning in), the median of
            # frames taken after the hold-off only (none of a shaking camera or of the old light)
            frames = [f for f in frames if f.index > self.detector.holdoff_until]
            if len(frames) < MEDIAN_FRAMES and self.frames_seen > 1:
                return
            self._confirm_due = True
            frame = self._median_frame(frame, frames)
        self.table_pending = self.table_generation
        # a result that comes back after frames stopped waiting is taken only if the table has
        # been still since this request's frame (never for a median of moving frames)
        self._request_still_since = self.detector.still_since_frame if still else -1
        self._holding = True
        self.tracker.request_table(frame, refind_baize=self.refind_requested, still=still)
        self.refind_requested = False

    @staticmethod
    def _median_frame(frame: Any, frames: List[Any]) -> Any:
        """``frame`` with the per-pixel median of ``frames`` as its picture: whatever moved
        through them (a player, an arm) is gone from it, what stayed (the balls) is there."""
        if len(frames) <= 1:
            return frame
        return type(frame)(int(frame.index), frame.t_monotonic, still_image([f.image for f in frames]))

    # -- results from the tracking thread ----------------------------------------------------------

    def on_result(self, result: Any) -> None:
        if isinstance(result, TableFound):
            self._awaiting_carry = False
            self._on_table(result)
            self.release_held()
        elif isinstance(result, TableFailed):
            self.table_pending = None
            if self._awaiting_carry:  # no state to carry (the shot was not tracked): detect at once
                self._awaiting_carry = False
                self.release_held()
                return
            self.table_failures += 1
            self.next_table_frame = self.last_index + max(1, int(round(self.cfg.shot.table_retry_s * self.fps)))
            if self.table_failures in (1, 5) or self.table_failures % 50 == 0:
                log.info("table not detected at frame %d (%s); retrying", result.frame_index, result.reason)
            self.release_held()
        elif isinstance(result, ShotSaved):
            lat = "" if result.latency_s is None else f", {result.latency_s * 1000:.0f} ms after the end"
            steps = ", ".join(f"{k[:-2]} {v * 1000:.0f}" for k, v in result.meta.timings.items() if v is not None)
            log.info("shot %s stored (frames %d-%d, %d balls, %d frames dropped%s%s)", result.shot_id,
                     result.meta.start_frame, result.meta.end_frame, result.n_balls, result.meta.frames_dropped, lat,
                     f"; ms after the end: {steps}" if steps else "")
            if self.status is not None:
                self.status.update(last_shot_id=result.shot_id, last_shot_time=result.meta.wall_end,
                                   last_error=None)
            if self.shot is None:
                self._set_state("idle" if self.detector.state == IDLE else "armed")
        elif isinstance(result, OverrunEnded):
            if self.shot is None:
                self._set_state("idle" if self.detector.state == IDLE else "armed")
        elif isinstance(result, HandMoved):
            self.hand_moves += 1
            log.info("frames %d-%d: a ball moved but none rolled on its own (moved by hand): no shot; "
                     "the table state is taken where the balls are", result.meta.start_frame, result.meta.end_frame)
            self._publish("hand_moved", {"start_frame": result.meta.start_frame, "end_frame": result.meta.end_frame})
            if self.shot is None:
                self._set_state("idle" if self.detector.state == IDLE else "armed")
        elif isinstance(result, ShotFailed):
            log.warning("shot not stored: %s", result.reason)
            if self.status is not None:
                self.status.update(last_error=("disk full: " if result.disk_full else "") + result.reason)
            self._publish("error", {"message": result.reason, "disk_full": result.disk_full})
            if self.shot is None:
                self._set_state("idle")

    def _on_table(self, state: TableFound) -> None:
        generation, self.table_pending = self.table_pending, None
        self.table_failures = 0
        self.last_table = state
        moved = float(abs(state.geometry.corners() - self.geom.corners()).max())
        if moved > CORNER_MOVE_PX:
            if self.geom.confidence > 0:
                log.warning("baize corners moved by %.1f px: the camera was moved; using the new baize", moved)
                self._publish("baize_moved", {"moved_px": round(moved, 1)})
            self.geom = state.geometry
            self.meter = MotionMeter(self.frame_size, self.geom,
                                     motion_params(self.cfg, self.modality.camera.px_per_mm(self.frame_size[0])))
        if self.status is not None:
            self.status.update(baize_confidence=round(float(state.geometry.confidence), 3))
        late = self._holding is False and self._request_still_since != self.detector.still_since_frame
        if (generation != self.table_generation or self.shot is not None or self.detector.state not in (IDLE, ARMED)
                or late):
            # The table changed while it was being detected (or, frames having gone on without
            # the detection, something moved since its frame): take it again.
            return
        cues = cue_ids(self.modality)
        balls = [SettledBall(x, y, r, bid in cues) for bid, _, x, y, r in state.balls]
        n = self.meter.set_reference(state.image, balls)
        self._table_frame = int(state.frame_index)
        self.table_known = True
        self.detector.accept_table()
        log.info("table state at frame %d: %d balls (%d comparable), detected in %.0f ms", state.frame_index,
                 len(balls), n, state.seconds * 1000)
        self._publish("table", {"frame": state.frame_index, "n_balls": len(balls)})
