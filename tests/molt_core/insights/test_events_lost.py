"""Events where the tracker lost a ball for a frame or two (what the independent renders show at
20 fps: a ball struck hard blurred out of its first frames of motion). Synthetic shots with exact
truth (tests/molt_core/insights_synth.py), the tracked samples then spoiled the way a tracker
spoils them; each test names the event and its frame."""
import dataclasses

import numpy as np
import pytest

from molt_core.insights import analyse_shot
from molt_core.insights.unexplained import _set_off_towards, unexplained_movers
from molt_core.table import modality_preset
from tests.helpers.insights_synth import aim, make_shot

PLACED = {"white": (594.0, 770.0), "object": (1032.0, 528.0)}


def _struck_far_and_fast(game: str, obj: str, third: str, third_at=(1500.0, 200.0), seen: float = 0.5):
    """The white struck at 7 m/s at ``obj`` half a metre away (the contact 1.3 frames after the
    strike at frame 6), ``obj`` then off two cushions; then the tracked white spoiled: held at
    rest on frames 7 and 8 (it did not see it leave), seen on frame 9 the fraction ``seen`` of the
    way from its rest to where it truly was. The start of the white's track then comes after ``obj``'s."""
    mod = modality_preset(game)
    placed = {"white": PLACED["white"], obj: PLACED["object"], third: third_at}
    d = aim(placed["white"], placed[obj], (1854.0, 150.0), 28.5)
    shot, truth = make_shot(mod, placed, "white", tuple(d * 7000.0), roll_ratio=0.2, noise_px=0.2, seed=3)
    geom = truth["geom"]
    balls = []
    for b in shot.balls:
        if b.id == "white":
            xy = b.xy_mm.copy()
            rest = xy[b.frames == 6][0]
            xy[(b.frames == 7) | (b.frames == 8)] = rest
            xy[b.frames == 9] = rest + seen * (xy[b.frames == 9] - rest)
            b = dataclasses.replace(b, xy_mm=xy, xy_px=geom.mm_to_px(xy))
        balls.append(b)
    return mod, dataclasses.replace(shot, balls=balls), truth


def _check_hit_and_cushions(events, truth, obj):
    tev = truth["events"]
    hit = next(e for e in tev if e["type"] == "collision")
    assert set(hit["balls"]) == {"white", obj} and hit["frame"] == 7   # the construction
    got = [e for e in events if e["type"] == "collision" and set(e["balls"]) == {"white", obj}]
    assert len(got) == 1 and abs(got[0]["frame"] - hit["frame"]) <= 2, (got, hit)
    cushions = [e for e in tev if e["type"] == "cushion" and e["balls"] == [obj]][:3]
    assert len(cushions) == 3
    for c in cushions:
        assert any(e["type"] == "cushion" and e["balls"] == [obj] and abs(e["frame"] - c["frame"]) <= 2
                   for e in events), (c, [e for e in events if obj in e["balls"]])


def test_a_striker_seen_late_still_strikes_and_hits_the_ball_it_set_off():
    """Carom (white and yellow may both be struck): the yellow's start comes first in the
    track, but the white, seen leaving late at the speed that reaches the yellow, is the
    striker; the hit is an event at its frame (before: the yellow was taken for the struck
    ball and the white's motion for one nothing explained, no collision)."""
    mod, shot, truth = _struck_far_and_fast("carom", "yellow", "red")
    _, events, summary = analyse_shot(shot, mod)
    assert summary["strike"]["ball"] == "white"
    assert summary["unexplained_motion"] == []
    _check_hit_and_cushions(events, truth, "yellow")


def test_a_ball_hit_by_a_cue_ball_seen_late_keeps_its_events():
    """Blackball: the red hit by the white the tracker saw leave late is no track that set off
    by itself: its collision and its cushions are events at their frames (before: it was named
    unexplained and made none)."""
    mod, shot, truth = _struck_far_and_fast("blackball", "red_1", "yellow_1", (300.0, 200.0))
    _, events, summary = analyse_shot(shot, mod)
    assert summary["strike"]["ball"] == "white"
    assert summary["unexplained_motion"] == []
    _check_hit_and_cushions(events, truth, "red_1")


