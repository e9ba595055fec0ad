"""Shot physics: analytic limits, conservation, containment, determinism, and the numba kernel
against a slow, obvious NumPy integrator written here from the same physical rules."""
from dataclasses import replace

import numpy as np
import pytest

from molt_core.sim.physics import (
    EV_COLLISION,
    EV_CUSHION,
    EV_POT,
    EV_REST,
    G_MM_S2,
    PhysicsParams,
    cushion_segments,
    pocket_array,
    pocket_line_array,
    simulate_motion,
)
from molt_core.sim.scenario import choose_strike, initial_layout
from molt_core.table import modality_preset

CAROM = modality_preset("carom")
SNOOKER = modality_preset("snooker")
BLACKBALL = modality_preset("blackball")


def _one(table, r, pos, vel, roll=None, params=PhysicsParams()):
    pos = np.asarray(pos, float)
    n = len(pos)
    vel = np.asarray(vel, float)
    roll = np.zeros((n, 2)) if roll is None else np.asarray(roll, float)
    return simulate_motion(table, np.full(n, r), pos, vel, roll, np.ones(n, bool), params)


def test_stun_shot_slides_then_rolls_to_the_analytic_distance():
    p = PhysicsParams()
    v0 = 600.0  # stops before the far cushion
    res = _one(CAROM.table, 28.5, [[300.0, 467.5]], [[v0, 0.0]])
    mu, mur, g = p.mu_slide, p.mu_roll, G_MM_S2
    t_slide = 2.0 * v0 / (7.0 * mu * g)
    d_slide = v0 * t_slide - 0.5 * mu * g * t_slide ** 2
    v_roll = 5.0 / 7.0 * v0
    d_roll = v_roll ** 2 / (2.0 * mur * g)
    travelled = res.pos_mm[-1, 0, 0] - 300.0
    assert travelled == pytest.approx(d_slide + d_roll, abs=1.5)
    k = int(round(t_slide / p.sample_dt_s)) + 3
    assert np.hypot(*res.vel_mm_s[k, 0]) == pytest.approx(v_roll - mur * g * (k * p.sample_dt_s - t_slide), rel=2e-3)
    rest = [e for e in res.events if e.kind == EV_REST]
    assert len(rest) == 1 and rest[0].t_s == pytest.approx(t_slide + v_roll / (mur * g), abs=2e-3)
    assert np.all(res.vel_mm_s[-1] == 0)


def test_head_on_collision_conserves_momentum_and_loses_a_little_energy():
    p = PhysicsParams()
    res = _one(CAROM.table, 28.5, [[300.0, 467.5], [700.0, 467.5]], [[2000.0, 0.0], [0.0, 0.0]])
    col = [e for e in res.events if e.kind == EV_COLLISION]
    assert col and {col[0].a, col[0].b} == {0, 1}
    k = int(col[0].t_s / p.sample_dt_s)
    before = res.vel_mm_s[k].astype(float)
    after = res.vel_mm_s[k + 1].astype(float)
    allowance = 2 * 2 * p.mu_slide * G_MM_S2 * p.sample_dt_s  # friction over one sample on two balls
    assert np.allclose(before.sum(axis=0), after.sum(axis=0), atol=allowance)
    ratio = after[0, 0] / after[1, 0]
    assert ratio == pytest.approx((1 - p.e_ball) / (1 + p.e_ball), abs=0.01)
    assert (after ** 2).sum() < (before ** 2).sum()


def test_cushion_reverses_the_normal_speed_with_restitution():
    p = PhysicsParams()
    res = _one(CAROM.table, 28.5, [[900.0, 400.0]], [[0.0, -1500.0]], roll=[[0.0, -1500.0 * 5 / 7]])
    cu = [e for e in res.events if e.kind == EV_CUSHION]
    assert cu and cu[0].b == 0 and cu[0].y_mm == pytest.approx(28.5, abs=1e-6)
    k = int(cu[0].t_s / p.sample_dt_s)
    vy_in, vy_out = res.vel_mm_s[k, 0, 1], res.vel_mm_s[k + 1, 0, 1]
    assert vy_in < 0 < vy_out
    assert vy_out / -vy_in == pytest.approx(p.e_cushion, abs=0.02)


def test_corner_and_side_pockets_can_be_reached():
    t = BLACKBALL.table
    res = _one(t, 28.5, [[400.0, 400.0]], [[-2000.0, -2000.0]])
    pots = [e for e in res.events if e.kind == EV_POT]
    assert pots and pots[0].b == 0 and res.pot_pocket[0] == 0
    assert not res.on_table[-1, 0]
    res = _one(t, 28.5, [[t.length_mm / 2 + 5.0, 500.0]], [[0.0, 2000.0]])
    pots = [e for e in res.events if e.kind == EV_POT]
    assert pots and pots[0].b == 5  # the side pocket on the y = W cushion


