"""The shipped tracker's pot back-dating (molt_core.tracker.cores.back_date_pots): a ball potted
from the frame its path entered the pocket mouth, sinking, and reported where it was last seen
in the mouth over the frames it was unseen."""
import numpy as np

from molt_core.tracker.cores import back_date_pots


def _column(rows):
    """(n_frames, 1, 6) block of x, y, z, potted, uncertain, in-mouth rows for one ball."""
    return np.array(rows, dtype=np.float64)[:, None, :]


def test_unseen_frames_before_the_pot_report_the_mouth_not_the_coasted_guess():
    # x, y, z, potted, uncertain, in-mouth: rolling down to the mouth at y 650, seen in it at frame
    # 3, unseen at 4 (the tracker coasted it off the cushion line back up to y 540), potted at 5
    data = _column([[630, 560, 0, 0, 0, 0],
                    [631, 590, 0, 0, 0, 0],
                    [631, 620, 0, 0, 0, 0],
                    [631, 650, 0, 0, 0, 1],
                    [630, 540, 0, 0, 1, 1],
                    [631, 650, -52, 1, 0, 1],
                    [631, 650, -52, 1, 0, 1]])
    back_date_pots(data)
    ball = data[:, 0]
    np.testing.assert_array_equal(ball[:, 3], [0, 0, 0, 1, 1, 1, 1])     # potted from the mouth on
    np.testing.assert_array_equal(ball[4, :2], [631, 650])               # not the coasted y 540
    np.testing.assert_array_equal(ball[3, :2], [631, 650])               # the seen sample as seen
    np.testing.assert_allclose(ball[3:6, 2], [-52 / 3, -104 / 3, -52])   # sinking over the run
    assert not ball[:, 4].any()                                         # a pot, not an uncertain ball


def test_a_ball_never_potted_is_left_alone():
    data = _column([[100, 100, 0, 0, 0, 0], [110, 100, 0, 0, 1, 0], [120, 100, 0, 0, 0, 1]])
    before = data.copy()
    back_date_pots(data)
    np.testing.assert_array_equal(data, before)
