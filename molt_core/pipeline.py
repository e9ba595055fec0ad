"""The offline pipeline: frames of a shot in, every ball's path out (paper Procedures 1-7).

``ShotPipeline`` is driven by the caller, so the daemon can feed frames as they arrive and the
offline path can stream a file without holding it in memory:

1. ``prepare(still)``: the baize (``find_baize``, or manual corners) and the balls on it
   (``detect_balls`` + ``identify_balls``) on a still frame before the strike.
2. ``start(frame, index)``: the first frame of the shot; MOLT is reset with the detected balls
   (and, for a recording cut in mid-shot, which of them roll: ``rolling``).
3. ``feed(frame, index)``: every following frame, one MOLT step each.
4. ``finish()``: the ``ShotTrack`` (source pixels and table millimetres), with
   ``extra["quality"]``, and the insights (``extra["events"]``, ``extra["summary"]``) and the
   smoothed track (``self.smoothed``, what the X3D should replay) when ``molt_core.insights``
   is available.

With a lens model, every frame is undistorted before detection and tracking (the geometry and
millimetres live in undistorted pixels) and positions are mapped back, so the shot file keeps
source pixels. Table millimetres are the ball's contact point on the baize: the ball centre is
``radius_mm`` above the baize, so its ray through the homography lands slightly outward of the
contact point; that parallax is removed assuming the camera above the table's centre at
``modality.camera.height_mm``.

``track_frames`` is the whole offline path over an iterable of frames. No files, no logging
set-up, no threads here.
"""
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterable, Iterator, List, Optional, Tuple

import cv2
import numpy as np

from molt_core.baize import BaizeNotFound, find_baize
from molt_core.detect import DetectionParams, TooFewBalls, detect_balls, identify_balls
from molt_core.geometry import BaizeGeometry, LensModel, lens_or_none, order_corners
from molt_core.repeats import REPEAT_ROWS, fill_repeats, frame_repeats, picture_sample
from molt_core.shot import BallTrack, ShotTrack
from molt_core.shot_bounds import ShotBoundaries, TableState
from molt_core.table import Modality
from molt_core.tracker import MoltParams, MoltTracker

STILL_FRAMES = 5
BAIZE_LOOKAHEAD_S = 2.0      # how far into a clip to look for a baize hidden on the first frames
# A recording cut in mid-shot: a ball detected on the next frame within CUT_REACH radii of where
# it was on the first (and nearer it than to any other ball of its colour) has moved by that
# much; more than CUT_STILL radii is rolling (the detector's centres of a still ball on two
# frames of the real carom broadcast differ by 0.02 radii; the rolling yellow moved 0.9, the
# white 0.55; a red just hit on rendered carom seeds 1 and 2, 4.2-4.7, hence a reach of 8)
CUT_REACH = 8.0
# A shot started on one picture: up to this many frames showing it again are skipped before the
# tracker's first step (a camera at a third of the file's rate repeats twice); a picture that
# stays the same longer is a still noise-free scene, and is tracked
LEADING_REPEATS = 3
CUT_STILL = 0.1
# The safety net (molt_core.tracker.net): while a ball is lost, the whole table is detected every
# NET_EVERY frames and lost balls are placed on what no seen ball explains. Not on noise-free
# frames (clean renders: their tracks are left as they are) nor for the paper-faithful tracker.
NET_EVERY = 4


@dataclass(frozen=True)
class PipelineOptions:
    """How to run the pipeline.

    lens: the camera's lens model (any resolution: it is scaled to the frames), or None.
    corners_px: manual baize corners in source pixels (4 x (x, y), any order), overriding
    segmentation. paper_faithful: MOLT exactly as the paper describes it (every improvement off).
    seed: the tracker's random seed. detection: detection parameters (None: the defaults).
    tracker: MoltParams fields to override after scaling (e.g. ``{"alpha": 0.6}``), or None.
    still_frames: how many leading frames ``track_frames`` takes the median of for detection.
    insights: run ``molt_core.insights.analyse_shot`` in ``finish()`` when it is available.
    safety_net: the global detection that finds lost balls again (NET_EVERY).
    """

    lens: Optional[LensModel] = None
    corners_px: Optional[Tuple[Tuple[float, float], ...]] = None
    paper_faithful: bool = False
    seed: int = 0
    detection: Optional[DetectionParams] = None
    tracker: Optional[Tuple[Tuple[str, Any], ...]] = None
    still_frames: int = STILL_FRAMES
    insights: bool = True
    safety_net: bool = True

    def __post_init__(self) -> None:
        if self.corners_px is not None and np.asarray(self.corners_px, dtype=np.float64).shape != (4, 2):
            raise ValueError(f"PipelineOptions.corners_px must be four (x, y) pairs, got {self.corners_px!r}")
        if not (1 <= self.still_frames <= 100):
            raise ValueError(f"PipelineOptions.still_frames={self.still_frames} must be in [1, 100]")
        if not (0 <= self.seed <= 2 ** 31 - 1):
            raise ValueError(f"PipelineOptions.seed={self.seed} must be in [0, 2**31 - 1]")


