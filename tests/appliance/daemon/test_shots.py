"""The shot detector's state machine, driven by lists of numbers."""
import pytest

from appliance.daemon.shots import ARMED, IDLE, SETTLING, SHOT, MotionSample, ShotDetector, ShotParams

FPS = 20.0
P = ShotParams(fps=FPS, still_time_s=1.0, motion_threshold=0.001, motion_lag_frames=3, lights_holdoff_s=1.0,
                   arm_hold_s=2.0)


def feed(det, rows, first_frame=0):
    """rows: (motion, ball_moved, balls_moved_share, cue_motion, brightness_change[, n_balls]) or a
    MotionSample per frame."""
    events = []
    states = []
    for i, row in enumerate(rows):
        if isinstance(row, MotionSample):
            events += det.update(first_frame + i, row)
            states.append(det.state)
            continue
        motion, moved, share, cue, bright = row[:5]
        n = row[5] if len(row) > 5 else 10
        events += det.update(first_frame + i, MotionSample(motion, moved, share, cue, bright, n))
        states.append(det.state)
    return events, states


def still(n, moved=0.0):
    return [(0.0, moved, 0.0, 0.0, 0.0)] * n


def kinds(events):
    return [(e.kind, e.frame) for e in events]


def test_boot_settles_after_still_time():
    det = ShotDetector(P)
    assert det.needs_table_state
    ev, _ = feed(det, still(40, moved=None))
    # still_for = run - 1 + lag >= 20 frames: at frame 17
    assert kinds(ev) == [("settled", 17)]
    assert not det.needs_table_state


def test_a_shot_start_and_end_frames():
    det = ShotDetector(P)
    rows = still(30)                                           # frames 0..29, settled at 17
    rows += [(0.02, 0.9, 0.1, 0.05, 0.0)] * 50                 # 30..79 cue ball gone, balls moving
    rows += [(0.0, 0.9, 0.1, 0.0, 0.0)] * 20                   # lagged diff still from 80: balls stopped at 77
    rows += [(0.0, None, 0.0, 0.0, 0.0)] * 20                  # the meter's reference is cleared after the shot
    ev, states = feed(det, rows)
    k = kinds(ev)
    assert ("settled", 17) in k
    assert ("shot_start", 30) in k
    # first still comparison at 80 with lag 3: every ball still from frame 77
    ends = [e for e in ev if e.kind == "shot_end"]
    assert len(ends) == 1 and ends[0].frame == 77 and ends[0].data["reason"] == "still"
    # declared once the balls have been still for 20 frames: 77 + 20 = 97
    assert ends[0].data["declared_frame"] == 97
    assert states[31] == ARMED and states[32] == SHOT and states[85] == SETTLING and states[98] == IDLE
    # after the shot, the table state is stale until it settles again (the next frame)
    assert k[-1] == ("settled", 98)


def test_start_walks_back_over_a_slow_beginning():
    det = ShotDetector(P)
    rows = still(25) + [(0.002, 0.1, 0.0, 0.0, 0.0), (0.002, 0.2, 0.0, 0.0, 0.0), (0.004, 0.4, 0.0, 0.0, 0.0),
                        (0.004, 0.7, 0.0, 0.0, 0.0), (0.004, 0.8, 0.0, 0.0, 0.0)]
    ev, _ = feed(det, rows)
    starts = [e for e in ev if e.kind == "shot_start"]
    assert [(s.frame, s.data["confirmed_frame"]) for s in starts] == [(25, 29)]


def test_a_ball_hidden_now_and_then_by_the_cue_still_starts_a_shot():
    det = ShotDetector(P)
    gone, hidden = (0.01, 0.9, 0.1, 0.0, 0.0), (0.01, 0.05, 0.0, 0.0, 0.0)
    ev, _ = feed(det, still(25) + [gone, hidden, gone, hidden, gone])
    assert [(e.kind, e.frame, e.data.get("confirmed_frame")) for e in ev][-1] == ("shot_start", 25, 29)


