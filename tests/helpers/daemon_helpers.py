"""A drawn table, scripted sources and a fast stand-in pipeline for in-process daemon tests.

The stand-in pipeline finds the (white) balls by thresholding, so the daemon's own logic
(capture, detection, routing, the save, faults) is what the tests exercise, in well under a
second per session; the real pipeline runs in test_daemon_e2e.py.
"""
import socket
import threading
import time
from typing import List, Optional, Sequence, Tuple

import cv2
import numpy as np

from appliance.config import parse_config
from appliance.sources import Frame
from molt_core.geometry import BaizeGeometry
from molt_core.pipeline import TableState
from molt_core.shot import BallTrack, ShotTrack

W, H = 640, 480
CORNERS = ((40.0, 60.0), (600.0, 60.0), (600.0, 420.0), (40.0, 420.0))
GEOM = BaizeGeometry(CORNERS, (1854.0, 935.0), 0.9)
R = 8.0
BALLS = [(150.0, 240.0), (400.0, 200.0), (450.0, 320.0), (300.0, 120.0)]


def draw(balls: Sequence[Tuple[float, float]], gain: float = 1.0, size: Tuple[int, int] = (W, H),
         offset: Tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """The table with white balls; ``offset`` (px) shifts everything (a bumped camera)."""
    img = np.full((size[1], size[0], 3), (40, 40, 60), np.uint8)
    sx, sy = size[0] / W, size[1] / H
    dx, dy = offset
    cv2.fillConvexPoly(img, np.round((np.asarray(CORNERS) + (dx, dy)) * (sx, sy)).astype(np.int32), (51, 115, 13))
    for x, y in balls:
        cv2.circle(img, (int(round((x + dx) * sx * 16)), int(round((y + dy) * sy * 16))), int(R * sx * 16),
                   (235, 235, 235), -1, cv2.LINE_AA, 4)
    return np.clip(img.astype(np.float32) * gain, 0, 255).astype(np.uint8)


def session_script(shots: int = 2, still: int = 40, roll: int = 20, speed_px: float = 8.0) -> Tuple[list, list]:
    """Ball positions per frame and the true (start, end) of each shot: ball 0 rolls right."""
    balls = [list(b) for b in BALLS]
    frames, truth = [], []
    for _ in range(still):
        frames.append([tuple(b) for b in balls])
    for k in range(shots):
        start = len(frames)
        for i in range(roll):
            balls[0][0] += speed_px if k % 2 == 0 else -speed_px
            frames.append([tuple(b) for b in balls])
        truth.append((start, len(frames)))  # first frame with every ball still again
        for _ in range(still):
            frames.append([tuple(b) for b in balls])
    return frames, truth


class ScriptSource:
    """A finite source playing drawn frames; ``faults`` maps a frame index to 'raise' or an image."""

    finite = True

    def __init__(self, script: list, fps: float = 20.0, faults: Optional[dict] = None, start_index: int = 0,
                 pace_s: float = 0.0) -> None:
        self.script = script
        self.fps = fps
        self.frame_size = (W, H)
        self.faults = dict(faults or {})
        self.i = start_index
        self.pace_s = pace_s
        self.closed = False

    def read(self) -> Optional[Frame]:
        if self.closed or self.i >= len(self.script):
            return None
        i = self.i
        self.i += 1
        if self.pace_s:
            time.sleep(self.pace_s)
        fault = self.faults.pop(i, None)
        if isinstance(fault, str) and fault == "raise":
            raise OSError("camera unplugged")
        img = fault if isinstance(fault, np.ndarray) else draw(self.script[i])
        return Frame(i, time.monotonic(), img)

    def close(self) -> None:
        self.closed = True


def find_white(image: np.ndarray) -> List[Tuple[float, float]]:
    mask = (image.min(axis=2) > 180).astype(np.uint8)
    n, _, stats, cent = cv2.connectedComponentsWithStats(mask)
    return [tuple(cent[k]) for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] > 20]