class ShotPipeline(ShotBoundaries):
    """One shot through detection and MOLT; see the module docstring for the call order.
    While a shot is tracked, ``ShotBoundaries`` (molt_core.shot_bounds) tells whether the balls
    still roll, where they are, and when the first one left its place.

    modality: the game. fps: the source's frame rate (Hz). frame_size: (w, h) of the source
    frames. Frames are (h, w, 3) uint8 BGR arrays of that size.
    """

    def __init__(self, modality: Modality, fps: float, frame_size: Tuple[int, int],
                 options: Optional[PipelineOptions] = None) -> None:
        if not (0.1 <= float(fps) <= 1000.0):
            raise ValueError(f"fps={fps} must be in [0.1, 1000]")
        w, h = int(frame_size[0]), int(frame_size[1])
        if w < 16 or h < 16:
            raise ValueError(f"frame_size={frame_size} must be at least 16x16")
        self.modality = modality
        self.fps = float(fps)
        self.frame_size = (w, h)
        self.options = options or PipelineOptions()
        self.lens = lens_or_none(self.options.lens, self.frame_size)
        self._maps = None
        if self.lens is not None:
            k = self.lens.k()
            self._maps = cv2.initUndistortRectifyMap(k, self.lens.d(), None, k, self.frame_size, cv2.CV_16SC2)
        self.state: Optional[TableState] = None
        self.smoothed: Optional[ShotTrack] = None
        self._tracker: Optional[MoltTracker] = None
        self._first: Optional[int] = None
        self._last: Optional[int] = None
        self._params: Optional[MoltParams] = None
        self._picture_start = True
        self._previous: Optional[np.ndarray] = None    # the last frame fed (picture_sample), to tell repeats
        self._repeats: List[int] = []                   # frame indices that repeated the picture before
        self._net_last = -NET_EVERY                     # the frame of the safety net's last detection
        self.net_placed: List[Tuple[int, str, float, float]] = []   # (frame, ball id, x, y) it placed
        self.net_checks = 0                             # global detections it ran

    # --- frames ----------------------------------------------------------------------------

    def _work(self, frame: np.ndarray) -> np.ndarray:
        img = np.asarray(frame)
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"frames must be (h, w, 3) uint8 BGR, got {img.shape} {img.dtype}")
        if (img.shape[1], img.shape[0]) != self.frame_size:
            raise ValueError(f"frame is {img.shape[1]}x{img.shape[0]}, the pipeline was built for "
                             f"{self.frame_size[0]}x{self.frame_size[1]}")
        if self._maps is None:
            return np.ascontiguousarray(img)
        return cv2.remap(img, self._maps[0], self._maps[1], cv2.INTER_LINEAR)

    def _to_source(self, xy: np.ndarray) -> np.ndarray:
        return xy if self.lens is None else self.lens.distort_points(xy)

    # --- the four steps --------------------------------------------------------------------

    def find_geometry(self, frame: np.ndarray) -> BaizeGeometry:
        """The baize on one source frame (undistorted first): manual corners if given, else
        ``find_baize`` at the scale the camera implies. Raises BaizeNotFound."""
        return self._geometry(self._work(frame))[0]

    def _geometry(self, img: np.ndarray) -> Tuple[BaizeGeometry, str]:
        table = self.modality.table
        size_mm = (table.length_mm, table.width_mm)
        if self.options.corners_px is not None:
            c = np.asarray(self.options.corners_px, dtype=np.float64).reshape(4, 2)
            if self.lens is not None:
                c = self.lens.undistort_points(c)
            return BaizeGeometry(tuple(map(tuple, order_corners(c).tolist())), size_mm, 1.0), "manual"
        expected = self.modality.camera.px_per_mm(self.frame_size[0])
        return find_baize(img, size_mm, expected_px_per_mm=expected, camera_height_mm=self.modality.camera.height_mm,
                          cushion_height_mm=table.cushion_height_mm), "found"

    def prepare(self, still_frame: np.ndarray, geom: Optional[BaizeGeometry] = None) -> TableState:
        """Baize and balls on a still frame (before the strike). Raises BaizeNotFound when no
        baize is found, TooFewBalls when fewer balls than the modality allows are seen.

        geom: a baize already found (``find_geometry`` on another frame of the same camera),
        used instead of segmenting this frame."""
        img = self._work(still_frame)
        if geom is not None:
            source = "manual" if self.options.corners_px is not None else "found"
        else:
            geom, source = self._geometry(img)
        dets = detect_balls(img, geom, self.modality, params=self.options.detection or DetectionParams())
        ids = identify_balls(dets, self.modality)
        balls = tuple((bid, d.colour, float(d.x_px), float(d.y_px), float(d.radius_px)) for bid, d in ids)
        self.state = TableState(geom, balls, source)
        return self.state

    def tracker_params(self) -> MoltParams:
        """MOLT parameters for this table: the paper's or the shipped ones, scaled to the
        table's pixels per mm, with ``options.tracker`` overrides applied."""
        if self.state is None:
            raise RuntimeError("prepare() must be called before the tracker parameters are known")
        ppm = self.state.geom.px_per_mm()
        make = MoltParams.paper if self.options.paper_faithful else MoltParams.shipped
        try:
            params = make(self.modality, ppm, **dict(self.options.tracker or ()))
        except TypeError as exc:
            raise ValueError(f"tracker override: {exc}") from None
        return params

    def rolling(self, next_frame: np.ndarray, frames_apart: int = 1) -> Dict[str, Tuple[float, float]]:
        """{ball id: (vx, vy) px/frame} of the prepared balls that moved between the frame they
        were detected on and ``next_frame`` (``frames_apart`` source frames after it: more than
        one when the frames between repeated the picture): each found there by the detector
        within CUT_REACH radii a frame, of its colour, nearer it than any other ball of that
        colour, and moved over CUT_STILL radii. For a recording cut in mid-shot, where the
        balls were prepared on its first frame."""
        if self.state is None:
            raise RuntimeError("prepare() must be called before rolling()")
        if isinstance(frames_apart, bool) or not isinstance(frames_apart, (int, np.integer)) or frames_apart < 1:
            raise ValueError(f"frames_apart={frames_apart!r} must be an integer >= 1")
        k = int(frames_apart)
        img = self._work(next_frame)
        dets = detect_balls(img, self.state.geom, self.modality, params=self.options.detection or DetectionParams())
        out: Dict[str, Tuple[float, float]] = {}
        for bid, colour, x, y, r in self.state.balls:
            near = [(float(np.hypot(d.x_px - x, d.y_px - y)), d) for d in dets if d.colour == colour]
            near = [nd for nd in near if nd[0] <= CUT_REACH * r * k]
            if not near:
                continue
            dist, d = min(near, key=lambda nd: nd[0])
            mine = all(np.hypot(d.x_px - o[2], d.y_px - o[3]) > dist for o in self.state.balls
                       if o[0] != bid and o[1] == colour)
            if mine and dist > CUT_STILL * r:
                out[bid] = (float(d.x_px - x) / k, float(d.y_px - y) / k)
        return out

    def start(self, frame: np.ndarray, frame_index: int,
              moving: Optional[Dict[str, Tuple[float, float]]] = None, median: bool = False) -> None:
        """The first frame of the shot: reset MOLT on it with the prepared balls.

        moving: {ball id: (vx, vy) px/frame} of balls already rolling on it (``rolling``), or
        None (every ball at rest): see ``MoltTracker.reset``. median: the frame is the median
        of several (``track_stream``'s still), not one picture of the source: then the next
        frame cannot repeat it. One picture can be repeated by the next frames, and up to
        LEADING_REPEATS of them are not tracked again before the tracker's first step (it learns
        there whether the source is noisy, and a repeat looks noise-free)."""
        if self.state is None:
            raise RuntimeError("prepare() must be called before start()")
        self._params = self.tracker_params()
        self._tracker = MoltTracker(self._params, seed=self.options.seed)
        self._tracker.reset(self._work(frame), list(self.state.balls), self.state.geom, int(frame_index), moving)
        self._first = self._last = int(frame_index)
        self._tracked_cache = None
        self.smoothed = None
        self._previous = picture_sample(frame)
        self._repeats = []
        self._picture_start = not median
        self._net_last = -NET_EVERY
        self.net_placed = []
        self.net_checks = 0

    def feed(self, frame: np.ndarray, frame_index: int) -> None:
        """One frame after the start frame (indices increasing).

        A frame that repeats the picture before it (``molt_core.repeats``) is not tracked: once
        the tracker knows the source is noisy, such a frame's track is filled in at ``finish``
        between the pictures around it (the paper-faithful tracker tracks every frame)."""
        if self._tracker is None or self._last is None:
            raise RuntimeError("start() must be called before feed()")
        if int(frame_index) <= self._last:
            raise ValueError(f"frame_index {frame_index} must be greater than the last one ({self._last})")
        img = np.asarray(frame)
        noise_free = self._tracker.noise_free
        check = noise_free is False or (noise_free is None and self._picture_start
                                        and len(self._repeats) < LEADING_REPEATS)
        sample = img[::REPEAT_ROWS] if img.ndim == 3 else img
        if check and self._previous is not None and sample.shape == self._previous.shape \
                and img.dtype == np.uint8 and frame_repeats(sample, self._previous, REPEAT_ROWS):
            self._repeats.append(int(frame_index))
            self._last = int(frame_index)
            return
        work = self._work(frame)
        self._tracker.step(work, int(frame_index))
        self._last = int(frame_index)
        self._safety_net(work, int(frame_index))
        if self._tracker.noise_free is False:
            self._previous = picture_sample(img)
        else:
            self._previous = None

    def finish(self, last_frame: Optional[int] = None, first_frame: Optional[int] = None) -> ShotTrack:
        """The tracked shot (see the module docstring). last_frame: the shot's last frame when
        frames after it were tracked too (the balls had stopped there; the box tracks on for
        the still time that tells it so); first_frame: its first (the still frame before the
        strike) when tracking began earlier; None: every tracked frame."""
        if self._tracker is None or self.state is None or self._first is None or self._last is None:
            raise RuntimeError("start() must be called before finish()")
        geom = self.state.geom
        result = self._tracker.result()
        last = self._last if last_frame is None else max(self._first, min(self._last, int(last_frame)))
        first = self._first if first_frame is None else max(self._first, min(last, int(first_frame)))
        if last < self._last or first > self._first:
            result = {bid: _trimmed(tr, first, last) for bid, tr in result.items()}
        repeats = [r for r in self._repeats if first < r <= last]
        balls: List[BallTrack] = []
        radius_px = {b[0]: b[4] for b in self.state.balls}
        colours = {b[0]: b[1] for b in self.state.balls}
        for bid, _, _, _, _ in self.state.balls:
            tr = result[bid]
            frames, xy, z, potted, _ = fill_repeats(tr.frames, tr.xy_px, tr.z_mm, tr.potted, tr.uncertain,
                                                    repeats)
            mm = self._contact_mm(geom, xy, bid)
            balls.append(BallTrack(bid, colours[bid], radius_px[bid], frames, self._to_source(xy), mm, z, potted))
        corners_src = self._to_source(geom.corners())
        quality: Dict[str, Any] = dict(self._tracker.quality())
        if last < self._last or first > self._first:
            quality["uncertain_frames"] = {bid: [f for f in fs if first <= f <= last]
                                           for bid, fs in quality.get("uncertain_frames", {}).items()}
        quality.update({
            "baize_source": self.state.baize_source,
            "baize_confidence": float(geom.confidence),
            "balls_detected": len(self.state.balls),
            "balls_in_set": len(self.modality.balls),
            "px_per_mm": float(geom.px_per_mm()),
            "lens": self.lens is not None,
            "mm_approximate": self.lens is None,
            "paper_faithful": bool(self.options.paper_faithful),
            "seed": int(self.options.seed),
            "repeated_frames": list(repeats),
            "net_placed": len(self.net_placed),
            "net_checks": int(self.net_checks),
        })
        shot = ShotTrack(self.modality.name, self.fps, self.frame_size, last - first + 1, corners_src,
                         geom.size_mm, balls, {"quality": quality})
        if self.options.insights:
            self._insights(shot)
        return shot

    # --- helpers ---------------------------------------------------------------------------

    def _safety_net(self, work: np.ndarray, frame_index: int) -> None:
        """Every NET_EVERY frames while a ball is lost: detect the whole table, let the tracker
        place its lost balls on what it sees (``MoltTracker.recover``)."""
        tr = self._tracker
        if not self.options.safety_net or self.options.paper_faithful or tr is None or self.state is None \
                or tr.noise_free is not False or frame_index - self._net_last < NET_EVERY or not tr.lost():
            return
        self._net_last = frame_index
        self.net_checks += 1
        dets = detect_balls(work, self.state.geom, self.modality, params=self.options.detection or DetectionParams())
        placed = tr.recover(work, [(d.colour, d.x_px, d.y_px, d.colour_votes) for d in dets])
        self.net_placed += [(frame_index, bid, x, y) for bid, x, y in placed]

    def _contact_mm(self, geom: BaizeGeometry, xy_px: np.ndarray, ball_id: str) -> np.ndarray:
        """(N, 2) undistorted px of ball centres -> (N, 2) table mm of the contact points."""
        if len(xy_px) == 0:
            return np.zeros((0, 2))
        mm = geom.px_to_mm(xy_px)
        try:
            r = self.modality.ball(ball_id).radius_mm
        except KeyError:
            return mm
        h = self.modality.camera.height_mm
        nadir = np.array([self.modality.table.length_mm / 2.0, self.modality.table.width_mm / 2.0])
        return nadir + (mm - nadir) * ((h - r) / h)

    def _insights(self, shot: ShotTrack) -> None:
        try:
            from molt_core.insights import analyse_shot, mark_pots
        except ImportError:
            shot.extra["quality"]["insights"] = "unavailable"
            return
        smoothed, events, summary = analyse_shot(shot, self.modality)
        mark_uncertain_events(events, shot.extra["quality"].get("uncertain_frames") or {})
        shot.extra["events"] = events
        shot.extra["summary"] = summary
        # the shot's own states agree with its pots (the smoothed track already does)
        shot.balls = mark_pots(shot, events, self.modality).balls
        self.smoothed = smoothed