def test_a_rolling_ball_region_is_evidence_too():
    det = ShotDetector(P)
    rows = still(25) + [MotionSample(0.01, 0.0, 0.0, 0.0, 0.0, 10, ball_blob=2.0)] * 3
    ev = []
    for i, r in enumerate(rows):
        ev += det.update(i, r if isinstance(r, MotionSample) else MotionSample(*r[:5], n_balls=10))
    assert [(e.kind, e.frame) for e in ev][-1] == ("shot_start", 25)
    # a ball put down by hand is a region for two frames only: not a shot
    det = ShotDetector(P)
    rows = still(25) + [MotionSample(0.01, 0.0, 0.0, 0.0, 0.0, 10, ball_blob=2.0)] * 2 + still(30)
    ev = []
    for i, r in enumerate(rows):
        ev += det.update(i, r if isinstance(r, MotionSample) else MotionSample(*r[:5], n_balls=10))
    assert "shot_start" not in [e.kind for e in ev]


def test_a_single_frame_blip_is_not_a_shot():
    det = ShotDetector(P)
    rows = still(25) + [(0.01, 0.9, 0.1, 0.0, 0.0)] + still(30)
    ev, _ = feed(det, rows)
    assert "shot_start" not in [e.kind for e in ev]


def test_lights_switched_is_not_a_shot_and_retakes_the_table_state():
    det = ShotDetector(P)
    # the brightness step makes everything look changed for a few frames, even ball discs
    rows = still(25) + [(0.8, 0.9, 0.9, 0.8, 0.4)] + [(0.6, 0.5, 0.9, 0.5, 0.0)] * 3 + still(60)
    ev, states = feed(det, rows)
    k = kinds(ev)
    assert "shot_start" not in [e.kind for e in ev]
    assert ("lights", 25) in k
    settled = [f for kind, f in k if kind == "settled"]
    # once at boot, once again after the hold-off (20 frames) with a still table (20 frames)
    assert settled[0] == 17 and len(settled) == 2 and settled[1] >= 25 + 20
    assert all(s in (IDLE, ARMED) for s in states)


def test_after_lights_a_shot_may_start_once_the_hold_off_is_over():
    # The player walks in to strike before the table has been still for still_time_s after the
    # lights came back: the balls have not moved, so the old settled state still holds.
    det = ShotDetector(P)
    rows = still(25) + [(0.5, 0.2, 0.0, 0.0, 0.3)] + still(21)           # lights at 25, hold-off to 45
    rows += [(0.05, 0.0, 0.0, 0.08, 0.0)] * 5 + [(0.05, 0.9, 0.1, 0.08, 0.0)] * 5   # arm 47-51, strike 52
    ev, _ = feed(det, rows)
    k = kinds(ev)
    assert ("lights", 25) in k and k.count(("settled", 17)) == 1
    assert [e for e in k if e[0] == "settled"] == [("settled", 17)]     # never still long enough again
    assert [f for kind, f in k if kind == "shot_start"] == [52]
    # inside the hold-off the same evidence starts nothing
    det = ShotDetector(P)
    ev, _ = feed(det, still(25) + [(0.5, 0.2, 0.0, 0.0, 0.3)] + still(5) + [(0.05, 0.9, 0.1, 0.08, 0.0)] * 5)
    assert "shot_start" not in [e.kind for e in ev]


def test_lights_off_then_on_again_later():
    det = ShotDetector(P)
    rows = still(25) + [(0.5, 0.2, 0.0, 0.0, 0.5)] + still(40) + [(0.5, 0.2, 0.0, 0.0, 0.35)] + still(40)
    ev, _ = feed(det, rows)
    assert [e.kind for e in ev].count("lights") == 2
    assert "shot_start" not in [e.kind for e in ev]


