"""The shot detector: a pure state machine fed one small motion sample per frame.

No images, no clocks, no threads: ``ShotDetector.update(frame_index, sample)`` takes the numbers
``appliance.daemon.differencing.MotionMeter`` measures on a frame and returns the events that frame caused.
Its tests are lists of numbers.

States::

    idle ──(motion near the cue ball)──> armed ──(no motion near it for arm_hold)──> idle
      │                                    │
      └──────(a ball left its settled spot for start_frames frames)──> shot
    shot ──(motion below the low threshold)──> settling ──(motion above the high threshold)──> shot
    settling ──(still for still_time_s)──> idle   (event shot_end; then settled once still)
    shot ──(max_shot_s after the start)──> shot   (shot_end "max_duration", then a shot_start
                                                   "continued": the overrun)

A shot that lasts ``max_shot_s`` is ended there (``max_duration``: the store keeps it cut at the
limit). The balls have not stopped, so what follows is no new shot: the machine stays in the
shot as its overrun (``overrun`` True, event data ``continued`` / ``overrun``), which ends as a
shot does (and is cut again at the limit) but is never stored: its end only says where the balls
came to rest, the next table state.

What is not a shot:

- lights switched: a whole-frame brightness step (``brightness_change``) starts a hold-off during
  which nothing starts (event ``lights``). The balls did not move, so the caller keeps its
  settled state (the meter compensates the brightness) and takes a fresh one once the table is
  still (``needs_table_state``); starts are possible again as soon as the hold-off ends, because
  the player often walks in to strike before the table has been still for ``still_time_s``;
- an arm or a cue over the table: motion without any ball leaving its settled spot (the
  ``ball_moved`` figure compares each ball's disc with the settled state: an arm over a ball does
  not make the disc look like bare baize, a ball rolling away does);
- a bumped camera: most balls "leave" their spots in the same frame (``balls_moved_share``);
  event ``bumped``, then the baize must be re-found.

Frame bookkeeping: ``motion`` compares frame t with frame t - ``motion_lag_frames`` (a longer lag
sees slow balls), so the first still comparison at t means the balls stopped at t - lag; that is
the reported ``end_frame``: the first frame with every ball still again. ``start_frame`` is the
first frame of the run in which a ball had left its spot.
"""
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Deque, Dict, List, Optional, Tuple

IDLE = "idle"
ARMED = "armed"
SHOT = "shot"
SETTLING = "settling"
STATES = (IDLE, ARMED, SHOT, SETTLING)


@dataclass(frozen=True)
class MotionSample:
    """What the motion meter measured on one frame (all fractions in [0, 1]).

    motion: share of baize pixels that changed against frame t - lag (brightness-compensated).
    ball_moved: the largest share of a settled ball's disc that now looks like bare baize;
        None while no settled table state is known (then no shot can start).
    balls_moved_share: share of the settled balls whose disc is over ``ball_moved_threshold``.
    cue_motion: share of changed pixels near the cue ball(s) (arming only).
    brightness_change: |baize brightness / previous - 1| (median over the baize, so an arm
        does not move it and switched lights do).
    n_balls: how many settled balls ``balls_moved_share`` is over.
    ball_blob: the largest changed region inside the baize, away from its edge, shaped like a
        moving ball, in ball areas (0: none). Arms and cues reach in over the cushion; a ball
        rolling away from under the cue is a region of its own.
    ball_motion: during a shot, how fast the fastest tracked ball moved over the comparison lag,
        in ball radii a frame (``ShotPipeline.ball_motion``: balls hidden under an arm or gone
        down a pocket left out); None when the tracker gave no figure for this frame.
    ball_shares: each settled ball's share of its disc that looks like bare baize (ball_moved
        is their largest), or None: the start is walked back on the ball that moved, not on
        whichever ball's disc a player's shadow or cue happens to touch.
    roller_blob: as ball_blob, in the difference with the frame ``motion`` compares with (a ball
        rolling a few pixels a frame shows there); measured during shots only, else 0.
    picture_shift_px: how far the whole picture moved against the settled state's frame
        (source px; ``MotionMeter.picture_shift``), measured when a ball seems to have left its
        place, else 0: a knocked camera moves the rails and pockets too, a shot does not.
    """

    motion: float
    ball_moved: Optional[float] = None
    balls_moved_share: float = 0.0
    cue_motion: float = 0.0
    brightness_change: float = 0.0
    n_balls: int = 0
    ball_blob: float = 0.0
    ball_motion: Optional[float] = None
    ball_shares: Optional[Tuple[float, ...]] = None
    roller_blob: float = 0.0
    picture_shift_px: float = 0.0