def _trimmed(tr: Any, first: int, last: int) -> Any:
    """A TrackArrays cut to frames ``first``..``last``."""
    from dataclasses import replace
    keep = (tr.frames >= first) & (tr.frames <= last)
    return replace(tr, frames=tr.frames[keep], xy_px=tr.xy_px[keep], z_mm=tr.z_mm[keep], potted=tr.potted[keep],
                   uncertain=tr.uncertain[keep])


EVENT_DOUBT_FRAMES = 2  # an event within this many frames of a ball's unseen frame is made from a guess


def mark_uncertain_events(events: List[Dict[str, Any]], uncertain_frames: Dict[str, List[int]]) -> None:
    """In place: ``"uncertain": True`` on each event one of whose balls was not seen (marked
    uncertain by the tracker) within EVENT_DOUBT_FRAMES frames of it, False on the others."""
    doubt = {bid: np.asarray(sorted(fr), dtype=np.int64) for bid, fr in uncertain_frames.items() if fr}
    for e in events:
        f = int(e.get("frame", -1))
        e["uncertain"] = False
        for bid in e.get("balls") or ():
            u = doubt.get(str(bid))
            if u is not None and len(u):
                k = int(np.searchsorted(u, f - EVENT_DOUBT_FRAMES))
                if k < len(u) and u[k] <= f + EVENT_DOUBT_FRAMES:
                    e["uncertain"] = True
                    break


