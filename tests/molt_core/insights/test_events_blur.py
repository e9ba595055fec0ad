"""Cushion contacts of fast balls that the exposure blurs (what the independent renders show at
20 fps: each sample is the ball's centre averaged over a 0.036 s exposure). Synthetic shots with
exact truth (tests/helpers/insights_synth.py, ``exposure_s``); each test names the contact and
its frame, which the events must give within 2 frames."""
import numpy as np
import pytest

from molt_core.insights import analyse_shot
from molt_core.insights.cushions import blurred_bounce
from molt_core.table import modality_preset
from tests.helpers.insights_synth import aim, make_shot

EXPOSURE_S = 0.036   # the independent renders' hard tier
R = 28.5


def _cushions_found(events, truth_cushions, ball):
    """The true cushion contacts (of ``ball``) that no predicted cushion on the same line and
    within 2 frames matches."""
    return [c for c in truth_cushions
            if not any(e["type"] == "cushion" and e["balls"] == [ball] and e["cushion"] == c["cushion"]
                       and abs(e["frame"] - c["t_s"] * 20.0) <= 2.0 for e in events)]


@pytest.mark.parametrize("off_mm", [30.0, 45.0])
def test_a_blurred_bounce_in_a_corner_is_both_cushions_at_their_frames(off_mm):
    """Carom: the white at 6 m/s into the bottom-right corner, off_mm short of it along the
    right line: it meets the right line and the bottom one within a fifth of a frame. The sample
    over the corner averages the way in and the way out and sits 30-60 mm off both lines, and the
    pieces through it are short; the way in and the way out, carried to the lines, meet there
    (cushions.blurred_bounce): both cushions at their frames (before: neither; the first event
    of the white was the top cushion seven frames later)."""
    mod = modality_preset("carom")
    L, W = mod.table.length_mm, mod.table.width_mm
    start = np.array([1200.0, 400.0])
    d = np.array([L - R, W - R - off_mm]) - start
    d /= np.linalg.norm(d)
    placed = {"white": tuple(start), "yellow": (300.0, 200.0), "red": (300.0, 700.0)}
    shot, truth = make_shot(mod, placed, "white", tuple(d * 6000.0), roll_ratio=0.5, noise_px=0.3, seed=1,
                            exposure_s=EXPOSURE_S)
    corner = [e for e in truth["events"] if e["type"] == "cushion"][:2]
    assert [c["cushion"] for c in corner] == ["right", "bottom"]            # the construction
    assert corner[1]["t_s"] - corner[0]["t_s"] < 0.3 / shot.fps
    sample = shot.ball("white").xy_mm[int(round(corner[0]["t_s"] * shot.fps))]
    assert min(L - R - sample[0], W - R - sample[1]) > 25.0                  # blurred off both lines
    _, events, _ = analyse_shot(shot, mod)
    assert _cushions_found(events, corner, "white") == [], [e for e in events if e["type"] == "cushion"]


def test_the_blurred_reading_needs_the_way_in_and_out_to_meet_at_the_line():
    """cushions.blurred_bounce itself: on the blurred corner's boundaries it gives the right and
    the bottom line (each boundary next to the short pieces may give it; detect_events keeps one
    per line), each within half a frame of its contact; on a ball that only rolls across the
    table, nothing."""
    mod = modality_preset("carom")
    L, W = mod.table.length_mm, mod.table.width_mm
    start = np.array([1200.0, 400.0])
    d = np.array([L - R, W - R - 30.0]) - start
    d /= np.linalg.norm(d)
    placed = {"white": tuple(start), "yellow": (300.0, 200.0), "red": (300.0, 700.0)}
    shot, truth = make_shot(mod, placed, "white", tuple(d * 6000.0), roll_ratio=0.5, noise_px=0.3, seed=1,
                            exposure_s=EXPOSURE_S)
    motions = {}
    analyse_shot(shot, mod, progress=lambda b, m, i: motions.__setitem__(b, m))
    m = motions["white"]
    corner = [e for e in truth["events"] if e["type"] == "cushion"][:2]
    got = [x for b in range(len(m.boundaries)) for x in blurred_bounce(m, b, R, L, W, 0.6 * R)
           if abs(x[0] - corner[0]["t_s"] * shot.fps) <= 2.0]
    assert {k for _, k, _ in got} == {1, 2}, got                            # right and bottom
    for t, k, p in got:
        true_t = next(c["t_s"] for c in corner if c["cushion"] == ("right" if k == 1 else "bottom")) * shot.fps
        assert abs(t - true_t) <= 0.5
    # a slow ball rolling across the middle of the table: no boundary of it meets a line
    slow, _ = make_shot(mod, {"white": (600.0, 400.0), "yellow": (1500.0, 200.0)}, "white", (300.0, 100.0),
                        roll_ratio=1.0, noise_px=0.3, seed=2, exposure_s=EXPOSURE_S)
    motions.clear()
    analyse_shot(slow, mod, progress=lambda b, m, i: motions.__setitem__(b, m))
    m = motions["white"]
    assert all(blurred_bounce(m, b, R, L, W, 0.6 * R) == [] for b in range(len(m.boundaries)))