def test_arm_over_the_table_arms_but_does_not_start():
    det = ShotDetector(P)
    rows = still(25) + [(0.05, 0.0, 0.0, 0.08, 0.0)] * 30 + still(60)
    ev, states = feed(det, rows)
    k = kinds(ev)
    assert ("armed", 25) in k
    assert "shot_start" not in [e.kind for e in ev]
    # disarmed arm_hold (40 frames) after the last motion near the cue ball (frame 54)
    assert ("disarmed", 94) in k
    assert states[30] == ARMED and states[-1] == IDLE


def test_arming_then_strike():
    det = ShotDetector(P)
    rows = still(25) + [(0.05, 0.0, 0.0, 0.08, 0.0)] * 20 + [(0.05, 0.8, 0.05, 0.08, 0.0)] * 10
    ev, _ = feed(det, rows)
    assert [e.kind for e in ev] == ["settled", "armed", "shot_start"]
    assert ev[-1].frame == 45


def test_bumped_camera_is_not_a_shot():
    det = ShotDetector(P)
    knocked = MotionSample(0.2, 0.9, 1.0, 0.3, 0.01, 12, picture_shift_px=1.5)
    rows = still(25) + [knocked] * 3 + still(60, moved=None)
    ev, _ = feed(det, rows)
    k = [e.kind for e in ev]
    assert "bumped" in k and "shot_start" not in k
    assert k.count("settled") == 2
    # every disc bare at once but the rails where they were (an arm and the cue ball leaving,
    # three balls): not the camera
    det = ShotDetector(P)
    ev, _ = feed(det, still(25) + [(0.2, 0.9, 0.67, 0.3, 0.01, 3)] * 3)
    assert "shot_start" in [e.kind for e in ev] and "bumped" not in [e.kind for e in ev]
    # with two balls "most balls moved" means nothing: that is a shot
    det = ShotDetector(P)
    ev, _ = feed(det, still(25) + [(0.2, 0.9, 1.0, 0.3, 0.01, 2)] * 3)
    assert "shot_start" in [e.kind for e in ev]


def test_a_new_reference_allows_the_next_shot():
    det = ShotDetector(P)
    shot = [(0.02, 0.9, 0.1, 0.0, 0.0)] * 10 + [(0.0, 0.9, 0.1, 0.0, 0.0)] * 20
    rows = still(25) + shot + still(10, moved=None) + still(10) + shot + still(30, moved=None)
    ev, _ = feed(det, rows)
    assert [e.kind for e in ev] == ["settled", "shot_start", "shot_end", "settled", "shot_start", "shot_end",
                                    "settled"]
    assert [e.frame for e in ev if e.kind == "shot_start"] == [25, 75]


def test_no_shot_without_a_table_state():
    det = ShotDetector(P)
    rows = [(0.0, None, 0.0, 0.0, 0.0)] * 25 + [(0.05, None, 0.0, 0.0, 0.0)] * 10
    ev, _ = feed(det, rows)
    assert "shot_start" not in [e.kind for e in ev]
    # and none before the first settled event even with a reference
    det = ShotDetector(P)
    ev, _ = feed(det, [(0.05, 0.9, 0.1, 0.0, 0.0)] * 10)
    assert ev == []


def test_hysteresis_keeps_a_slow_shot_going():
    det = ShotDetector(P)
    # motion hovers between the low (0.0005) and high (0.001) thresholds: still moving
    rows = still(25) + [(0.01, 0.9, 0.1, 0.0, 0.0)] * 5 + [(0.0007, 0.9, 0.1, 0.0, 0.0)] * 60 + still(30)
    ev, _ = feed(det, rows)
    ends = [e for e in ev if e.kind == "shot_end"]
    assert len(ends) == 1 and ends[0].frame == 25 + 65 - 3


def test_still_run_must_last_the_still_time():
    det = ShotDetector(P)
    pause = [(0.0, 0.9, 0.1, 0.0, 0.0)] * 10        # a short pause (ball nearly stops, then rolls on)
    moving = [(0.01, 0.9, 0.1, 0.0, 0.0)] * 10
    rows = still(25) + moving + pause + moving + still(30)
    ev, _ = feed(det, rows)
    ends = [e for e in ev if e.kind == "shot_end"]
    assert [e.frame for e in ends] == [25 + 30 - 3]