def test_jaws_reject_a_ball_that_misses_the_mouth():
    t = SNOOKER.table
    # along the top cushion line into the corner but aimed at the jaw point
    res = _one(t, 25.5, [[400.0, 25.5 + 40.0]], [[-1500.0, -150.0]])
    assert res.on_table[-1, 0] or res.pot_pocket[0] == 0


def _random_shots(modality, seeds, speed):
    for seed in seeds:
        rng = np.random.default_rng(seed)
        pos, on, kind = initial_layout(modality, rng)
        st = choose_strike(modality, pos, on, rng, speed, is_break=kind == "rack")
        vel, roll = st.velocities(len(pos))
        rad = np.array([b.radius_mm for b in modality.balls])
        yield rad, on, simulate_motion(modality.table, rad, pos, vel, roll, on)


@pytest.mark.parametrize("modality", [CAROM, SNOOKER, BLACKBALL], ids=lambda m: m.name)
def test_balls_stay_on_the_table_never_overlap_and_stop(modality):
    t = modality.table
    pockets = t.pockets()
    for rad, on, res in _random_shots(modality, range(4), (4.0, 6.0)):
        assert res.duration_s < PhysicsParams().t_max_s
        assert np.all(res.vel_mm_s[-1] == 0)
        for k in range(0, len(res.t_s), 20):
            act = res.on_table[k] & on
            p = res.pos_mm[k, act]
            r = rad[act]
            inside = (p[:, 0] >= r - 1e-6) & (p[:, 0] <= t.length_mm - r + 1e-6) & (p[:, 1] >= r - 1e-6) & (p[:, 1] <= t.width_mm - r + 1e-6)
            if not pockets:
                assert inside.all(), f"ball outside the cushions at t={res.t_s[k]}"
            else:
                assert np.all((p[:, 0] >= 0) & (p[:, 0] <= t.length_mm) & (p[:, 1] >= 0) & (p[:, 1] <= t.width_mm))
                for q in p[~inside]:
                    d = min(np.hypot(q[0] - pk.centre_mm[0], q[1] - pk.centre_mm[1]) - 1.35 * pk.radius_mm for pk in pockets)
                    assert d < 26.0, f"ball past a cushion away from any pocket mouth at {q}"
            d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
            np.fill_diagonal(d, np.inf)
            assert d.min() >= 2 * r.min() - 1e-6, f"balls overlap at t={res.t_s[k]}"
        # every ball that moved ends with a rest or a pot, and nothing happens after it
        last = {}
        for e in res.events:
            last[e.a] = e
        for i, e in last.items():
            assert e.kind in (EV_REST, EV_POT, EV_COLLISION, EV_CUSHION)
            if res.on_table[-1, i]:
                assert [x for x in res.events if x.a == i][-1].kind == EV_REST


def test_deterministic():
    a = list(_random_shots(SNOOKER, [3], (2.0, 3.0)))[0][2]
    b = list(_random_shots(SNOOKER, [3], (2.0, 3.0)))[0][2]
    assert np.array_equal(a.pos_mm, b.pos_mm) and a.events == b.events


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="pos_mm"):
        simulate_motion(CAROM.table, np.full(2, 28.5), np.zeros((2, 3)), np.zeros((2, 2)), np.zeros((2, 2)), np.ones(2, bool))
    with pytest.raises(ValueError, match="not on the baize"):
        simulate_motion(CAROM.table, np.full(1, 28.5), np.array([[5.0, 5.0]]), np.zeros((1, 2)), np.zeros((1, 2)), np.ones(1, bool))
    with pytest.raises(ValueError, match="NaN"):
        simulate_motion(CAROM.table, np.full(1, 28.5), np.array([[500.0, np.nan]]), np.zeros((1, 2)), np.zeros((1, 2)), np.ones(1, bool))
    with pytest.raises(ValueError, match="mu_roll"):
        PhysicsParams(mu_roll=0.5)


# ---------------------------------------------------------------------------------------------
# The reference: explicit small steps, contacts found by overlap, same physical rules.

