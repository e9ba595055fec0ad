"""The tracking thread's reconstruction taken when the balls stop (before the end is declared)."""
import json
import time

from appliance.daemon.tracking import ShotSaved, TableFound, TrackingWorker, WarmedUp
from appliance.sources import Frame
from appliance.store import ShotStore
from appliance.store.record import ShotMeta
from molt_core.table import modality_preset
from tests.helpers.daemon_helpers import FakePipeline, draw, wait_for

MOD = modality_preset("carom")


def _frames(first, n, x0=300.0, dx=6.0):
    return [Frame(first + k, time.monotonic(), draw([(x0 + dx * k, 200.0), (500.0, 300.0)])) for k in range(n)]


def _worker(tmp_path, pipeline=FakePipeline):
    store = ShotStore(tmp_path / "state", min_free_bytes=0)
    w = TrackingWorker(pipeline, store, ring_frames=256, lossless=True)
    w.start()
    w.configure(MOD, 20.0, (640, 480))
    still = _frames(0, 1, dx=0.0)[0]
    w.request_table(still)
    assert isinstance(wait_for(lambda: None if w.results.empty() else w.results.get(), 10.0), TableFound)
    assert isinstance(_result_any(w), WarmedUp)   # the first table state is followed by a dry shot
    return w, store


def _result_any(w):
    return wait_for(lambda: None if w.results.empty() else w.results.get(), 20.0)


def _result(w):
    """The next result other than the boot's warm-up."""
    while True:
        res = wait_for(lambda: None if w.results.empty() else w.results.get(), 20.0)
        if not isinstance(res, WarmedUp):
            return res


def _track_frames(store, shot_id):
    rec = json.loads(store.file_path(shot_id, "shot.json").read_text())
    return [p["frame"] for p in rec["balls"][0]["track"]]


def test_the_reconstruction_taken_when_the_balls_stopped_is_the_shots(tmp_path):
    w, store = _worker(tmp_path)
    try:
        moving = _frames(10, 12)
        w.start_shot([Frame(9, time.monotonic(), moving[0].image)])
        for f in moving:
            w.feed(f)
        w.settling(21)                    # balls still from frame 21; nothing fed until the end
        assert wait_for(lambda: w.speculations == 1 and w.idle, 10.0)
        now = time.monotonic()
        w.end_shot(ShotMeta(9, 21, time.time() - 2, time.time(), declared_monotonic=now))
        res = _result(w)
        assert isinstance(res, ShotSaved)
        assert w.speculations_used == 1
        assert res.meta.timings["reconstructed_s"] is not None
        assert _track_frames(store, res.shot_id) == list(range(9, 22))
    finally:
        w.stop()
        w.join(5.0)
        store.close()


def test_motion_after_the_stop_makes_the_early_reconstruction_stale(tmp_path):
    w, store = _worker(tmp_path)
    try:
        moving = _frames(10, 12)
        w.start_shot([Frame(9, time.monotonic(), moving[0].image)])
        for f in moving[:6]:
            w.feed(f)
        w.settling(15)                    # looked still at 15, then the ball rolled on
        w.moving_again()
        for f in moving[6:]:
            w.feed(f)
        w.end_shot(ShotMeta(9, 21, time.time() - 2, time.time(), declared_monotonic=time.monotonic()))
        res = _result(w)
        assert isinstance(res, ShotSaved)
        assert w.speculations == 1 and w.speculations_used == 0
        assert _track_frames(store, res.shot_id) == list(range(9, 22))   # every frame, not the first six
    finally:
        w.stop()
        w.join(5.0)
        store.close()


class SlowFinish(FakePipeline):
    finishes = 0

    def finish(self, last_frame=None, first_frame=None):
        SlowFinish.finishes += 1
        time.sleep(0.3)
        return super().finish(last_frame, first_frame)


def test_stale_early_reconstructions_are_skipped_not_queued_before_the_end(tmp_path):
    # A ball hovering at the still threshold: "settling" then motion, six times over while the
    # finisher is busy with the first. Stale ones are skipped, so the end waits for one at most.
    w, store = _worker(tmp_path, SlowFinish)
    try:
        moving = _frames(10, 12)
        w.start_shot([Frame(9, time.monotonic(), moving[0].image)])
        w.feed(moving[0])
        for f in moving[1:7]:
            w.settling(int(f.index) - 1)
            w.moving_again()
            w.feed(f)
        for f in moving[7:]:
            w.feed(f)
        SlowFinish.finishes = 0
        w.end_shot(ShotMeta(9, 21, time.time() - 2, time.time(), declared_monotonic=time.monotonic()))
        res = _result(w)
        assert isinstance(res, ShotSaved) and w.speculations == 6 and w.speculations_used == 0
        # the speculation running when the end came, if any, and the end's own reconstruction
        assert SlowFinish.finishes <= 2
        assert _track_frames(store, res.shot_id) == list(range(9, 22))
    finally:
        w.stop()
        w.join(5.0)
        store.close()
