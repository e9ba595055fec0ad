"""LiveTable: the on-demand frame source matches simulate_session and runs on."""
import numpy as np
import pytest

from molt_core.sim import simulate_session
from molt_core.sim.live import LiveTable


def test_finite_live_table_equals_the_session():
    ses = simulate_session("carom", 3, shots=2, tier="clean", frame_size=(160, 120))
    live = LiveTable("carom", 3, shots=2, tier="clean", frame_size=(160, 120))
    frames = list(live)
    assert len(frames) == len(ses.frames)
    assert all(np.array_equal(a, b) for a, b in zip(frames, ses.frames))
    assert live.next_frame() is None
    assert live.shot_frames == [(s.extra["start_frame"], s.extra["end_frame"]) for s in ses.shots]


def test_endless_table_keeps_producing_shots():
    live = LiveTable("blackball", 8, shots=None, tier="clean", frame_size=(96, 72), fps=10.0)
    for _ in range(700):
        f = live.next_frame()
        assert f is not None and f.shape == (72, 96, 3)
    assert len(live.shot_frames) >= 3
    starts = [s for s, _ in live.shot_frames]
    assert starts == sorted(starts)


def test_bad_shots_argument():
    with pytest.raises(ValueError, match="shots"):
        LiveTable("carom", 1, shots=0)


def test_club_live_table_equals_the_club_session():
    ses = simulate_session("snooker", 4, shots=2, tier="realistic", frame_size=(64, 48), fps=10.0, style="club")
    live = LiveTable("snooker", 4, shots=2, tier="realistic", frame_size=(64, 48), fps=10.0, style="club")
    frames = list(live)
    assert len(frames) == len(ses.frames)
    assert all(np.array_equal(a, b) for a, b in zip(frames, ses.frames))
    assert live.shot_frames == [(s.extra["start_frame"], s.extra["end_frame"]) for s in ses.shots]


def test_endless_club_table():
    live = LiveTable("carom", 2, shots=None, tier="realistic", frame_size=(64, 48), fps=5.0, style="club")
    for _ in range(400):
        assert live.next_frame() is not None
    assert len(live.shot_frames) >= 3