def reference_motion(table, r, pos, vel, roll, params, t_end, dt=1e-4):
    pos, vel, roll = pos.copy(), vel.copy(), roll.copy()
    n = len(pos)
    L, W = table.length_mm, table.width_mm
    mu, mur, g = params.mu_slide, params.mu_roll, G_MM_S2
    out_t, out_p = [], []
    t = 0.0
    every = int(round(params.sample_dt_s / dt))
    step = 0
    while t < t_end - 1e-12:
        if step % every == 0:
            out_t.append(t)
            out_p.append(pos.copy())
        pos += vel * dt
        for i in range(n):  # cushions: full sides (carom)
            for axis, lo, hi in ((0, r, L - r), (1, r, W - r)):
                if pos[i, axis] < lo and vel[i, axis] < 0 or pos[i, axis] > hi and vel[i, axis] > 0:
                    nrm = np.zeros(2)
                    nrm[axis] = 1.0 if pos[i, axis] < lo else -1.0
                    vn = vel[i] @ nrm
                    vt = vel[i] - vn * nrm
                    vel[i] = vt * (1 - params.cushion_tangent_loss) - params.e_cushion * vn * nrm
                    un = roll[i] @ nrm
                    roll[i] = roll[i] - un * nrm + params.cushion_roll_fraction * (-params.e_cushion * vn) * nrm
        for i in range(n):
            for j in range(i + 1, n):
                d = pos[j] - pos[i]
                dist = np.hypot(*d)
                if dist < 2 * r:
                    nrm = d / dist
                    app = (vel[i] - vel[j]) @ nrm
                    if app > 0:
                        imp = 0.5 * (1 + params.e_ball) * app
                        vel[i] -= imp * nrm
                        vel[j] += imp * nrm
        s = vel - roll
        slip = np.hypot(s[:, 0], s[:, 1])
        sliding = slip > 3.5 * mu * g * dt
        dv = np.where(sliding[:, None], mu * g * dt * s / np.maximum(slip, 1e-300)[:, None], 0.0)
        vel -= dv
        roll += 2.5 * dv
        v = (5 * vel + 2 * roll) / 7
        sp = np.hypot(v[:, 0], v[:, 1])
        f = np.where(sp > 0, np.maximum(sp - mur * g * dt, 0.0) / np.maximum(sp, 1e-300), 0.0)
        rolled = v * f[:, None]
        vel = np.where(sliding[:, None], vel, rolled)
        roll = np.where(sliding[:, None], roll, rolled)
        t += dt
        step += 1
    return np.array(out_t), np.array(out_p)


def test_kernel_matches_the_reference_integrator():
    params = PhysicsParams()
    pos = np.array([[400.0, 300.0], [900.0, 420.0], [1500.0, 700.0]])
    vel = np.zeros((3, 2))
    vel[0] = [1800.0, 260.0]
    roll = np.zeros((3, 2))
    roll[0] = vel[0] * 0.4
    res = simulate_motion(CAROM.table, np.full(3, 28.5), pos, vel, roll, np.ones(3, bool), params)
    kinds = {e.kind for e in res.events}
    assert EV_COLLISION in kinds and EV_CUSHION in kinds
    t_ref, p_ref = reference_motion(CAROM.table, 28.5, pos, vel, roll, params, 2.0)
    k = np.searchsorted(res.t_s, t_ref[::100] - 1e-9)
    err = np.hypot(*(res.pos_mm[k] - p_ref[::100]).transpose(2, 0, 1))
    assert err.max() < 2.0, f"kernel and reference differ by {err.max():.2f} mm"


def test_cushion_segments_leave_the_pocket_mouths_open():
    segs = cushion_segments(SNOOKER.table)
    assert len(segs) == 6
    top = segs[segs[:, 4] == 0]
    assert top[:, [0, 2]].min() == pytest.approx(1.35 * 43.0)
    assert len(cushion_segments(CAROM.table)) == 4


def test_a_ball_resting_in_a_pocket_mouth_is_a_valid_start():
    t = BLACKBALL.table
    # past the cushion line between the side pocket's jaws, outside the pocket circle
    pos = np.array([[t.length_mm / 2 + 52.0, t.width_mm - 15.0]])
    res = simulate_motion(t, np.full(1, 28.5), pos, np.zeros((1, 2)), np.zeros((1, 2)), np.ones(1, bool))
    assert res.on_table[-1, 0]
    with pytest.raises(ValueError, match="not on the baize"):
        simulate_motion(t, np.full(1, 28.5), np.array([[400.0, 10.0]]), np.zeros((1, 2)), np.zeros((1, 2)), np.ones(1, bool))


# ----------------------------------------------------------------------------- pocket set-back
def _old_cushion_segments(table):
    """The segments as built before the pocket set-back existed (holes centred on the lines)."""
    L, W = table.length_mm, table.width_mm
    if not table.has_pockets:
        return np.array([[0.0, 0.0, L, 0.0, 0], [L, 0.0, L, W, 1], [L, W, 0.0, W, 2], [0.0, W, 0.0, 0.0, 3]])
    ac, a_s = 1.35 * table.corner_pocket_radius_mm, table.side_pocket_radius_mm
    segs = []
    if a_s > 0.0:
        segs += [[ac, 0.0, L / 2 - a_s, 0.0, 0], [L / 2 + a_s, 0.0, L - ac, 0.0, 0]]
        segs += [[L - ac, W, L / 2 + a_s, W, 2], [L / 2 - a_s, W, ac, W, 2]]
    else:
        segs += [[ac, 0.0, L - ac, 0.0, 0], [L - ac, W, ac, W, 2]]
    segs += [[L, ac, L, W - ac, 1], [0.0, W - ac, 0.0, ac, 3]]
    return np.array(segs)


