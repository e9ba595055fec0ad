"""Shot insights on synthetic shots with exact truth (tests/helpers/insights_synth.py): events
within two frames, nothing invented on still balls, speeds and distances, carom and pocket-game
readings, smoothing that locks still balls and keeps px and mm consistent."""
import json

import numpy as np
import pytest

from molt_core.insights import analyse_shot, mark_pots
from molt_core.table import modality_preset
from tests.helpers.insights_synth import aim, make_shot, simulate

SCORED = ("collision", "cushion", "pot")


def _match(truth_events, events, tol=2):
    """(found, missed, invented) over collision/cushion/pot events of the same balls and place."""
    used, missed = set(), []
    for e in truth_events:
        if e["type"] not in SCORED:
            continue
        hit = None
        for k, d in enumerate(events):
            if k in used or d["type"] != e["type"] or set(d["balls"]) != set(e["balls"]):
                continue
            if abs(d["frame"] - e["frame"]) <= tol and d.get("cushion") == e.get("cushion") and d.get("pocket") == e.get("pocket"):
                hit = k
                break
        if hit is None:
            missed.append(e)
        else:
            used.add(hit)
    invented = [d for k, d in enumerate(events) if d["type"] in SCORED and k not in used]
    return len(used), missed, invented


def _isolated(e, truth_events, fps):
    """True when no other contact of the same ball lies within 1.6 frames (two contacts closer
    than that leave no sample between them to tell them apart) and the contact changes a
    velocity by at least 0.15 m/s (7.5 mm per frame at 20 fps, a few noise sigmas)."""
    if e.get("dv_m_s", 1.0) < 0.15:
        return False
    return not any(o is not e and o["type"] in SCORED + ("strike",) and set(o["balls"]) & set(e["balls"])
                   and abs(o["t_s"] - e["t_s"]) * fps < 1.6 for o in truth_events)


def _pot_shot(noise_px=0.4, seed=1):
    mod = modality_preset("blackball")
    placed = {"white": (500.0, 400.0), "red_1": (1300.0, 300.0), "yellow_1": (900.0, 800.0)}
    d = aim(placed["white"], placed["red_1"], (1854.0, 0.0), 28.5)
    shot, truth = make_shot(mod, placed, "white", tuple(d * 2500.0), roll_ratio=0.3, noise_px=noise_px,
                            outlier_rate=0.02 if noise_px else 0.0, seed=seed)
    return mod, placed, shot, truth


def test_pot_shot_events_figures_and_format():
    mod, placed, shot, truth = _pot_shot()
    smoothed, events, summary = analyse_shot(shot, mod)
    found, missed, invented = _match(truth["events"], events)
    assert not invented
    assert all(not _isolated(e, truth["events"], shot.fps) for e in missed), missed
    kinds = [e["type"] for e in events]
    assert kinds[0] == "strike" and events[0]["balls"] == ["white"] and abs(events[0]["frame"] - 6) <= 1
    pot = next(e for e in events if e["type"] == "pot")
    assert pot["balls"] == ["red_1"] and pot["pocket"] == 1
    assert summary["cue_ball"] == "white"
    fc = summary["first_contact"]
    assert fc["ball"] == "red_1"
    # Ghost-ball geometry: the cue travels to the ghost, the object leaves along ghost -> object.
    obj = np.array(placed["red_1"])
    ghost = obj - 57.0 * (np.array([1854.0, 0.0]) - obj) / np.linalg.norm(np.array([1854.0, 0.0]) - obj)
    u, v = ghost - np.array(placed["white"]), obj - ghost
    cut = np.degrees(np.arccos(u @ v / np.linalg.norm(u) / np.linalg.norm(v)))
    assert fc["cut_angle_deg"] == pytest.approx(cut, abs=3.0)
    assert summary["potted"] == [{"ball": "red_1", "pocket": 1, "frame": pot["frame"]}]
    assert summary["fouls"] == []
    white = summary["balls"]["white"]
    assert white["initial_speed_m_s"] == pytest.approx(2.5, rel=0.05)
    assert white["distance_mm"] == pytest.approx(truth["balls"]["white"]["distance_mm"], rel=0.02)
    assert white["cushions"] == sum(1 for e in truth["events"] if e["type"] == "cushion" and e["balls"] == ["white"])
    assert summary["balls"]["yellow_1"]["moved"] is False
    assert len(summary["cue_path_after_contact_mm"]) >= 3
    for e in events:
        assert {"type", "frame", "balls", "x_mm", "y_mm"} <= set(e)
        assert ("pocket" in e) == (e["type"] == "pot") and ("cushion" in e) == (e["type"] == "cushion")
    json.dumps({"events": events, "summary": summary})
    assert smoothed.n_frames == shot.n_frames and [b.id for b in smoothed.balls] == [b.id for b in shot.balls]


