"""Club sessions (molt_core.sim.club): each behaviour, forced, is in the truth and in the picture."""
import numpy as np
import pytest

from molt_core.sim import simulate_session
from molt_core.sim.club import CLUB_BEHAVIOURS, ClubOptions

FPS = 10.0
SIZE = (160, 120)


def _session(modality, seed, **opts):
    return simulate_session(modality, seed, shots=3, tier="realistic", frame_size=SIZE, fps=FPS, style="club",
                            club=ClubOptions(**opts))


@pytest.fixture(scope="module")
def busy():
    """Every behaviour forced on."""
    return _session("snooker", 3, **{b: True for b in CLUB_BEHAVIOURS})


def _bounds(ses):
    return [(s.extra["start_frame"], s.extra["end_frame"]) for s in ses.shots]


def _changed(a, b, level=40):
    return (np.abs(a.astype(int) - b.astype(int)).max(axis=2) > level).sum()


def test_every_forced_behaviour_happens(busy):
    got = busy.extra["club"]["happened"]
    assert all(got[b] >= 1 for b in CLUB_BEHAVIOURS), got
    assert busy.extra["style"] == "club" and busy.extra["club"]["options"]["passer_by"] is True


def test_the_player_is_down_on_the_first_shot_from_frame_0(busy):
    p = busy.extra["club"]["players"][0]
    assert p["enter_frame"] < 0 and p["address_frame"] <= 0 < p["strike_frame"]


def _player_mask(world, renderer, t):
    w, h = renderer.frame_size
    mask = np.zeros((h, w), np.uint8)
    centres, _, _, vis, bright, shrink = world.states_at(np.array([t]))
    renderer.render(centres.transpose(1, 0, 2), vis.T.copy(), bright.T.copy(), shrink.T.copy(), t,
                    world.player_parts(t), 1.0, None, mask)
    return mask > 0


def test_in_view_at_start_covers_the_table_on_frame_0():
    from molt_core.sim.session import build_scene, make_planner
    for in_view in (True, False):
        _, _, world, renderer = build_scene("snooker", 3, "realistic", SIZE, FPS)
        planner = make_planner(world, FPS, 2, "club", ClubOptions(in_view_at_start=in_view))
        while not planner.done():
            planner.plan_next()
        covered = _player_mask(world, renderer, 0.0).mean()
        if in_view:
            assert covered > 0.005, "nobody over the table on frame 0"
        else:
            assert covered == 0.0


def test_lean_in_soon_after_the_stop_and_a_long_aim(busy):
    bounds = _bounds(busy)
    players = busy.extra["club"]["players"]
    hands = [d for d in busy.disturbances if d["type"] in ("respot", "ball_in_hand")]
    seen = 0
    for k in (1, 2):
        gap_s = (bounds[k][0] - bounds[k - 1][1]) / FPS
        p = players[k]
        if gap_s < 2.0:
            continue  # the quick follow-up
        after = max([bounds[k - 1][1]] + [d["frame_end"] for d in hands if bounds[k - 1][1] <= d["frame_start"] < bounds[k][0]])
        assert 0.3 * FPS - 1 <= p["enter_frame"] - after <= 1.0 * FPS + 1
        assert 2.0 * FPS - 1 <= p["strike_frame"] - p["address_frame"] <= 10.0 * FPS + 1
        seen += 1
    assert seen >= 1


def test_two_shots_less_than_two_seconds_apart(busy):
    bounds = _bounds(busy)
    gaps = [(b[0] - a[1]) / FPS for a, b in zip(bounds, bounds[1:])]
    assert min(gaps) < 2.0 and min(gaps) > 0.0


def test_hand_moves_carry_a_ball_between_shots_and_are_no_shot(busy):
    bounds = _bounds(busy)
    hands = [d for d in busy.disturbances if d["type"] in ("respot", "ball_in_hand")]
    assert {d["type"] for d in hands} == {"respot", "ball_in_hand"}
    for d in hands:
        assert all(d["frame_end"] <= s or d["frame_start"] >= e for s, e in bounds), (d, bounds)
        nxt = next(tr for tr in busy.shots if tr.extra["start_frame"] > d["frame_end"])
        b = nxt.ball(d["ball"])
        assert np.allclose(b.xy_mm[0], d["to_mm"], atol=0.1)
        # the picture: the hand and the ball over the table while it is carried
        mid = (d["pick_frame"] + d["place_frame"]) // 2
        assert _changed(busy.frames[d["frame_start"] - 1], busy.frames[mid]) > 30
    white = [d for d in hands if d["type"] == "ball_in_hand"][0]
    assert white["ball"] == "white"