@dataclass(frozen=True)
class ShotParams:
    """Thresholds (fractions) and durations (seconds, turned into frames with ``fps``)."""

    fps: float
    still_time_s: float = 1.0
    max_shot_s: float = 60.0
    motion_threshold: float = 0.0004
    still_hysteresis: float = 0.5
    motion_lag_frames: int = 3
    ball_moved_threshold: float = 0.3
    ball_moved_low: float = 0.08
    start_frames: int = 3
    start_window: int = 5
    blob_threshold: float = 0.5
    start_lookback_frames: int = 8
    bump_share: float = 0.6
    bump_min_balls: int = 3
    bump_shift_px: float = 2.0
    arm_threshold: float = 0.01
    arm_hold_s: float = 3.0
    lights_step: float = 0.06
    lights_holdoff_s: float = 1.0
    ball_still_radii: float = 0.04
    resume_frames: int = 6

    def __post_init__(self) -> None:
        checks = (
            ("fps", self.fps, 0.5, 1000.0), ("still_time_s", self.still_time_s, 0.05, 60.0),
            ("max_shot_s", self.max_shot_s, 0.5, 3600.0), ("motion_threshold", self.motion_threshold, 1e-7, 1.0),
            ("still_hysteresis", self.still_hysteresis, 0.05, 1.0), ("motion_lag_frames", self.motion_lag_frames, 1, 30),
            ("ball_moved_threshold", self.ball_moved_threshold, 0.01, 1.0), ("ball_moved_low", self.ball_moved_low, 0.0, 1.0),
            ("start_frames", self.start_frames, 1, 30), ("blob_threshold", self.blob_threshold, 0.01, 100.0),
            ("start_window", self.start_window, 1, 60), ("start_lookback_frames", self.start_lookback_frames, 0, 100),
            ("bump_share", self.bump_share, 0.0, 1.0), ("bump_min_balls", self.bump_min_balls, 1, 100),
            ("bump_shift_px", self.bump_shift_px, 0.1, 1000.0),
            ("arm_threshold", self.arm_threshold, 1e-6, 1.0), ("arm_hold_s", self.arm_hold_s, 0.0, 60.0),
            ("lights_step", self.lights_step, 1e-3, 10.0), ("lights_holdoff_s", self.lights_holdoff_s, 0.0, 60.0),
            ("ball_still_radii", self.ball_still_radii, 1e-4, 1.0), ("resume_frames", self.resume_frames, 1, 100),
        )
        for name, value, lo, hi in checks:
            if not (lo <= value <= hi):
                raise ValueError(f"ShotParams.{name}={value!r} must be in [{lo}, {hi}]")
        if self.start_window < self.start_frames:
            raise ValueError(f"ShotParams.start_window={self.start_window} must be >= start_frames={self.start_frames}")
        if self.ball_moved_low > self.ball_moved_threshold:
            raise ValueError(f"ShotParams.ball_moved_low={self.ball_moved_low} must not exceed "
                             f"ball_moved_threshold={self.ball_moved_threshold}")

    def frames(self, seconds: float) -> int:
        """A duration in seconds as a whole number of frames (at least 1)."""
        return max(1, int(round(seconds * self.fps)))


@dataclass(frozen=True)
class DetectorEvent:
    """Something a frame caused. kind: armed, disarmed, shot_start, shot_end, lights, bumped, settled.

    frame: the source frame index the event is about (start_frame for shot_start, end_frame
    for shot_end, the current frame otherwise). data: reason, n_balls_moved and the like.
    """

    kind: str
    frame: int
    data: Dict[str, Any] = field(default_factory=dict)


