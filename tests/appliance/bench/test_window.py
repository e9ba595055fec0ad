"""The slow peers' window: cutting tracks, the window's frames, and run_methods' window rows."""
import numpy as np
import pytest

from appliance.bench import report
from appliance.bench.accuracy import CIRCLE, MOLT, run_methods, score, strike_window, window_track
from molt_core.shot import BallTrack, ShotTrack


def track(bid, frames, xy):
    n = len(frames)
    return BallTrack(bid, "red", 10.0, np.asarray(frames), np.asarray(xy, float), np.asarray(xy, float) / 2,
                     np.arange(n, dtype=float), np.arange(n) % 2 == 1)


def shot(balls, start=None):
    extra = {} if start is None else {"start_frame": start}
    return ShotTrack("snooker", 30.0, (640, 480), 10, np.zeros((4, 2)), (3569.0, 1778.0), balls, extra)


def test_window_track_keeps_the_frames_inside_with_every_field():
    s = shot([track("a", range(10), [[i, 2 * i] for i in range(10)]), track("b", [0, 1, 8], [[5, 5]] * 3)])
    w = window_track(s, 3, 7)
    a, b = w.balls
    assert list(a.frames) == [3, 4, 5, 6, 7] and a.xy_px[0].tolist() == [3.0, 6.0] and a.xy_mm[-1].tolist() == [3.5, 7.0]
    assert a.z_mm.tolist() == [3.0, 4.0, 5.0, 6.0, 7.0] and a.potted.tolist() == [True, False, True, False, True]
    assert len(b.frames) == 0 and b.xy_px.shape == (0, 2)     # a ball with no frame inside stays, empty
    assert w.n_frames == 5 and len(s.balls[0].frames) == 10   # the original is untouched
    with pytest.raises(ValueError, match=r"window \[5, 4\] is empty"):
        window_track(s, 5, 4)


def test_strike_window_starts_two_frames_before_the_strike_and_stops_at_the_end():
    assert strike_window(shot([], start=40), 126, 30) == (38, 67)
    assert strike_window(shot([], start=110), 126, 30) == (108, 125)   # cut at the last frame
    assert strike_window(shot([], start=1), 126, 30) == (0, 29)
    assert strike_window(shot([]), 126, 30) == (0, 29)                 # no start_frame: from 0
    assert strike_window(shot([], start=500), 126, 30) == (124, 125)   # at least two frames
    with pytest.raises(ValueError, match="window length 1 must be >= 2"):
        strike_window(shot([], start=10), 126, 1)


def test_window_scores_see_only_the_window():
    truth = shot([track("a", range(10), [[100 + 10 * i, 100] for i in range(10)])], start=3)
    # the prediction is right on frames 0-5 and 40 px off after: cut to 1-5 it is perfect
    xy = [[100 + 10 * i, 100 + (40 if i > 5 else 0)] for i in range(10)]
    pred = shot([track("p", range(10), xy)])
    whole = score(truth, pred)
    cut = score(window_track(truth, 1, 5), window_track(pred, 1, 5))
    assert whole["mota"] < 0.7 and cut["mota"] == 1.0 and cut["idf1"] == 1.0


@pytest.fixture(scope="module")
def carom_clip():
    from molt_core.sim import simulate_shot
    from molt_core.table import modality_preset
    m = modality_preset("carom")
    return m, simulate_shot(m, 0, tier="clean")


def test_run_methods_window_rows(carom_clip):
    """A peer run on the window alone scores there as its whole-clip run cut to the window
    (both start from the balls at rest); molt's window row is its whole run cut."""
    m, clip = carom_clip
    whole = run_methods(clip.frames, clip.truth, m, clip.fps, [MOLT, CIRCLE], window_frames=20)
    alone = run_methods(clip.frames, clip.truth, m, clip.fps, [CIRCLE], window_frames=20, window_only=[CIRCLE])
    lo, hi = strike_window(clip.truth, len(clip.frames), 20)
    assert lo > 0 and hi == lo + 19
    full_rows = [r for r in whole if "window" not in r]
    win = {r["method"]: r for r in whole if "window" in r}
    assert [r["method"] for r in full_rows] == [MOLT, CIRCLE] and set(win) == {MOLT, CIRCLE}
    assert all(r["window"] == [lo, hi] and r["whole_clip"] for r in win.values())
    assert [r for r in alone if "window" not in r] == []            # no whole-clip row for a window-only peer
    (w_alone,) = alone
    assert w_alone["window"] == [lo, hi] and w_alone["whole_clip"] is False and w_alone["fps"] > 0
    for k in ("idf1", "mota", "jaccard"):
        assert w_alone[k] == pytest.approx(win[CIRCLE][k], abs=0.02), k
    assert w_alone["motp_px"] == pytest.approx(win[CIRCLE]["motp_px"], abs=0.1)
    # the window has fewer targets than the whole clip
    assert win[MOLT]["targets"] < full_rows[0]["targets"]
    with pytest.raises(ValueError, match="window_only needs window_frames"):
        run_methods(clip.frames, clip.truth, m, clip.fps, [CIRCLE], window_only=[CIRCLE])


def test_slow_peers_are_compared_on_the_window():
    def row(method, idf1, window=None):
        r = {"clip": "c", "method": method, "tier": "hard", "modality": "carom", "idf1": idf1, "mota": 1.0,
             "motp_px": 0.3, "jaccard": 0.9, "id_switches": 0, "fps": 10.0}
        if window:
            r["window"] = window
        return r
    rows = [row("molt", 0.99), row("KCF", 0.5)]
    windows = [row("molt", 0.97, [10, 39]), row("TLD", 0.98, [10, 39]), row("KCF", 0.4, [10, 39])]
    t = {x["target"]: x for x in report.targets(rows, [], None, None, windows)}
    assert t["hard carom molt ahead of KCF"]["ok"] is True
    assert t["hard carom molt ahead of TLD (30-frame window)"]["ok"] is False
    assert t["hard carom molt ahead of TLD (30-frame window)"]["value"] == "behind on idf1"
    assert "hard carom molt ahead of KCF (30-frame window)" not in t   # fast peers: whole clips only
    assert "hard carom molt ahead of TLD" not in t