def test_a_passer_by_during_a_shot_over_the_rail(busy):
    bounds = _bounds(busy)
    d = [x for x in busy.disturbances if x["type"] == "passer_by"][0]
    assert any(d["frame_start"] < e and d["frame_end"] > s for s, e in bounds)
    from molt_core.sim.session import build_scene, make_planner
    _, _, world, renderer = build_scene("snooker", 3, "realistic", SIZE, FPS)
    planner = make_planner(world, FPS, 3, "club", ClubOptions(**{b: True for b in CLUB_BEHAVIOURS}))
    while not planner.done():
        planner.plan_next()
    walker = [x.rig for x in world.disturbances if x.kind == "passer_by"][0]
    t = 0.5 * (walker.t_enter_s + walker.t_gone_s)   # mid-table
    w, h = renderer.frame_size
    mask = np.zeros((h, w), np.uint8)
    centres, _, _, vis, bright, shrink = world.states_at(np.array([t]))
    renderer.render(centres.transpose(1, 0, 2), vis.T.copy(), bright.T.copy(), shrink.T.copy(), t, walker.parts(t),
                    1.0, None, mask)
    m = mask > 0
    # over the rail and the cushion of a long side, not over the middle of the table
    assert m[: h // 4].sum() + m[3 * h // 4:].sum() > 30
    assert m[3 * h // 8: 5 * h // 8].sum() == 0
    ys = np.nonzero(m.any(axis=1))[0]
    corners = renderer.camera.baize_corners_px(1854.0, 935.0)
    top, bottom = corners[:, 1].min(), corners[:, 1].max()
    assert ys.max() > top + 1 if walker.side < 0 else ys.min() < bottom - 1, "the walker does not reach over the baize"


def test_follow_through_stays_down_while_the_balls_roll(busy):
    for p, (s, e) in zip(busy.extra["club"]["players"], _bounds(busy)):
        if p["leave_frame"] - p["strike_frame"] >= 0.9 * FPS:
            assert p["leave_frame"] < e
            return
    pytest.fail("no follow-through")


def test_forced_off_means_none():
    ses = _session("carom", 2, **{b: False for b in CLUB_BEHAVIOURS})
    assert not any(ses.extra["club"]["happened"].values())
    assert not [d for d in ses.disturbances if d["type"] in ("respot", "ball_in_hand", "passer_by")]
    bounds = _bounds(ses)
    for p, prev in zip(ses.extra["club"]["players"][1:], bounds):
        assert p["enter_frame"] - prev[1] >= 2.5 * FPS - 1  # an empty still table before the next player
    assert ses.extra["club"]["players"][0]["enter_frame"] >= 2.5 * FPS - 1


def test_deterministic_and_seeded():
    a = simulate_session("blackball", 5, shots=2, tier="realistic", frame_size=(64, 48), fps=FPS, style="club")
    b = simulate_session("blackball", 5, shots=2, tier="realistic", frame_size=(64, 48), fps=FPS, style="club")
    assert len(a.frames) == len(b.frames) and all(np.array_equal(x, y) for x, y in zip(a.frames, b.frames))
    assert a.disturbances == b.disturbances and a.extra == b.extra
    choices = {str(sorted(k for k, v in simulate_session("blackball", s, shots=2, tier="clean", frame_size=(64, 48), fps=5.0,
                                                         style="club").extra["club"]["happened"].items() if v))
               for s in range(6)}
    assert len(choices) >= 2, "every seed made the same choice of behaviours"


def test_bad_style_and_options():
    with pytest.raises(ValueError, match="style='busy'"):
        simulate_session("carom", 1, style="busy")
    with pytest.raises(ValueError, match="style='club' only"):
        simulate_session("carom", 1, club=ClubOptions(passer_by=True))
    with pytest.raises(ValueError, match="unknown club behaviour 'dance'; allowed: lean_in"):
        ClubOptions.from_names(["dance"])
    with pytest.raises(ValueError, match="both forced on and off"):
        ClubOptions.from_names(["passer_by"], ["passer_by"])