def _image(frame: Any) -> np.ndarray:
    """A frame as given: an (h, w, 3) uint8 array, or anything with an ``image`` attribute."""
    return np.asarray(getattr(frame, "image", frame))


def still_image(frames: List[np.ndarray]) -> np.ndarray:
    """The per-pixel median of a few (h, w, 3) uint8 frames (sensor noise and flicker removed)."""
    if len(frames) == 1:
        return frames[0]
    return np.median(np.stack(frames), axis=0).astype(np.uint8)


def track_stream(frames: Iterable[Any], modality: Modality, fps: float, options: Optional[PipelineOptions] = None,
                 progress: Optional[Callable[[int], None]] = None) -> Tuple[ShotTrack, ShotPipeline]:
    """``track_frames`` returning the pipeline too (for ``smoothed`` and ``state``)."""
    opts = options or PipelineOptions()
    it = iter(frames)
    head: List[np.ndarray] = []
    for f in it:
        head.append(_image(f))
        if len(head) >= opts.still_frames:
            break
    if not head:
        raise ValueError("no frames to track")
    h, w = head[0].shape[:2]
    pipe = ShotPipeline(modality, fps, (w, h), opts)
    still = still_image(head)
    median = len(head) > 1
    ahead: List[np.ndarray] = []
    start = 0
    moving: Optional[Dict[str, Tuple[float, float]]] = None
    try:
        try:
            pipe.prepare(still)
        except TooFewBalls:
            if len(head) < 2:
                raise
            # a ball moving through the first frames is smeared out of their median: the
            # recording starts mid-shot; the first frame alone shows it
            pipe.prepare(head[0], geom=pipe.find_geometry(still))
            still, median = head[0], False
            # the next picture (a camera slower than its file shows the first one again)
            k = next((i for i in range(1, len(head)) if not frame_repeats(head[i], head[0])), None)
            moving = pipe.rolling(head[k], k) if k is not None else None
    except BaizeNotFound:
        # A player leaning over a cushion, or a camera still settling, can spoil the first
        # frames: look for the baize on the frames that follow (the camera does not move).
        found = _baize_ahead(pipe, head, it, ahead, max(int(round(BAIZE_LOOKAHEAD_S * fps)), 1))
        if found is None:
            raise
        k, geom = found
        try:
            pipe.prepare(still, geom=geom)
        except TooFewBalls:
            # The first frames show no usable table at all: the shot starts where it does.
            still, median = (head[k] if k < len(head) else ahead[k - len(head)]), False
            pipe.prepare(still, geom=geom)
            start = k
    frames_left: List[np.ndarray] = head + ahead
    head, ahead = [], []
    if start:
        frames_left = frames_left[start:]
        still, median = frames_left[0], False
    pipe.start(still, start, moving, median=median)
    done = start + 1
    if progress is not None:
        progress(done)

    def rest():
        frames_left.pop(0)
        while frames_left:
            yield frames_left.pop(0)
        for f in it:
            yield _image(f)

    for img in rest():
        pipe.feed(img, done)
        done += 1
        if progress is not None:
            progress(done)
    return pipe.finish(), pipe