def test_a_ball_a_moving_ball_was_heading_for_is_not_unexplained():
    """unexplained_movers alone (no collision found for it: used and events empty). The tracked
    white lags its ball by two frames (every position the true one of two frames before, from
    the strike on), so its path reaches the red's rest position only after the red has left. But the white left within two frames of the
    red, heading for it fast enough to get there: the red is explained (before: named). With
    the white's start two seconds later, or its first velocity reversed, _set_off_towards finds no
    such ball (the red still rolls to rest, which explains it on its own: see the last test)."""
    mod = modality_preset("blackball")
    placed = {"white": PLACED["white"], "red_1": PLACED["object"], "yellow_1": (300.0, 200.0)}
    d = aim(placed["white"], placed["red_1"], (1854.0, 150.0), 28.5)
    shot, truth = make_shot(mod, placed, "white", tuple(d * 7000.0), roll_ratio=0.2, noise_px=0.2, seed=3)
    balls = []
    for b in shot.balls:
        if b.id == "white":
            xy = b.xy_mm.copy()
            xy[8:] = b.xy_mm[6:-2]
            xy[6:8] = b.xy_mm[5]
            b = dataclasses.replace(b, xy_mm=xy, xy_px=truth["geom"].mm_to_px(xy))
        balls.append(b)
    motions, infos = {}, {}

    def keep(b, m, i):
        motions[b], infos[b] = m, i

    analyse_shot(dataclasses.replace(shot, balls=balls), mod, progress=keep)
    starts = {b: next(bd for bd in motions[b].boundaries if bd.label == "start") for b in ("white", "red_1")}
    assert abs(starts["white"].tau - starts["red_1"].tau) <= 2.0      # the two starts seen together
    assert unexplained_movers(motions, infos, "white", set(), [], 3.0) == []
    red = starts["red_1"]
    assert _set_off_towards(motions, infos, "red_1", red, set())
    white = motions["white"]
    late = dataclasses.replace(white, boundaries=[dataclasses.replace(starts["white"], tau=starts["white"].tau + 40.0)])
    assert not _set_off_towards({**motions, "white": late}, infos, "red_1", red, set())
    away = dataclasses.replace(white, boundaries=[dataclasses.replace(starts["white"], v_right=-starts["white"].v_right)])
    assert not _set_off_towards({**motions, "white": away}, infos, "red_1", red, set())


def test_a_ball_that_rolled_to_rest_keeps_its_events_when_its_hitter_was_never_seen():
    """The tracker never saw the white leave (held at rest for the whole shot): the red it hit
    starts with nothing near to explain it, but it moves as a ball does (slowing down, off a
    cushion, to rest on the cloth for the rest of the shot), so its cushions are events and it is
    not named unexplained (before: named, no events). The arm of
    test_insights.test_a_ball_nothing_set_moving_makes_no_events, which never stops, still is."""
    mod = modality_preset("blackball")
    placed = {"white": (500.0, 400.0), "red_1": (900.0, 600.0), "yellow_1": (1500.0, 200.0)}
    d = aim(placed["white"], placed["red_1"], (1854.0, 935.0), 28.5)
    shot, truth = make_shot(mod, placed, "white", tuple(d * 2500.0), roll_ratio=0.5, noise_px=0.3, seed=4)
    balls = []
    for b in shot.balls:
        if b.id == "white":
            xy = np.tile(b.xy_mm[0], (len(b.frames), 1))
            b = dataclasses.replace(b, xy_mm=xy, xy_px=truth["geom"].mm_to_px(xy))
        balls.append(b)
    _, events, summary = analyse_shot(dataclasses.replace(shot, balls=balls), mod)
    assert summary["unexplained_motion"] == []
    cushions = [e for e in truth["events"] if e["type"] == "cushion" and e["balls"] == ["red_1"]]
    assert cushions
    for c in cushions:
        assert any(e["type"] == "cushion" and e["balls"] == ["red_1"] and abs(e["frame"] - c["frame"]) <= 2
                   for e in events), (c, [e for e in events if "red_1" in e["balls"]])