class FakePipeline:
    """ShotPipeline's interface over find_white (ids by reading order of the first frame)."""

    instances: list = []

    def __init__(self, modality, fps, frame_size, corners_px=None):
        self.modality, self.fps, self.frame_size = modality, fps, tuple(frame_size)
        self.state: Optional[TableState] = None
        self.smoothed = None
        self.lens = None
        self.prepared = 0
        FakePipeline.instances.append(self)

    def prepare(self, image, geom=None):
        self.prepared += 1
        pts = find_white(image)
        if not pts:
            raise ValueError("TooFewBalls: no ball found")
        balls = tuple((f"white_{i}" if i else "white", "white", x, y, R) for i, (x, y) in enumerate(pts))
        green = (image[:, :, 1] > 90) & (image[:, :, 0] < 90)
        ys, xs = np.nonzero(green)
        x0, x1, y0, y1 = float(xs.min()), float(xs.max()), float(ys.min()), float(ys.max())
        geom = BaizeGeometry(((x0, y0), (x1, y0), (x1, y1), (x0, y1)), GEOM.size_mm, 0.9)
        self.state = TableState(geom, balls, "found")
        return self.state

    def start(self, image, index):
        self._ids = [b[0] for b in self.state.balls]
        self._pos = {b[0]: [(index, b[2], b[3])] for b in self.state.balls}
        self._last = index

    def feed(self, image, index):
        pts = find_white(image)
        for bid, track in self._pos.items():
            _, x, y = track[-1]
            if pts:
                d = [np.hypot(px - x, py - y) for px, py in pts]
                j = int(np.argmin(d))
                if d[j] < 40:
                    x, y = pts[j]
            track.append((index, x, y))
        self._last = index

    def ball_motions(self, lag):
        """ShotPipeline.ball_motions: each ball's speed over the last ``lag`` frames (radii a
        frame), its centre now and its radius."""
        speed, xy = [], []
        for bid in self._ids:
            track = self._pos[bid]
            a, b = track[max(0, len(track) - 1 - lag)], track[-1]
            speed.append(float(np.hypot(b[1] - a[1], b[2] - a[2])) / R / max(1, b[0] - a[0]))
            xy.append((b[1], b[2]))
        return np.array(speed), np.array(xy, float).reshape(-1, 2), np.full(len(speed), R), np.zeros(len(speed), bool)

    def table_now(self):
        balls = tuple((bid, "white", self._pos[bid][-1][1], self._pos[bid][-1][2], R) for bid in self._ids)
        return TableState(self.state.geom, balls, self.state.baize_source)

    def rolled_freely(self):
        return any(np.hypot(t[-1][1] - t[0][1], t[-1][2] - t[0][2]) > 2 * R for t in self._pos.values())

    def finish(self, last_frame=None, first_frame=None):
        balls = []
        for bid in self._ids:
            t = np.asarray([p for p in self._pos[bid] if (last_frame is None or p[0] <= last_frame)
                            and (first_frame is None or p[0] >= first_frame)])
            xy = t[:, 1:]
            balls.append(BallTrack(bid, "white", R, t[:, 0].astype(np.int64), xy, GEOM.px_to_mm(xy), np.zeros(len(t)),
                                   np.zeros(len(t), bool)))
        first = int(balls[0].frames[0])
        last = int(balls[0].frames[-1])
        return ShotTrack(self.modality.name, self.fps, self.frame_size, last - first + 1, GEOM.corners(),
                         GEOM.size_mm, balls, {"quality": {"confidence": 1.0}})


def make_config(tmp_path, **sections):
    data = {"store": {"state_dir": str(tmp_path / "state"), "min_free_bytes": 0},
            "http": {"host": "127.0.0.1"},
            "game": {"modality": "carom"},
            "source": {"url": "file:/nonexistent/scripted.avi", "stall_timeout_s": 0.5}}
    for k, v in sections.items():
        data.setdefault(k, {}).update(v)
    return parse_config(data, "test")


class NotifySocket:
    """A bound AF_UNIX datagram socket standing in for systemd's."""

    def __init__(self, path):
        self.path = str(path)
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self.sock.bind(self.path)
        self.sock.settimeout(0.05)
        self.messages: List[str] = []

    def poll(self) -> List[str]:
        while True:
            try:
                self.messages.append(self.sock.recv(65536).decode())
            except socket.timeout:
                return self.messages

    def lines(self) -> List[str]:
        self.poll()
        return [ln for m in self.messages for ln in m.split("\n")]

    def close(self):
        self.sock.close()


def run_in_thread(daemon):
    """Start daemon.run() on a thread; returns (thread, result list)."""
    result: list = []
    t = threading.Thread(target=lambda: result.append(daemon.run()), daemon=True)
    t.start()
    return t, result


def wait_for(pred, timeout=20.0, step=0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = pred()
        if v:
            return v
        time.sleep(step)
    return pred()