class ShotDetector:
    """Feed it ``update(frame_index, MotionSample)`` for every frame, in order.

    ``state`` is one of STATES; ``needs_table_state`` is True from boot and after every shot,
    lights change or bump until the next ``settled`` event (the caller then re-detects the balls
    and gives the meter a new reference). No shot starts between boot, a shot or a bump and the
    next ``settled`` event; after a lights change only the hold-off blocks starts.
    """

    def __init__(self, params: ShotParams) -> None:
        self.p = params
        self._still_frames = params.frames(params.still_time_s)
        self._max_frames = params.frames(params.max_shot_s)
        self._arm_frames = params.frames(params.arm_hold_s)
        self._holdoff_frames = params.frames(params.lights_holdoff_s) if params.lights_holdoff_s > 0 else 0
        self.reset()

    def reset(self) -> None:
        """Back to idle with no knowledge of the table (as at boot)."""
        self.state = IDLE
        self.start_frame: Optional[int] = None
        self.overrun = False  # the shot in progress is the motion after a cut at max_shot_s
        self.needs_table_state = True
        self._starts_blocked = True  # no start until the table settled (boot, after a shot or a bump)
        self._last_frame: Optional[int] = None
        self._moving = False
        self._balls_moving = False
        self._still_since: Optional[int] = None  # first frame of the current still run (comparison frame)
        self._still_count = 0
        self._still_last = -1
        self._holdoff_until = -1
        self._last_cue_motion = -10 ** 9
        # (frame, ball_moved or 1 for a rolling ball's region, per-ball shares or None)
        self._history: Deque[Tuple[int, float, Optional[Tuple[float, ...]]]] = deque(maxlen=max(self.p.start_lookback_frames, self.p.start_window) + 1)
        # (frame, evidence of a ball gone, share of the settled balls gone)
        self._evidence: Deque[Tuple[int, bool, float]] = deque(maxlen=self.p.start_window)
        # picture_shift_px of those frames: a knocked camera stays moved on every frame of
        # evidence, a player moving over the table pulls the correlation about for a frame
        self._shifts: Deque[float] = deque(maxlen=self.p.start_window)
        self._above = 0

    # -- helpers -------------------------------------------------------------------------------

    def _classify_still(self, motion: float, hi: Optional[float] = None) -> bool:
        """True when the table counts as still this frame (with hysteresis); ``hi``: the
        threshold ``motion`` is judged by (default the whole-baize motion_threshold)."""
        hi = self.p.motion_threshold if hi is None else hi
        lo = hi * self.p.still_hysteresis
        if self._moving:
            if motion < lo:
                self._moving = False
        elif motion > hi:
            self._moving = True
        return not self._moving

    def _classify_balls_still(self, ball_motion: float) -> bool:
        """True when every tracked ball counts as still this frame (with hysteresis)."""
        hi = self.p.ball_still_radii
        if self._balls_moving:
            if ball_motion < hi * self.p.still_hysteresis:
                self._balls_moving = False
        elif ball_motion > hi:
            self._balls_moving = True
        return not self._balls_moving

    def _track_still(self, frame: int, still: bool) -> None:
        """Counts source frames, not calls: frames the caller never saw (dropped when the box
        fell behind) between two still ones count as still, so a drop neither breaks a still
        run nor makes it last longer in time."""
        if still:
            if self._still_since is None:
                self._still_since = frame
                self._still_count = 0
                self._still_last = frame - 1
            self._still_count += frame - self._still_last
            self._still_last = frame
        else:
            self._still_since = None
            self._still_count = 0

    def _still_for(self) -> int:
        """Frames the balls have been still for: the still run plus the comparison lag."""
        if self._still_since is None:
            return 0
        return self._still_count - 1 + self.p.motion_lag_frames

    # -- read-only views for the caller -------------------------------------------------------

    @property
    def table_still(self) -> bool:
        """Still for at least still_time_s (and not in a hold-off): a frame to detect the table on."""
        return self._still_for() >= self._still_frames and (self._last_frame or 0) > self._holdoff_until

    @property
    def still_since_frame(self) -> Optional[int]:
        """The first frame of the current still period (balls at rest from there), or None."""
        if self._still_since is None:
            return None
        return self._still_since - self.p.motion_lag_frames

    def in_holdoff(self, frame: int) -> bool:
        return frame <= self._holdoff_until

    @property
    def holdoff_until(self) -> int:
        """The last frame of the current (or last) hold-off after switched lights or a bump."""
        return self._holdoff_until

    def accept_table(self) -> None:
        """The caller has a table state for the next start (carried from the shot that just
        ended, or detected at power-on on the still parts of a few frames): starts are possible
        from the next frame, without waiting for the whole table to be still."""
        if self.state in (SHOT, SETTLING):
            return
        self.needs_table_state = False
        self._starts_blocked = False

    # -- the machine ---------------------------------------------------------------------------

    def update(self, frame: int, s: MotionSample) -> List[DetectorEvent]:
        """Advance by one frame; returns the events (often none) in the order they happened."""
        if self._last_frame is not None and frame <= self._last_frame:
            raise ValueError(f"frame index {frame} is not after the previous one ({self._last_frame})")
        self._last_frame = frame
        events: List[DetectorEvent] = []
        lights = s.brightness_change > self.p.lights_step
        if lights:
            # A brightness step also makes the lagged comparisons unreliable for a while.
            self._holdoff_until = frame + max(self._holdoff_frames, self.p.motion_lag_frames)
        in_holdoff = frame <= self._holdoff_until
        if self.state in (SHOT, SETTLING):
            events += self._update_shot(frame, s, in_holdoff)
        else:
            events += self._update_idle(frame, s, lights, in_holdoff)
        return events

    def _update_idle(self, frame: int, s: MotionSample, lights: bool, in_holdoff: bool) -> List[DetectorEvent]:
        events: List[DetectorEvent] = []
        if lights:
            events.append(DetectorEvent("lights", frame, {"brightness_change": float(s.brightness_change)}))
            self.needs_table_state = True
            self._history.clear()
            self._evidence.clear()
            self._shifts.clear()
            self._above = 0
        # Stillness (for the settled event) counts only outside the hold-off.
        self._track_still(frame, (not in_holdoff) and self._classify_still(s.motion))
        if s.cue_motion > self.p.arm_threshold and not in_holdoff:
            self._last_cue_motion = frame
            if self.state == IDLE:
                self.state = ARMED
                events.append(DetectorEvent("armed", frame))
        elif self.state == ARMED and frame - self._last_cue_motion >= self._arm_frames:
            self.state = IDLE
            events.append(DetectorEvent("disarmed", frame))

        if s.ball_moved is None or in_holdoff or self._starts_blocked:
            self._history.clear()
            self._evidence.clear()
            self._shifts.clear()
            self._above = 0
        else:
            blob = s.ball_blob >= self.p.blob_threshold
            evidence = s.ball_moved > self.p.ball_moved_threshold or blob
            self._history.append((frame, float(s.ball_moved) if not blob else 1.0, s.ball_shares))
            self._evidence.append((frame, evidence, float(s.balls_moved_share)))
            self._shifts.append(float(s.picture_shift_px))
            # start_frames frames with a ball gone (or rolling) among the last start_window:
            # a cue following the ball through hides it now and then.
            self._above = sum(1 for _, e, _ in self._evidence if e) if evidence else 0
            if self._above >= self.p.start_frames:
                # A bumped camera moves every ball at once, from the first frame of evidence on;
                # a break scatters a rack as many balls, but the cue ball left its place first.
                # Either way the whole picture moved: with three balls, a cue ball leaving and the
                # player's arm over another bare two thirds of the discs at once, the rails unmoved.
                first_share = next(sh for _, e, sh in self._evidence if e)
                shift = min(sh for sh, (_, e, _) in zip(self._shifts, self._evidence) if e)
                if ((s.balls_moved_share >= self.p.bump_share and s.n_balls >= self.p.bump_min_balls
                        and s.ball_moved > self.p.ball_moved_threshold and first_share >= 0.5 * self.p.bump_share
                        and shift >= 0.5 * self.p.bump_shift_px)
                        or shift >= self.p.bump_shift_px):
                    events.append(DetectorEvent("bumped", frame, {"balls_moved_share": float(s.balls_moved_share)}))
                    self.needs_table_state = True
                    self._starts_blocked = True
                    self._holdoff_until = frame + self._holdoff_frames
                    self._history.clear()
                    self._evidence.clear()
                    self._shifts.clear()
                    self._above = 0
                    self._track_still(frame, False)
                    return events
                start = self._walk_back(next(f for f, e, _ in self._evidence if e))
                self.state = SHOT
                self.start_frame = start
                self.needs_table_state = True
                self._starts_blocked = True
                self._moving = True
                self._balls_moving = True
                self._track_still(frame, False)
                self._history.clear()
                self._evidence.clear()
                self._shifts.clear()
                self._above = 0
                events.append(DetectorEvent("shot_start", start, {"confirmed_frame": frame}))
                return events

        if self.needs_table_state and self._still_for() >= self._still_frames and not in_holdoff:
            self.needs_table_state = False
            self._starts_blocked = False
            events.append(DetectorEvent("settled", frame))
        return events

    def _walk_back(self, first: int) -> int:
        """``first`` or earlier: the first frame of the run up to it with ball_moved above the low
        threshold (the history holds consecutive calls: a dropped frame does not end the run).
        With per-ball shares, the run is that of the balls already gone on the first frame of
        evidence (not of a ball whose disc a shadow or the cue happens to touch)."""
        shares = next((per for f, _, per in self._history if f == first), None)
        gone = [k for k, v in enumerate(shares) if v > self.p.ball_moved_threshold] if shares else []
        start = first
        for f, v, per in reversed([fv for fv in self._history if fv[0] < first]):
            if gone and per is not None and len(per) == len(shares):
                v = max(per[k] for k in gone)
            if v > self.p.ball_moved_low:
                start = f
            else:
                break
        return start

    def _update_shot(self, frame: int, s: MotionSample, in_holdoff: bool) -> List[DetectorEvent]:
        events: List[DetectorEvent] = []
        assert self.start_frame is not None
        if not in_holdoff:
            picture_still = self._classify_still(s.motion)
            fresh = self.overrun and frame - self.start_frame <= self.p.motion_lag_frames + 1
            if s.ball_motion is not None and not fresh:
                # (the overrun's tracker has no motion figures over its first lag frames)
                # The balls, not the picture: a player leaning in over still balls, a cue
                # addressing the next ball or someone walking past do not keep the shot going;
                # a ball rolling on its own (a ball-like region of change) does, even one the
                # tracker lost. A still picture is a still table, whatever the tracker says.
                rolling = s.ball_blob >= self.p.blob_threshold or s.roller_blob >= self.p.blob_threshold
                tracked_still = self._classify_balls_still(s.ball_motion)
                if self._still_since is not None and self._still_count >= self.p.resume_frames:
                    # Balls at rest this long do not set off by themselves: only a ball seen
                    # rolling clear of everything resumes the shot, not a tracker pulled along by
                    # an arm that leans in over a ball (a stun-screw's cue ball stops for a frame
                    # or two, not for resume_frames)
                    tracked_still = True
                still = picture_still or (tracked_still and not rolling)
            else:
                still = picture_still
            self._track_still(frame, still)
        elif self._still_since is not None:
            self._still_last = frame
        # In a hold-off the still run neither grows nor breaks.
        if self._still_since is not None and self.state == SHOT:
            self.state = SETTLING
        elif self._still_since is None and self.state == SETTLING:
            self.state = SHOT
        if self._still_since is not None and self._still_for() >= self._still_frames:
            end = max(self.start_frame + 1, self._still_since - self.p.motion_lag_frames)
            events.append(DetectorEvent("shot_end", end, {"reason": "still", "start_frame": self.start_frame,
                                                          "declared_frame": frame, "overrun": self.overrun}))
            self._to_idle()
        elif frame - self.start_frame >= self._max_frames:
            events.append(DetectorEvent("shot_end", frame, {"reason": "max_duration", "start_frame": self.start_frame,
                                                            "declared_frame": frame, "overrun": self.overrun}))
            # the balls have not stopped: the same motion goes on, followed to where they come
            # to rest (the next table state), never a shot of its own
            self.start_frame = frame
            self.overrun = True
            self._track_still(frame, False)  # the still run starts afresh with the tracker's
            events.append(DetectorEvent("shot_start", frame, {"confirmed_frame": frame, "continued": True}))
        return events

    def _to_idle(self) -> None:
        self.state = IDLE
        self.start_frame = None
        self.overrun = False
        self.needs_table_state = True
        self._starts_blocked = True
        self._history.clear()
        self._above = 0
        self._evidence.clear()
        self._shifts.clear()
        self._last_cue_motion = -10 ** 9

    def abort(self) -> Optional[int]:
        """End a shot in progress without a still table (camera lost, shutdown); returns its start."""
        start = self.start_frame if self.state in (SHOT, SETTLING) else None
        self._to_idle()
        self._still_since = None
        self._still_count = 0
        return start
