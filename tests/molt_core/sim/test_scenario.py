"""Layouts and strikes: legal-looking, seeded, within the table and the speed range."""
import numpy as np
import pytest

from molt_core.sim.scenario import choose_strike, initial_layout, rack_layout, snooker_spots
from molt_core.table import MODALITIES, modality_preset


def _check_layout(m, pos, on):
    t = m.table
    r = np.array([b.radius_mm for b in m.balls])
    p, rr = pos[on], r[on]
    assert np.all((p[:, 0] >= rr) & (p[:, 0] <= t.length_mm - rr) & (p[:, 1] >= rr) & (p[:, 1] <= t.width_mm - rr))
    d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
    np.fill_diagonal(d, np.inf)
    assert d.min() >= 2 * rr.min()
    for pk in t.pockets():
        assert np.all(np.hypot(p[:, 0] - pk.centre_mm[0], p[:, 1] - pk.centre_mm[1]) > pk.radius_mm)


@pytest.mark.parametrize("name", MODALITIES)
def test_layouts_are_legal_and_seeded(name):
    m = modality_preset(name)
    for seed in range(8):
        pos, on, kind = initial_layout(m, np.random.default_rng(seed))
        _check_layout(m, pos, on)
        assert on[[b.id for b in m.balls].index("white")]
        again = initial_layout(m, np.random.default_rng(seed))
        assert np.array_equal(pos, again[0]) and kind == again[2]


def test_snooker_rack_has_colours_on_spots_and_white_in_the_d():
    m = modality_preset("snooker")
    pos, on = rack_layout(m, np.random.default_rng(3))
    assert on.all() and len(pos) == 22
    ids = [b.id for b in m.balls]
    sp = snooker_spots(m.table.length_mm, m.table.width_mm)
    for c in ("yellow", "green", "brown", "blue", "pink", "black"):
        assert np.hypot(*(pos[ids.index(c)] - sp[c])) < 3.0
    w = pos[ids.index("white")]
    assert w[0] <= sp["baulk_x"] and np.hypot(w[0] - sp["baulk_x"], w[1] - m.table.width_mm / 2) <= sp["d_radius"]
    reds = pos[[i for i, b in enumerate(m.balls) if b.colour == "red"]]
    assert reds[:, 0].min() > sp["pink"][0] and reds[:, 0].max() < sp["black"][0]


def test_blackball_rack_has_the_black_in_the_middle_of_the_third_row():
    m = modality_preset("blackball")
    pos, on = rack_layout(m, np.random.default_rng(5))
    ids = [b.id for b in m.balls]
    rack = pos[[i for i in range(len(ids)) if ids[i] != "white"]]
    rows = np.round((rack[:, 0] - rack[:, 0].min()) / (57.3 * np.sqrt(3) / 2)).astype(int)
    assert sorted(np.bincount(rows).tolist()) == [1, 2, 3, 4, 5]
    black = pos[ids.index("black")]
    k = np.argmin(np.hypot(*(rack - black).T))
    assert rows[k] == 2 and abs(black[1] - m.table.width_mm / 2) < 3.0
    assert sum(b.colour == "red" for b in m.balls) == 7 and sum(b.colour == "yellow" for b in m.balls) == 7


@pytest.mark.parametrize("name", MODALITIES)
def test_strikes_aim_at_an_object_ball_within_the_speed_range(name):
    m = modality_preset(name)
    ids = [b.id for b in m.balls]
    for seed in range(10):
        rng = np.random.default_rng(seed)
        pos, on, kind = initial_layout(m, rng)
        st = choose_strike(m, pos, on, rng, (0.5, 4.0), is_break=kind == "rack")
        assert st.ball == ids.index("white")
        assert 500.0 <= st.speed_mm_s <= 4000.0
        assert np.hypot(*st.direction) == pytest.approx(1.0)
        assert on[st.target] and st.target != st.ball
        # the line of aim passes within a ball diameter of the target's centre
        w, o = pos[st.ball], pos[st.target]
        along = (o - w) @ np.asarray(st.direction)
        assert along > 0
        miss = np.hypot(*(w + along * np.asarray(st.direction) - o))
        assert miss < 2 * m.balls[st.target].radius_mm + along * np.tan(np.radians(2.5))  # aim error allowed
        if name == "snooker" and any(on[i] for i, b in enumerate(m.balls) if b.colour == "red"):
            assert m.balls[st.target].colour == "red"


def test_strike_without_a_cue_ball_is_an_error():
    m = modality_preset("carom")
    pos, on, _ = initial_layout(m, np.random.default_rng(0))
    on[[b.id for b in m.balls].index("white")] = False
    with pytest.raises(ValueError, match="cue ball"):
        choose_strike(m, pos, on, np.random.default_rng(0), (1.0, 2.0))