def test_lights_during_a_shot_do_not_end_or_extend_it():
    det = ShotDetector(P)
    moving = [(0.01, 0.9, 0.1, 0.0, 0.0)] * 20
    rows = still(25) + moving + [(0.0, 0.9, 0.1, 0.0, 0.0)] * 5 + [(0.9, 0.9, 0.9, 0.0, 0.5)] + \
        [(0.3, 0.9, 0.9, 0.0, 0.0)] * 3 + still(40)
    ev, _ = feed(det, rows)
    ends = [e for e in ev if e.kind == "shot_end"]
    assert len(ends) == 1 and ends[0].frame == 25 + 20 - 3


def test_max_duration_ends_a_shot():
    det = ShotDetector(ShotParams(fps=FPS, max_shot_s=2.0))
    rows = still(25) + [(0.05, 0.9, 0.1, 0.0, 0.0)] * 60
    ev, _ = feed(det, rows)
    ends = [e for e in ev if e.kind == "shot_end"]
    assert ends[0].data["reason"] == "max_duration" and ends[0].frame == 25 + 40


def test_abort_returns_the_start():
    det = ShotDetector(P)
    feed(det, still(25) + [(0.05, 0.9, 0.1, 0.0, 0.0)] * 5)
    assert det.abort() == 25
    assert det.state == IDLE and det.needs_table_state
    assert det.abort() is None


def test_frames_must_increase():
    det = ShotDetector(P)
    det.update(5, MotionSample(0.0))
    with pytest.raises(ValueError, match="frame index 5"):
        det.update(5, MotionSample(0.0))


def test_frame_gaps_are_allowed():
    det = ShotDetector(P)
    ev = []
    for f in range(0, 200, 2):
        ev += det.update(f, MotionSample(0.0, 0.0))
    assert [e.kind for e in ev] == ["settled"]


def _events_with_gaps(rows, seen):
    det = ShotDetector(P)
    ev = []
    for i, row in enumerate(rows):
        if seen(i):
            ev += det.update(i, MotionSample(*row[:5], n_balls=10))
    return [(e.kind, e.frame) for e in ev]


def test_dropped_frames_count_as_time_not_as_missing_time():
    # Durations are counted in source frames: a box that sees every other frame settles, starts
    # and ends shots at the same frames (to within the frames it did not see), no later.
    rows = still(30) + [(0.02, 0.9, 0.1, 0.0, 0.0)] * 50 + [(0.0, 0.9, 0.1, 0.0, 0.0)] * 20 + \
        [(0.0, None, 0.0, 0.0, 0.0)] * 20
    every = _events_with_gaps(rows, lambda i: True)
    halves = _events_with_gaps(rows, lambda i: i % 2 == 0)
    bursts = _events_with_gaps(rows, lambda i: i % 25 >= 6)   # six frames lost in every 25
    assert [k for k, _ in halves] == [k for k, _ in every] == [k for k, _ in bursts]
    for (_, a), (_, b), (_, c) in zip(every, halves, bursts):
        assert abs(a - b) <= 2 and abs(a - c) <= 6
    assert dict(every)["shot_end"] == 77 and abs(dict(halves)["shot_end"] - 77) <= 1


def test_a_dropped_frame_does_not_end_a_ball_leaving_its_spot_early():
    # the walk back to the first frame with the ball leaving its spot crosses a dropped frame
    rows = still(25) + [(0.002, 0.1, 0.0, 0.0, 0.0), (0.002, 0.2, 0.0, 0.0, 0.0), (0.004, 0.4, 0.0, 0.0, 0.0),
                        (0.004, 0.7, 0.0, 0.0, 0.0), (0.004, 0.8, 0.0, 0.0, 0.0)]
    got = _events_with_gaps(rows, lambda i: i != 26)
    assert ("shot_start", 25) in got