def test_smoothing_locks_still_balls_and_keeps_px_and_mm_together():
    mod, placed, shot, truth = _pot_shot(seed=2)
    smoothed, events, summary = analyse_shot(shot, mod)
    geom = truth["geom"]
    still = smoothed.ball("yellow_1")
    assert np.max(np.abs(np.diff(still.xy_px, axis=0))) < 0.1
    assert np.linalg.norm(still.xy_mm[0] - placed["yellow_1"]) < 1.0
    white, raw = smoothed.ball("white"), shot.ball("white")
    before = white.frames < 5
    assert np.max(np.abs(np.diff(white.xy_px[before], axis=0))) < 0.1
    on = ~white.potted
    assert np.max(np.linalg.norm(geom.px_to_mm(white.xy_px[on]) - white.xy_mm[on], axis=1)) < 0.5
    # Smoothing reduces the error to the truth on the moving ball too (no lag at the events).
    clean = make_shot(mod, placed, "white", tuple(aim(placed["white"], placed["red_1"], (1854.0, 0.0), 28.5) * 2500.0),
                      roll_ratio=0.3, seed=2)[0].ball("white")
    err_raw = np.linalg.norm(raw.xy_mm - clean.xy_mm, axis=1)
    err_fit = np.linalg.norm(white.xy_mm - clean.xy_mm, axis=1)
    assert np.median(err_fit) < 0.6 * np.median(err_raw)
    assert np.percentile(err_fit, 95) < 6.0


def test_cue_ball_in_off_and_no_ball_hit_are_fouls():
    mod = modality_preset("blackball")
    placed = {"white": (1500.0, 600.0), "red_2": (400.0, 300.0)}
    d = np.array([1854.0, 935.0]) - np.array(placed["white"])
    shot, truth = make_shot(mod, placed, "white", tuple(d / np.linalg.norm(d) * 1500.0), roll_ratio=1.0, noise_px=0.4,
                            outlier_rate=0.02, seed=3)
    _, events, summary = analyse_shot(shot, mod)
    assert [e["type"] for e in events if e["type"] != "rest"] == ["strike", "pot"]
    assert events[-1]["pocket"] == 2
    assert set(summary["fouls"]) == {"cue_ball_potted", "no_ball_hit"}
    assert summary["first_contact"] is None


def _three_cushion(n_cushions_before_red: int, seed: int):
    """White hits yellow, then goes round the table; red is put on its path after the given
    number of white cushions (so the truth three-cushion count is known by construction)."""
    mod = modality_preset("carom")
    placed = {"white": (350.0, 220.0), "yellow": (900.0, 420.0)}
    vel = aim(placed["white"], placed["yellow"], (900.0, 935.0), 28.5) * 4000.0
    sub = mod.with_changes(balls=(mod.ball("white"), mod.ball("yellow")), min_balls=1)
    sim = simulate(sub, np.array([placed["white"], placed["yellow"]]), np.array([vel, [0.0, 0.0]]), np.array([0.3 * vel, [0.0, 0.0]]))
    hits = [e[1] for e in sim["events"] if e[0] == "cushion" and e[2] == 0]
    t_place = 0.5 * (hits[n_cushions_before_red - 1] + hits[n_cushions_before_red])
    k = int(np.searchsorted(sim["t"], t_place))
    placed["red"] = tuple(sim["pos"][k, 0] + 0.7 * 28.5 * np.array([1.0, -1.0]) / np.sqrt(2.0))
    shot, truth = make_shot(mod, placed, "white", tuple(vel), roll_ratio=0.3, noise_px=0.4, outlier_rate=0.02, seed=seed)
    return mod, shot, truth