def test_a_ball_knocked_into_a_cushion_while_unseen_gets_its_hit_and_its_cushion():
    """Snooker: the white at 6 m/s into a red 140 mm from the right cushion; the red is hit,
    meets the cushion and comes back within the frame the tracker marked it uncertain. Its
    first sample in motion is on its way back: the start is unseen (its rest kept, no join
    dragging it: ball_motion._unseen_starts), the hit is found with the red pushed into the
    cushion, and the cushion is an event at its frame (before: no cushion); both are marked
    inferred, which nothing is on the unspoiled shot."""
    mod = modality_preset("snooker")
    placed = {"white": (1200.0, 500.0), "red_1": (1580.0, 430.0), "pink": (400.0, 300.0)}
    d = aim(placed["white"], placed["red_1"], (1854.0, 350.0), 25.5)
    shot, truth = make_shot(mod, placed, "white", tuple(d * 6000.0), roll_ratio=0.3, noise_px=0.2, seed=2)
    tev = truth["events"]
    hit = next(e for e in tev if e["type"] == "collision")
    bounce = next(e for e in tev if e["type"] == "cushion")
    assert set(hit["balls"]) == {"white", "red_1"} and bounce["balls"] == ["red_1"]   # the construction
    assert bounce["t_s"] - hit["t_s"] < 1.0 / shot.fps
    unseen = int(np.floor(hit["t_s"] * shot.fps)) + 1
    spoiled = dataclasses.replace(shot, extra={"quality": {"uncertain_frames": {"red_1": [unseen]}}})
    _, events, _ = analyse_shot(spoiled, mod)
    got_hit = [e for e in events if e["type"] == "collision" and set(e["balls"]) == {"white", "red_1"}]
    assert len(got_hit) == 1 and abs(got_hit[0]["frame"] - hit["t_s"] * shot.fps) <= 2.0, got_hit
    got = [e for e in events if e["type"] == "cushion" and e["balls"] == ["red_1"]]
    assert got and abs(got[0]["frame"] - bounce["t_s"] * shot.fps) <= 2.0 and got[0]["cushion"] == "right", got
    # both made at a start no sample shows: they say so
    assert got_hit[0].get("inferred") is True and got[0].get("inferred") is True
    assert not any(e.get("inferred") for e in analyse_shot(shot, mod)[1] if e["type"] in ("collision", "cushion"))


@pytest.mark.parametrize("speed_mm_s, gap_mm", [(2500.0, 35.0), (2500.0, 45.0), (3500.0, 45.0)])
def test_a_ball_hit_into_a_near_cushion_and_back_within_a_frame_gets_the_cushion(speed_mm_s, gap_mm):
    """Carom: the yellow rests gap_mm from the bottom line; the white hits it down into the
    cushion, and it is back off the cushion before the next frame. Its first seen velocity is
    a fit across the hidden bounce, between the push and its reflection, and nearer the
    reflection: the cushion is an event at its frame (before: the push was taken as its way
    out and no cushion made)."""
    mod = modality_preset("carom")
    y = mod.table.width_mm - 28.5 - gap_mm
    placed = {"white": (900.0, y - 250.0), "yellow": (700.0, y), "red": (1500.0, 200.0)}
    d = aim(placed["white"], placed["yellow"], (600.0, 935.0), 28.5)
    shot, truth = make_shot(mod, placed, "white", tuple(d * speed_mm_s), roll_ratio=0.3, noise_px=0.3, seed=1)
    tev = truth["events"]
    hit = next(e for e in tev if e["type"] == "collision")
    bounce = next(e for e in tev if e["type"] == "cushion" and e["balls"] == ["yellow"])
    assert set(hit["balls"]) == {"white", "yellow"} and bounce["cushion"] == "bottom"
    assert bounce["t_s"] - hit["t_s"] < 1.0 / shot.fps                      # back within the frame
    _, events, _ = analyse_shot(shot, mod)
    assert any(e["type"] == "collision" and set(e["balls"]) == {"white", "yellow"}
               and abs(e["frame"] - hit["t_s"] * shot.fps) <= 2.0 for e in events)
    got = [e for e in events if e["type"] == "cushion" and e["balls"] == ["yellow"]]
    assert got and got[0]["cushion"] == "bottom" and abs(got[0]["frame"] - bounce["t_s"] * shot.fps) <= 2.0, got