@pytest.mark.parametrize("kwargs,name", [({"fps": 0.0}, "fps"), ({"still_time_s": 0.0}, "still_time_s"),
                                         ({"motion_threshold": 2.0}, "motion_threshold"),
                                         ({"ball_moved_low": 0.5, "ball_moved_threshold": 0.3}, "ball_moved_low")])
def test_bad_params_name_the_field(kwargs, name):
    args = {"fps": FPS}
    args.update(kwargs)
    with pytest.raises(ValueError, match=name):
        ShotParams(**args)


def _shot_with_tracked_motion(picture, balls, blob=None):
    """A shot started at 30, then per frame the whole-baize motion ``picture[i]`` and the
    tracked balls' motion ``balls[i]`` (radii a frame) from frame 40 on."""
    det = ShotDetector(P)
    ev, _ = feed(det, still(30) + [(0.02, 0.9, 0.1, 0.05, 0.0)] * 10)
    assert ("shot_start", 30) in kinds(ev)
    for i, (m, b) in enumerate(zip(picture, balls)):
        ev += det.update(40 + i, MotionSample(m, None, ball_motion=b, ball_blob=0.0 if blob is None else blob[i]))
    return det, ev


def test_a_player_leaning_in_over_still_balls_does_not_extend_the_shot():
    # balls roll until 59, stop at 60; the player leans in at 65 and stays over the table
    picture = [0.02] * 100
    balls = [0.3] * 20 + [0.0] * 80
    det, ev = _shot_with_tracked_motion(picture, balls)
    ends = [e for e in ev if e.kind == "shot_end"]
    # the first still comparison is frame 60 (lag 3: every ball still from 57), declared 20 frames on
    assert [(e.frame, e.data["declared_frame"]) for e in ends] == [(57, 77)]
    # judged by the picture alone, the shot would go on as long as the player stays
    det2, ev2 = _shot_with_tracked_motion(picture, [None] * 100)
    assert not [e for e in ev2 if e.kind == "shot_end"] and det2.state == SHOT


def test_a_still_picture_ends_the_shot_whatever_the_tracker_jitters():
    picture = [0.02] * 20 + [0.0] * 40
    balls = [0.3] * 20 + [0.06, 0.0, 0.07, 0.05] * 10        # a tracker wobbling on a stopped ball
    _, ev = _shot_with_tracked_motion(picture, balls)
    assert [e.frame for e in ev if e.kind == "shot_end"] == [57]


def test_a_ball_rolling_on_after_the_tracker_lost_it_keeps_the_shot_going():
    picture = [0.02] * 60                                       # frames 40..99: the player at the table
    balls = [0.3] * 10 + [0.0] * 50                             # the tracker holds a lost ball still from 50
    blob = [1.0] * 40 + [0.0] * 20                              # but a ball-like region rolls on to 79
    _, ev = _shot_with_tracked_motion(picture, balls, blob)
    # still from 80 (every ball from 77), declared at 97; without the region, from 50 (47)
    assert [(e.frame, e.data["declared_frame"]) for e in ev if e.kind == "shot_end"] == [(77, 97)]
    _, ev = _shot_with_tracked_motion(picture, balls, [0.0] * 60)
    assert [e.frame for e in ev if e.kind == "shot_end"] == [47]


def test_a_carried_table_state_allows_a_start_at_once():
    det = ShotDetector(P)
    ev, _ = feed(det, [(0.02, None, 0.0, 0.0, 0.0)] * 5)         # someone moving at the table from boot
    assert det.needs_table_state
    det.accept_table()
    ev, _ = feed(det, [(0.02, 0.0, 0.0, 0.0, 0.0)] * 3 + [(0.02, 0.9, 0.1, 0.0, 0.0)] * 3, first_frame=5)
    assert kinds(ev) == [("shot_start", 8)]