@pytest.mark.parametrize("before_red", [2, 3, 4])
def test_three_cushion_count_and_point(before_red):
    mod, shot, truth = _three_cushion(before_red, seed=10 + before_red)
    tev = truth["events"]
    assert [e["balls"] for e in tev if e["type"] == "collision"][:2] == [["white", "yellow"], ["white", "red"]]
    t_red = next(e["t_s"] for e in tev if e["type"] == "collision" and set(e["balls"]) == {"white", "red"})
    truth_count = sum(1 for e in tev if e["type"] == "cushion" and e["balls"] == ["white"] and e["t_s"] < t_red)
    assert truth_count == before_red   # the construction worked
    _, events, summary = analyse_shot(shot, mod)
    carom = summary["carom"]
    assert carom["first_object"] == "yellow" and carom["second_object"] == "red"
    assert carom["cushions_before_second"] == truth_count
    assert carom["point_made"] is (truth_count >= 3)
    assert carom["both_balls_hit"] is True


def _random_shot(name, seed, noise_px=0.4):
    mod = modality_preset(name)
    rng = np.random.default_rng(seed)
    L, W = mod.table.length_mm, mod.table.width_mm
    r = mod.balls[0].radius_mm
    others = [b.id for b in mod.balls if b.id != "white"]
    chosen = ["white"] + list(rng.choice(others, size=min(4, len(others)), replace=False))
    placed = {}
    for bid in chosen:
        while bid not in placed:
            p = rng.uniform([r + 5, r + 5], [L - r - 5, W - r - 5])
            if all(np.linalg.norm(p - np.array(q)) > 2 * r + 5 for q in placed.values()):
                placed[str(bid)] = tuple(p)
    d = np.array(placed[str(chosen[1])]) - np.array(placed["white"])
    ang = rng.uniform(-0.5, 0.5)
    d = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]]) @ (d / np.linalg.norm(d))
    shot, truth = make_shot(mod, placed, "white", tuple(d * rng.uniform(800, 4000)), roll_ratio=rng.uniform(-0.5, 1.0),
                            noise_px=noise_px, outlier_rate=0.02 if noise_px else 0.0, seed=seed)
    return mod, shot, truth


def test_random_shots_events_speeds_distances():
    """Many shots of all three games with tracker-like noise (0.4 px, 2 % outliers of 1-2 px)."""
    found = missed_isolated = missed_close = 0
    frame_err, dist_err = [], []
    for name, seeds in (("blackball", range(0, 7)), ("carom", range(20, 24)), ("snooker", range(40, 43))):
        for seed in seeds:
            mod, shot, truth = _random_shot(name, seed)
            smoothed, events, summary = analyse_shot(shot, mod)
            f, missed, invented = _match(truth["events"], events)
            assert not invented, (name, seed, invented)
            found += f
            for e in missed:
                if _isolated(e, truth["events"], shot.fps):
                    missed_isolated += 1
                else:
                    missed_close += 1
            for bid, tb in truth["balls"].items():
                sb = summary["balls"][bid]
                if tb["distance_mm"] == 0.0:
                    # Never moved: no event of any kind, and locked in place.
                    assert not any(bid in e["balls"] for e in events), (name, seed, bid)
                    assert np.max(np.abs(np.diff(smoothed.ball(bid).xy_px, axis=0))) < 0.1
                    continue
                if tb["distance_mm"] > 50.0:
                    dist_err.append(abs(sb["distance_mm"] - tb["distance_mm"]) / tb["distance_mm"])
                near = [e["t_s"] * shot.fps for e in truth["events"] if bid in e["balls"]]
                for fr, v in sb.get("speed_m_s", []):
                    tv = tb["speed_m_s"][fr]
                    if tv > 0.1 and all(abs(fr - x) > 1.5 for x in near):
                        frame_err.append(abs(v - tv) / tv)
    total = found + missed_isolated + missed_close
    assert missed_isolated <= 0.02 * total, (found, missed_isolated, missed_close)
    assert found >= 0.88 * total, (found, missed_isolated, missed_close)
    assert np.median(frame_err) < 0.01 and np.percentile(frame_err, 90) < 0.05
    assert np.mean(np.asarray(dist_err) <= 0.02) >= 0.9