def _baize_ahead(pipe: ShotPipeline, head: List[np.ndarray], it: Iterator[Any], ahead: List[np.ndarray],
                 limit: int) -> Optional[Tuple[int, BaizeGeometry]]:
    """(frame index, baize) on the first of the head frames or of up to ``limit`` further
    frames (read into ``ahead``, every third one tried) where it is found; None if nowhere."""
    def attempt(img: np.ndarray) -> Optional[BaizeGeometry]:
        try:
            return pipe.find_geometry(img)
        except BaizeNotFound:
            return None

    for k, img in enumerate(head):
        geom = attempt(img)
        if geom is not None:
            return k, geom
    for f in it:
        ahead.append(_image(f))
        if len(ahead) % 3 == 0:
            geom = attempt(ahead[-1])
            if geom is not None:
                return len(head) + len(ahead) - 1, geom
        if len(ahead) >= limit:
            break
    return None


def track_frames(frames: Iterable[Any], modality: Modality, fps: float, options: Optional[PipelineOptions] = None,
                 progress: Optional[Callable[[int], None]] = None) -> ShotTrack:
    """The offline path: detection on the median of the first ``options.still_frames`` frames,
    MOLT over every frame (frame 0 is the median still), the ShotTrack out. When the median
    shows fewer balls than the modality needs, the recording may start mid-shot (a ball rolling
    through those frames is smeared out of their median): detection looks at the first frame
    alone, the track starts on it, and the balls that moved from it to the second frame start
    the track rolling at that velocity (``ShotPipeline.rolling``), not locked at rest.

    frames: an iterable of (h, w, 3) uint8 BGR arrays (or objects with ``.image``), streamed
    (only the first frames are held, and up to BAIZE_LOOKAHEAD_S more when the baize is hidden
    on the first ones). progress: called with the number of frames done after each one.
    Raises ValueError on inconsistent frames (BaizeNotFound / TooFewBalls are ValueErrors too).
    """
    return track_stream(frames, modality, fps, options, progress)[0]
