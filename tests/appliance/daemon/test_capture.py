"""Capture thread and bounded ring: drops and counts when behind, reopens a lost camera."""
import threading
import time
from collections import namedtuple

import numpy as np
import pytest

from appliance.daemon.capture import END_OF_STREAM, CaptureThread, FrameRing, check_frame_image
from appliance.state import Status

Frame = namedtuple("Frame", "index t_monotonic image")
IMG = np.zeros((32, 48, 3), np.uint8)


class FakeSource:
    """Yields frames; ``script`` items: a frame index, 'raise', 'none', or 'bad'."""

    def __init__(self, script, log):
        self.script = list(script)
        self.log = log
        self.closed = False

    def read(self):
        if not self.script:
            return None
        item = self.script.pop(0)
        if item == "raise":
            raise OSError("device unplugged")
        if item == "none":
            return None
        if item == "bad":
            return Frame(-1, time.monotonic(), np.zeros((32, 48), np.uint8))
        self.log.append(item)
        return Frame(item, time.monotonic(), IMG)

    def close(self):
        self.closed = True


def drain(ring, timeout=5.0):
    out = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        item = ring.get(timeout=0.2)
        if item is None:
            if ring.closed:
                break
            continue
        out.append(item)
        if item is END_OF_STREAM:
            break
    return out


def test_ring_drops_oldest_and_counts():
    r = FrameRing(3)
    for i in range(10):
        assert r.put(i)
    assert len(r) == 3 and r.dropped == 7 and r.put_count == 10
    assert [r.get(0), r.get(0), r.get(0)] == [7, 8, 9]
    assert r.get(timeout=0.01) is None


def test_ring_never_drops_control_items():
    r = FrameRing(2)
    r.put("start", droppable=False)
    for i in range(5):
        r.put(i)
    r.put("end", droppable=False)
    assert [r.get(0) for _ in range(4)] == ["start", 3, 4, "end"]
    assert r.dropped == 3


def test_ring_blocking_mode_waits_instead_of_dropping():
    r = FrameRing(2, block_when_full=True)
    got = []

    def produce():
        for i in range(20):
            r.put(i)
        r.put(END_OF_STREAM, droppable=False)

    t = threading.Thread(target=produce)
    t.start()
    while True:
        item = r.get(timeout=5)
        if item is END_OF_STREAM:
            break
        got.append(item)
    t.join(5)
    assert got == list(range(20)) and r.dropped == 0
    assert not r.put(99, timeout=0.0) or len(r) <= 2


def test_ring_close_wakes_getters_and_refuses_puts():
    r = FrameRing(2)
    r.put(1)
    r.close()
    assert not r.put(2)
    assert r.get(1) == 1
    assert r.get(1) is None


def test_ring_clear_keeps_control():
    r = FrameRing(4)
    r.put(1)
    r.put("c", droppable=False)
    r.put(2)
    assert r.clear() == 2
    assert r.get(0) == "c" and r.get(0) is None


def test_ring_capacity_checked():
    with pytest.raises(ValueError, match="capacity"):
        FrameRing(0)


def test_finite_source_ends_with_end_of_stream():
    log = []
    ring = FrameRing(100, block_when_full=True)
    cap = CaptureThread(lambda: FakeSource(range(30), log), ring, finite=True)
    cap.start()
    items = drain(ring)
    cap.join(5)
    assert [f.index for f in items[:-1]] == list(range(30)) and items[-1] is END_OF_STREAM
    assert cap.ended and cap.frames_read == 30


def test_a_slow_consumer_makes_capture_drop_not_wait():
    log = []
    ring = FrameRing(4)
    cap = CaptureThread(lambda: FakeSource(range(200), log), ring, finite=True)
    cap.start()
    cap.join(10)  # nobody consumes: capture must still get through every frame
    assert not cap.is_alive()
    assert len(log) == 200
    assert ring.dropped == 196
    items = drain(ring)
    assert [f.index for f in items[:-1]] == [196, 197, 198, 199]


def test_camera_missing_at_start_is_retried():
    attempts = []
    log = []
    status = Status()

    def opener():
        attempts.append(1)
        if len(attempts) < 3:
            raise OSError("/dev/video0: no such device")
        return FakeSource(range(5), log)

    ring = FrameRing(10, block_when_full=True)
    cap = CaptureThread(opener, ring, finite=True, status=status, backoff_initial_s=0.01, backoff_max_s=0.02)
    assert status.snapshot()["camera_connected"] is False
    cap.start()
    items = drain(ring)
    cap.join(5)
    assert len(attempts) == 3 and cap.open_failures == 2
    assert [f.index for f in items[:-1]] == list(range(5))


def test_unplugged_camera_is_reopened_and_status_follows():
    log = []
    sources = []
    status = Status()
    seen = []
    scripts = [[0, 1, 2, "raise"], [3, 4, "none"], [5, 6]]

    def opener():
        s = FakeSource(scripts.pop(0), log) if scripts else FakeSource([], log)
        sources.append(s)
        return s

    ring = FrameRing(10)
    cap = CaptureThread(opener, ring, finite=False, status=status, backoff_initial_s=0.01, backoff_max_s=0.02)
    orig = status.update

    def spy(**kw):
        if "camera_connected" in kw:
            seen.append(kw["camera_connected"])
        orig(**kw)

    status.update = spy
    cap.start()
    frames = []
    deadline = time.monotonic() + 5
    while len(frames) < 7 and time.monotonic() < deadline:
        f = ring.get(timeout=0.1)
        if f is not None:
            frames.append(f.index)
    cap.stop()
    cap.join(5)
    assert frames == list(range(7))
    assert cap.reopens >= 2
    assert seen[:5] == [True, False, True, False, True]
    assert all(s.closed for s in sources)


def test_bad_frames_are_skipped_and_counted():
    log = []
    ring = FrameRing(10, block_when_full=True)
    cap = CaptureThread(lambda: FakeSource([0, "bad", 1, "bad", 2], log), ring, finite=True)
    cap.start()
    items = drain(ring)
    cap.join(5)
    assert [f.index for f in items[:-1]] == [0, 1, 2] and cap.bad_frames == 2


def test_stop_ends_a_blocked_capture():
    log = []
    ring = FrameRing(1, block_when_full=True)
    cap = CaptureThread(lambda: FakeSource(range(1000), log), ring, finite=True)
    cap.start()
    time.sleep(0.1)
    cap.stop()
    cap.join(5)
    assert not cap.is_alive()


def test_check_frame_image():
    assert check_frame_image(IMG) is None
    assert "numpy" in check_frame_image(None)
    assert "uint8" in check_frame_image(IMG.astype(np.float32))
    assert "too small" in check_frame_image(np.zeros((4, 4, 3), np.uint8))