def test_the_start_is_walked_back_on_the_ball_that_left_its_spot():
    det = ShotDetector(P)
    feed(det, still(20))
    # ball 0's disc is touched by a shadow (0.15) all along; ball 1 leaves its spot from 25
    shares = [(0.15, 0.0)] * 5 + [(0.15, 0.1), (0.15, 0.3), (0.15, 0.5), (0.15, 0.8), (0.15, 0.9)]
    ev = []
    for i, sh in enumerate(shares):
        ev += det.update(20 + i, MotionSample(0.002, max(sh), ball_shares=sh))
    assert [e.frame for e in ev if e.kind == "shot_start"] == [25]


def test_a_break_scattering_the_rack_is_a_shot_not_a_bumped_camera():
    det = ShotDetector(P)
    feed(det, still(20, moved=0.0))
    # the cue ball leaves first (1 of 16 balls), then the rack scatters: 12 of 16 gone
    rows = [(0.02, 0.7, 1 / 16, 0.0, 0.0, 16), (0.03, 1.0, 10 / 16, 0.0, 0.0, 16), (0.05, 1.0, 12 / 16, 0.0, 0.0, 16)]
    ev, _ = feed(det, rows, first_frame=20)
    assert kinds(ev) == [("shot_start", 20)]


def test_a_tracker_pulled_by_an_arm_after_the_stop_does_not_resume_the_shot():
    # still from 60; at 70 the player leans in over a ball and the tracker follows the arm
    picture = [0.02] * 60
    balls = [0.3] * 20 + [0.0] * 10 + [0.1] * 30
    _, ev = _shot_with_tracked_motion(picture, balls)
    assert [e.frame for e in ev if e.kind == "shot_end"] == [57]
    # a cue ball that stops for a frame or two (back spin) and rolls back is the same shot
    balls = [0.3] * 20 + [0.0] * 2 + [0.3] * 10 + [0.0] * 28
    _, ev = _shot_with_tracked_motion(picture, balls)
    assert [e.frame for e in ev if e.kind == "shot_end"] == [69]


def test_a_camera_knocked_while_few_balls_left_their_spots_is_told_by_the_whole_picture_moving():
    # a shake: on the first frames only some of the balls' discs look bare yet (share 0.1-0.5),
    # but the rails and pockets moved with them
    def rows(shift):
        return still(25) + [MotionSample(0.07, 0.4, 0.1, 0.0, 0.0, 20, ball_blob=4.0, picture_shift_px=shift)] + \
            [MotionSample(0.1, 1.0, 0.5, 0.0, 0.0, 20, ball_blob=3.0, picture_shift_px=shift)] * 2
    for shift, kind in ((6.0, "bumped"), (0.3, "shot_start")):
        det = ShotDetector(P)
        ev = []
        for i, r in enumerate(rows(shift)):
            ev += det.update(i, r if isinstance(r, MotionSample) else MotionSample(*r))
        got = [e.kind for e in ev]
        assert kind in got and ({"bumped", "shot_start"} - {kind}).isdisjoint(got), (shift, got)


def test_a_shot_over_the_limit_is_cut_there_and_its_overrun_is_followed_to_the_stop():
    det = ShotDetector(ShotParams(fps=FPS, max_shot_s=2.0, motion_threshold=0.001))
    rows = still(25) + [(0.05, 0.9, 0.1, 0.0, 0.0)] * 100 + [(0.0, None, 0.0, 0.0, 0.0)] * 40
    ev, states = feed(det, rows)
    got = [(e.kind, e.frame, e.data.get("reason"), bool(e.data.get("overrun")), bool(e.data.get("continued")))
           for e in ev if e.kind in ("shot_start", "shot_end")]
    assert got == [("shot_start", 25, None, False, False),
                   ("shot_end", 65, "max_duration", False, False), ("shot_start", 65, None, False, True),
                   ("shot_end", 105, "max_duration", True, False), ("shot_start", 105, None, False, True),
                   # the balls stop at 125 (the first still comparison at 128, lag 3)
                   ("shot_end", 122, "still", True, False)]
    assert states[-1] == IDLE and not det.overrun