def test_shot_already_moving_at_its_first_frame_gets_an_inferred_strike():
    mod, placed, shot, truth = _pot_shot(seed=4)
    for b in shot.balls:
        keep = b.frames >= 8
        for name in ("frames", "xy_px", "xy_mm", "z_mm", "potted"):
            setattr(b, name, getattr(b, name)[keep])
    _, events, summary = analyse_shot(shot, mod)
    assert events[0]["type"] == "strike" and events[0]["inferred"] is True and events[0]["frame"] == 8
    assert summary["cue_ball"] == "white"


def test_bad_input_is_named():
    mod, placed, shot, truth = _pot_shot(seed=5)
    with pytest.raises(ValueError, match="fps"):
        analyse_shot(shot, mod, fps=0.0)
    with pytest.raises(ValueError, match="'red_1'.*carom"):
        analyse_shot(shot, modality_preset("carom"))
    shot.balls[0].frames = shot.balls[0].frames[::-1].copy()
    with pytest.raises(ValueError, match="increasing"):
        analyse_shot(shot, mod)


def test_degenerate_tracks_do_not_break_the_analysis():
    """What a tracker may hand over: one frame, lost samples (NaN), a ball potted throughout,
    a ball seen for two frames only, frames with gaps."""
    mod, placed, shot, truth = _pot_shot(seed=6)
    for n in (1, 2, 5):
        short = make_shot(mod, placed, "white", (1000.0, 0.0), noise_px=0.4, seed=7)[0]
        for b in short.balls:
            for name in ("frames", "xy_px", "xy_mm", "z_mm", "potted"):
                setattr(b, name, getattr(b, name)[:n])
        short.n_frames = n
        analyse_shot(short, mod)
    b = shot.ball("yellow_1")
    b.xy_mm[10:20] = np.nan
    b.xy_px[10:20] = np.nan
    w = shot.ball("white")
    keep = np.ones(len(w.frames), bool)
    keep[30:60:3] = False
    for name in ("frames", "xy_px", "xy_mm", "z_mm", "potted"):
        setattr(w, name, getattr(w, name)[keep])
    r = shot.ball("red_1")
    r.potted[:] = True
    smoothed, events, summary = analyse_shot(shot, mod)
    assert np.all(np.isfinite(smoothed.ball("yellow_1").xy_mm))
    assert "red_1" not in summary["balls"] and not any("red_1" in e["balls"] for e in events)


def _held_in_the_pocket(shot, bid: str, hole_mm):
    """The shot with ``bid`` never reported potted: from its pot on, the tracker holds it at
    ``hole_mm`` (past the cushion lines, inside the pocket's mouth), as a real tracker does when
    it follows a ball into the dark hole."""
    import dataclasses

    from molt_core.geometry import BaizeGeometry
    geom = BaizeGeometry(tuple(map(tuple, np.asarray(shot.corners_px))), shot.size_mm)
    balls = []
    for b in shot.balls:
        if b.id == bid:
            gone = b.potted.copy()
            xy_mm = b.xy_mm.copy()
            xy_px = b.xy_px.copy()
            xy_mm[gone] = hole_mm
            xy_px[gone] = geom.mm_to_px(np.asarray([hole_mm], float))[0]
            b = dataclasses.replace(b, xy_mm=xy_mm, xy_px=xy_px, z_mm=np.zeros_like(b.z_mm),
                                    potted=np.zeros_like(b.potted))
        balls.append(b)
    return dataclasses.replace(shot, balls=balls)