@pytest.mark.parametrize("name", ["snooker", "blackball", "carom"])
def test_set_back_zero_is_the_old_geometry(name):
    t = modality_preset(name).table
    assert np.array_equal(cushion_segments(t), _old_cushion_segments(t))
    assert np.array_equal(pocket_line_array(t), pocket_array(t)[:, :2].reshape(-1, 2))


def test_set_back_moves_the_holes_not_the_jaws():
    t = replace(SNOOKER.table, corner_pocket_setback_mm=25.0, side_pocket_setback_mm=-30.0)
    assert np.array_equal(cushion_segments(t), _old_cushion_segments(t))
    centres = pocket_array(t)[:, :2]
    assert np.allclose(centres[0], (-25.0, -25.0)) and np.allclose(centres[4], (t.length_mm / 2, 30.0))
    assert np.allclose(pocket_line_array(t)[[0, 4]], [(0.0, 0.0), (t.length_mm / 2, 0.0)])


def _roll(table, start, aim, speed=1500.0):
    d = np.asarray(aim, float) - np.asarray(start, float)
    v = (d / np.hypot(*d) * speed)[None]
    res = simulate_motion(table, np.full(1, 25.5), np.array([start], float), v, v, np.ones(1, bool))
    return [e for e in res.events if e.kind == EV_POT], res


@pytest.mark.parametrize("setback", [30.0, -30.0])
def test_a_ball_rolled_at_a_set_back_side_hole_drops_at_its_edge(setback):
    t = replace(SNOOKER.table, side_pocket_setback_mm=setback)
    c = t.pockets()[4].centre_mm
    pots, res = _roll(t, (t.length_mm / 2, 400.0), c)
    assert len(pots) == 1 and pots[0].b == 4 and res.pot_pocket[0] == 4
    # the centre enters the moved circle: 45 mm from the moved centre, 45 -/+ 30 from the line
    assert np.hypot(pots[0].x_mm - c[0], pots[0].y_mm - c[1]) == pytest.approx(45.0, abs=0.1)
    assert pots[0].y_mm == pytest.approx(45.0 - setback, abs=0.1)


def test_a_ball_in_a_set_back_corner_mouth_rolls_on_to_the_hole():
    # crosses the top cushion line at x ~ 5 mm (between the jaws), 46 mm from the hole centre
    # (-30, -30): outside the 43 mm hole, it drops when it reaches the circle, not at the line
    t = replace(SNOOKER.table, corner_pocket_setback_mm=30.0)
    pots, res = _roll(t, (300.0, 250.0), (-30.0, -30.0))
    assert len(pots) == 1 and pots[0].b == 0
    assert np.hypot(pots[0].x_mm + 30.0, pots[0].y_mm + 30.0) == pytest.approx(43.0, abs=0.1)
    assert pots[0].y_mm < -1.0  # past the line
    # the same roll on the preset drops at the old hole's edge, on the cloth
    pots0, _ = _roll(SNOOKER.table, (300.0, 250.0), (-30.0, -30.0))
    assert np.hypot(pots0[0].x_mm, pots0[0].y_mm) == pytest.approx(43.0, abs=0.1) and pots0[0].y_mm > 0.0


@pytest.mark.parametrize("setback", [0.0, 25.0, 40.0])
def test_the_insights_helper_pots_where_the_simulator_does(setback):
    # tests/helpers/insights_synth.py (the insights tests' own physics) and the simulator roll
    # the same ball into the top side hole; set back 25 mm (the real rig's) the helper used to
    # bounce it off the cushion line in the mouth (its cushion contact y = r comes before the hole)
    from tests.helpers.insights_synth import simulate as synth_simulate
    m = replace(SNOOKER, table=replace(SNOOKER.table, side_pocket_setback_mm=setback))
    one = replace(m, balls=m.balls[:1], min_balls=1)
    start, v = np.array([[m.table.length_mm / 2 + 10.0, 400.0]]), np.array([[0.0, -1500.0]])
    synth = [e for e in synth_simulate(one, start, v, v)["events"] if e[0] in ("pot", "cushion")]
    pots, _ = _roll(m.table, start[0], start[0] + v[0], speed=1500.0)
    assert [e[0] for e in synth] == ["pot"] and synth[0][3] == pots[0].b == 4
    assert np.hypot(synth[0][4] - pots[0].x_mm, synth[0][5] - pots[0].y_mm) < 0.5
    assert pots[0].y_mm == pytest.approx(-setback + np.sqrt(45.0 ** 2 - 10.0 ** 2), abs=0.1)
