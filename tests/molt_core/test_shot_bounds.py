"""ShotBoundaries.motion_onset on tracks made for it: when the stroke began, not when an arm
dragged a fit about."""
from types import SimpleNamespace

import numpy as np

from molt_core.shot_bounds import ShotBoundaries


class _Tracked(ShotBoundaries):
    def __init__(self, tracks):
        self._tracker, self.state, self._t = object(), object(), tracks

    def _tracked(self):
        return self._t


def _track(d_radii, radius_px=5.0, first=10):
    """A track moving along x by d_radii[k] ball radii from its first place at frame first + k."""
    d = np.asarray(d_radii, np.float64)
    xy = np.stack([100.0 + d * radius_px, np.full(len(d), 50.0)], axis=1)
    return SimpleNamespace(frames=np.arange(first, first + len(d)), xy_px=xy, radius_px=radius_px,
                           uncertain=np.zeros(len(d), bool))


STRUCK_AT = 21   # frame of the white's first step
WHITE = [0.0] * 11 + [0.6, 1.6, 2.9, 4.4, 6.0, 7.5, 9.0]
DRAGGED = [0.0, 1.2, 2.4, 3.6, 4.8, 5.2, 5.6, 6.2, 7.0, 7.7] + [7.7] * 8      # an arm takes a red's fit off and leaves it


def test_the_onset_is_the_cue_balls_when_a_red_was_dragged_off_before_the_stroke():
    b = _Tracked({"white": _track(WHITE), "red_6": _track(DRAGGED)})
    assert b.motion_onset() == 11                        # the dragged red's, the old answer
    assert b.motion_onset(movers=("white",)) == STRUCK_AT
    # no cue ball seen leaving: the other balls' onset stands
    assert _Tracked({"red_6": _track(DRAGGED)}).motion_onset(movers=("white",)) == 11