def test_a_ball_held_in_the_pocket_by_the_tracker_is_potted():
    mod, _, shot, truth = _pot_shot()
    true_pot = next(e for e in truth["events"] if e["type"] == "pot")
    held = _held_in_the_pocket(shot, "red_1", (1862.0, -10.0))  # pocket 1 is the corner at (1854, 0)
    smoothed, events, summary = analyse_shot(held, mod)
    pots = [e for e in events if e["type"] == "pot"]
    assert [(e["balls"], e["pocket"]) for e in pots] == [(["red_1"], 1)]
    assert abs(pots[0]["frame"] - true_pot["frame"]) <= 2
    assert not [e for e in events if e["type"] == "rest" and e["balls"] == ["red_1"]]
    assert summary["potted"] == [{"ball": "red_1", "pocket": 1, "frame": pots[0]["frame"]}]
    # ... and the smoothed track (the replay's) sinks it from the pot's frame, as mark_pots does
    # for the tracker's own track; the other balls are untouched
    assert not held.ball("red_1").potted.any()
    for track in (smoothed, mark_pots(held, events, mod)):
        red = track.ball("red_1")
        after = red.frames >= pots[0]["frame"]
        assert red.potted[after].all() and not red.potted[~after].any()
        assert red.z_mm[after][-1] == -57.0 and np.all(np.diff(red.z_mm[after]) <= 0)
        assert np.all(red.xy_mm[after] == red.xy_mm[after][0])
        assert not track.ball("white").potted.any()
    # Held on the cloth instead (inside the cushion lines, in the mouth): not a pot.
    on_cloth = _held_in_the_pocket(shot, "red_1", (1830.0, 20.0))
    _, events, _ = analyse_shot(on_cloth, mod)
    assert not [e for e in events if e["type"] == "pot"]


def test_lost_in_pocket_needs_the_pocket_and_an_impossible_return():
    from molt_core.insights.events import TableFrame
    from molt_core.insights.pockets import lost_in_pocket
    table = TableFrame(1854.0, 935.0, np.array([[927.0, 935.0, 45.0]]))  # one side pocket, bottom middle
    fps = 30.0
    frames = np.arange(12)
    y = np.array([850.0, 870.0, 890.0, 910.0, 930.0, 950.0, 955.0, 500.0, 480.0, 470.0, 470.0, 470.0])
    xy = np.column_stack([np.full(12, 927.0), y])
    on = np.ones(12, bool)
    # Past the line in the mouth at 5 and 6, then a 455 mm (13.6 m/s) jump back: lost at 6.
    assert lost_in_pocket(frames, xy, on, table, fps) == 6
    # A rattle: out of the jaws again slowly (20 mm a frame, 0.6 m/s): not lost.
    slow = xy.copy()
    slow[7:, 1] = [935.0, 915.0, 895.0, 880.0, 870.0]
    assert lost_in_pocket(frames, slow, on, table, fps) is None
    # The same jump far from any pocket: not this rule's business.
    away = xy.copy()
    away[:, 0] = 300.0
    assert lost_in_pocket(frames, away, on, table, fps) is None
    # No pockets (carom).
    assert lost_in_pocket(frames, xy, on, TableFrame(1854.0, 935.0, np.zeros((0, 3))), fps) is None


def test_a_track_that_leaves_the_ball_in_the_pocket_still_pots_it():
    """After the pot the tracker follows something else: it jumps from the pocket to the middle
    of the table and stays there. The pot is found; the phantom after it makes no events."""
    import dataclasses

    from molt_core.geometry import BaizeGeometry
    mod, _, shot, truth = _pot_shot()
    true_pot = next(e for e in truth["events"] if e["type"] == "pot")
    geom = BaizeGeometry(tuple(map(tuple, np.asarray(shot.corners_px))), shot.size_mm)
    balls = []
    for b in shot.balls:
        if b.id == "red_1":
            gone = np.flatnonzero(b.potted)
            xy_mm, xy_px = b.xy_mm.copy(), b.xy_px.copy()
            xy_mm[gone[:2]] = (1862.0, -8.0)  # in the corner pocket's mouth, past both lines
            xy_mm[gone[2:]] = (900.0, 450.0)  # then at the table centre
            xy_px[gone] = geom.mm_to_px(xy_mm[gone])
            b = dataclasses.replace(b, xy_mm=xy_mm, xy_px=xy_px, z_mm=np.zeros_like(b.z_mm),
                                    potted=np.zeros_like(b.potted))
        balls.append(b)
    _, events, summary = analyse_shot(dataclasses.replace(shot, balls=balls), mod)
    pots = [e for e in events if e["type"] == "pot"]
    assert [(e["balls"], e["pocket"]) for e in pots] == [(["red_1"], 1)]
    assert abs(pots[0]["frame"] - true_pot["frame"]) <= 2
    assert not [e for e in events if "red_1" in e["balls"] and e["frame"] > pots[0]["frame"]]