@pytest.mark.parametrize("gap_mm, speed_mm_s, exposure_s", [(80.0, 6500.0, EXPOSURE_S), (120.0, 5000.0, 0.0),
                                                          (120.0, 5000.0, EXPOSURE_S)])
def test_a_ball_pushed_far_into_a_cushion_and_back_within_a_frame_gets_its_hit_and_cushion(gap_mm, speed_mm_s,
                                                                                           exposure_s):
    """Carom: the yellow rests gap_mm from the left line; the white, 0.7 m away, hits it at
    5-6.5 m/s into the cushion, and it is back off the cushion before the next frame. Its first
    piece in motion is one or two samples long, a fit across the hidden bounce that points
    neither way; the piece after the jump that ends it is its way out (events._way_out): the
    hit and the cushion at their frames (before: the cushion missed in all three, the hit too
    in the first)."""
    mod = modality_preset("carom")
    y, x = 400.0, R + gap_mm
    placed = {"yellow": (x, y), "white": (x + 600.0, y - 400.0), "red": (1500.0, 800.0)}
    d = aim(placed["white"], placed["yellow"], (0.0, y + 60.0), R)
    shot, truth = make_shot(mod, placed, "white", tuple(d * speed_mm_s), roll_ratio=0.3, noise_px=0.3, seed=1,
                            exposure_s=exposure_s)
    tev = truth["events"]
    hit = next(e for e in tev if e["type"] == "collision")
    bounce = next(e for e in tev if e["type"] == "cushion" and e["balls"] == ["yellow"])
    assert set(hit["balls"]) == {"white", "yellow"} and bounce["cushion"] == "left"   # the construction
    assert bounce["t_s"] - hit["t_s"] < 1.0 / shot.fps
    _, events, _ = analyse_shot(shot, mod)
    assert any(e["type"] == "collision" and set(e["balls"]) == {"white", "yellow"}
               and abs(e["frame"] - hit["t_s"] * shot.fps) <= 2.0 for e in events), events
    assert _cushions_found(events, [bounce], "yellow") == [], [e for e in events if "yellow" in e["balls"]]


def test_a_ball_pushed_into_a_corner_leaves_along_the_push_reversed():
    """cushions.pushed_along: a ball resting 60 and 100 mm from the lines of the bottom-right
    corner, pushed into it, comes off both lines within the frame: its way out is the push
    reversed. That is the push's bounce, on the line the push reaches first (before: (False,
    None), the way out taken for no push at all: blackball_hard_shot01's yellow off the corner
    pocket's jaws went without its cushion on the tracker's track). Pushed the same way out in
    the open (no line within reach), or leaving along the push, no bounce."""
    from molt_core.insights.cushions import pushed_along
    from molt_core.insights.events import TableFrame

    table = TableFrame(1854.0, 935.0, np.zeros((0, 3)))
    rest = np.array([1854.0 - R - 60.0, 935.0 - R - 100.0])     # 60 mm from the right line, 100 from the bottom
    push = np.array([0.78, 0.62])
    assert pushed_along(-push * 150.0, push, rest, R, table, 17.0, travel=60.0) == (True, 1)   # right first
    rest_b = np.array([1854.0 - R - 100.0, 935.0 - R - 60.0])
    push_b = np.array([0.62, 0.78])
    assert pushed_along(-push_b * 150.0, push_b, rest_b, R, table, 17.0, travel=60.0) == (True, 2)  # bottom first
    assert pushed_along(-push * 150.0, push, np.array([900.0, 450.0]), R, table, 17.0, travel=60.0) == (False, None)
    assert pushed_along(push * 150.0, push, rest, R, table, 17.0, travel=60.0) == (True, None)