def test_a_ball_nothing_set_moving_makes_no_events():
    """A player's arm detected as a ball: it starts moving with nothing hitting it (no strike,
    no collision) and bounces off a cushion. No event is its; the shot's own events stay."""
    import dataclasses

    from molt_core.geometry import BaizeGeometry
    mod, _, shot, truth = _pot_shot()
    _, before, _ = analyse_shot(shot, mod)
    geom = BaizeGeometry(tuple(map(tuple, np.asarray(shot.corners_px))), shot.size_mm)
    balls = []
    for b in shot.balls:
        if b.id == "yellow_1":  # at rest at (900, 800) in this shot
            t = b.frames.astype(float)
            top = 935.0 - 28.5
            y = 800.0 + 30.0 * np.clip(t - 20.0, 0.0, None)
            y = np.where(y > top, 2 * top - y, y)  # off the bottom cushion, back up
            xy_mm = np.column_stack([np.full(len(t), 900.0), y])
            b = dataclasses.replace(b, xy_mm=xy_mm, xy_px=geom.mm_to_px(xy_mm))
        balls.append(b)
    _, events, summary = analyse_shot(dataclasses.replace(shot, balls=balls), mod)
    assert not [e for e in events if "yellow_1" in e["balls"]]
    # ... and the summary names it as moving with nothing to explain it; the true shot has none
    assert summary["unexplained_motion"] == ["yellow_1"]
    assert analyse_shot(shot, mod)[2]["unexplained_motion"] == []
    key = [(e["type"], e["frame"], tuple(e["balls"])) for e in before if "yellow_1" not in e["balls"]]
    assert [(e["type"], e["frame"], tuple(e["balls"])) for e in events] == key


def test_a_ball_set_off_beside_a_moving_ball_keeps_its_events():
    """The same still ball, moved off at the frame the white rolls past it under two ball widths
    away (a hit the events missed: too far for a contact, too near for an arm): it is not named
    as moving unexplained, and its cushion is an event. Far from every moving ball (the test above) it is named and makes none."""
    import dataclasses

    from molt_core.geometry import BaizeGeometry
    mod, _, shot, _ = _pot_shot(noise_px=0.0)
    geom = BaizeGeometry(tuple(map(tuple, np.asarray(shot.corners_px))), shot.size_mm)
    white = shot.ball("white")
    f0 = 10
    p0 = white.xy_mm[white.frames == f0][0] + np.array([0.0, 1.8 * 57.0])   # beside the white's path
    balls = []
    for b in shot.balls:
        if b.id == "yellow_1":
            t = b.frames.astype(float)
            bottom = 935.0 - 28.5
            y = p0[1] + 40.0 * np.clip(t - f0, 0.0, None)
            y = np.where(y > bottom, 2 * bottom - y, y)  # off the bottom cushion, back up
            xy_mm = np.column_stack([np.full(len(t), p0[0]), y])
            b = dataclasses.replace(b, xy_mm=xy_mm, xy_px=geom.mm_to_px(xy_mm))
        balls.append(b)
    _, events, summary = analyse_shot(dataclasses.replace(shot, balls=balls), mod)
    assert summary["unexplained_motion"] == []
    assert [e["cushion"] for e in events if e["type"] == "cushion" and e["balls"] == ["yellow_1"]] == ["bottom"]


def test_progress_reports_every_ball_and_events_so_far_are_the_analysed_balls_events():
    from molt_core.insights import events_so_far
    mod, placed, shot, truth = _pot_shot()
    seen = {}
    _, events, _ = analyse_shot(shot, mod, progress=lambda bid, m, info: seen.setdefault(bid, (m, info)))
    assert list(seen) == [b.id for b in shot.balls]
    motions = {k: v[0] for k, v in seen.items()}
    infos = {k: v[1] for k, v in seen.items()}
    assert events_so_far(shot, mod, motions, infos) == events      # every ball in: the shot's events
    assert events_so_far(shot, mod, {}, {}) == []
    first = {"white": motions["white"]}
    early = events_so_far(shot, mod, first, {"white": infos["white"]})
    assert [e["type"] for e in early][:1] == ["strike"]            # the cue ball alone: its strike
    assert all(set(e["balls"]) <= {"white"} for e in early)
    assert not [e for e in early if e["type"] == "collision"]     # no partner analysed yet
