"""Insights on the simulator's shots (molt_core.sim): its truth tracks with tracker-like noise
(0.4 px jitter, 2 % outliers of 1-2 px) against its own event list, per-frame speeds and
distances, and the three-cushion count of carom shots where the cue ball reaches both balls.

Only the truth is needed, not the rendered frames: the scene is planned and its truth built
without rendering when the simulator's internals allow it (a fraction of a second instead of
several seconds a clip), else through simulate_shot.
"""
import numpy as np
import pytest

pytest.importorskip("molt_core.sim")

from molt_core.insights import analyse_shot  # noqa: E402
from molt_core.shot import BallTrack, ShotTrack  # noqa: E402
from molt_core.table import modality_preset  # noqa: E402

SCORED = ("collision", "cushion", "pot")
FPS = 20.0


def _truth(name: str, seed: int, layout=None) -> ShotTrack:
    try:
        from molt_core.sim.session import build_scene
        from molt_core.sim.truth import build_truth
        _, tp, world, renderer = build_scene(name, seed, "realistic", (640, 480), FPS, layout)
        lead = 1.5 if tp.arm else 1.0
        plan = world.plan_shot(still_before_s=lead, lead_s=1.5, fps=FPS)
        n = int(np.floor((plan.t_end_s + 1.0) * FPS)) + 1
        return build_truth(world, renderer, plan, FPS, 0, n - 1, {"seed": seed, "tier": tp.name}, None)
    except (ImportError, AttributeError, TypeError):
        from molt_core.sim import simulate_shot
        return simulate_shot(name, seed, tier="clean", fps=FPS, layout=layout).truth


def _noisy(truth: ShotTrack, seed: int, px_per_mm: float, sigma_px: float = 0.4) -> ShotTrack:
    rng = np.random.default_rng(seed)
    balls = []
    for b in truth.balls:
        e = rng.normal(0.0, sigma_px, b.xy_px.shape)
        hit = rng.random(len(e)) < 0.02
        ang = rng.uniform(0.0, 2.0 * np.pi, len(e))
        e[hit] += np.column_stack([np.cos(ang), np.sin(ang)])[hit] * rng.uniform(1.0, 2.0, len(e))[hit, None]
        balls.append(BallTrack(b.id, b.colour, b.radius_px, b.frames, b.xy_px + e, b.xy_mm + e / px_per_mm, b.z_mm, b.potted))
    return ShotTrack(truth.modality, truth.fps, truth.frame_size, truth.n_frames, truth.corners_px, truth.size_mm,
                     balls, dict(truth.extra))


def _match(truth_events, events, tol=2):
    used, missed = set(), []
    for e in truth_events:
        if e["type"] not in SCORED:
            continue
        hit = next((k for k, d in enumerate(events) if k not in used and d["type"] == e["type"]
                    and set(d["balls"]) == set(e["balls"]) and abs(d["frame"] - e["frame"]) <= tol
                    and d.get("cushion") == e.get("cushion") and d.get("pocket") == e.get("pocket")), None)
        if hit is None:
            missed.append(e)
        else:
            used.add(hit)
    return len(used), missed, [d for k, d in enumerate(events) if d["type"] in SCORED and k not in used]


def _isolated(e, truth_events):
    """No other contact of the same ball within 1.6 frames (nothing to tell them apart by)."""
    return not any(o is not e and o["type"] in SCORED + ("strike",) and set(o["balls"]) & set(e["balls"])
                   and abs(o["t_s"] - e["t_s"]) * FPS < 1.6 for o in truth_events)


@pytest.mark.parametrize("name,seeds,layout", [("blackball", range(0, 7), "midgame"), ("carom", range(0, 5), None),
                                               ("snooker", range(0, 5), "midgame")])
def test_sim_shots_events_speeds_distances(name, seeds, layout):
    mod = modality_preset(name)
    ppm = mod.camera.px_per_mm(640)
    found = isolated_missed = isolated_total = 0
    frame_err, dist_ok = [], []
    for seed in seeds:
        truth = _truth(name, seed, layout)
        _, events, summary = analyse_shot(_noisy(truth, seed, ppm), mod)
        tev = truth.extra["events"]
        f, missed, invented = _match(tev, events)
        assert not invented, (name, seed, invented)
        found += f
        isolated_total += sum(1 for e in tev if e["type"] in SCORED and _isolated(e, tev))
        isolated_missed += sum(1 for e in missed if _isolated(e, tev))
        strike = next(e for e in tev if e["type"] == "strike")
        assert summary["cue_ball"] == strike["balls"][0]
        assert abs(summary["strike"]["frame"] - strike["frame"]) <= 2
        sim = truth.extra["sim"]
        for b in truth.balls:
            mine = summary["balls"][b.id]
            if sim["distance_mm"][b.id] == 0.0:
                assert not mine["moved"] and not any(b.id in e["balls"] for e in events), (name, seed, b.id)
                continue
            if sim["distance_mm"][b.id] > 50.0:
                dist_ok.append(abs(mine["distance_mm"] - sim["distance_mm"][b.id]) <= 0.02 * sim["distance_mm"][b.id])
            near = [e["t_s"] * FPS for e in tev if b.id in e["balls"]]
            speeds = sim["ball_speed_mps"][b.id]
            for fr, v in mine.get("speed_m_s", []):
                if speeds[fr] > 0.1 and all(abs(fr - x) > 1.5 for x in near):
                    frame_err.append(abs(v - speeds[fr]) / speeds[fr])
    assert isolated_missed <= max(1, 0.06 * isolated_total), (found, isolated_missed, isolated_total)
    assert np.median(frame_err) < 0.01 and np.percentile(frame_err, 90) < 0.05
    assert np.mean(dist_ok) >= 0.85


def _three_cushion_truth(events):
    cue = next(e for e in events if e["type"] == "strike")["balls"][0]
    hit, cushions, before = [], 0, None
    for e in events:
        if cue not in e["balls"]:
            continue
        if e["type"] == "cushion":
            cushions += 1
        elif e["type"] == "collision":
            other = [b for b in e["balls"] if b != cue][0]
            if other not in hit:
                hit.append(other)
                if len(hit) == 2:
                    before = cushions
    return cue, hit, before


# Carom shots of the simulator in which the cue ball reaches both object balls (seeds found by
# scanning 0-119); a seed that no longer does so (the simulator changed) is passed over.
BOTH_BALLS = (19, 22, 25, 27, 34, 43, 61, 65, 66, 70, 74, 95, 105, 118)


def test_three_cushion_count_on_sim_carom_shots():
    mod = modality_preset("carom")
    ppm = mod.camera.px_per_mm(640)
    right = total = 0
    for seed in BOTH_BALLS:
        truth = _truth("carom", seed)
        cue, hit, before = _three_cushion_truth(truth.extra["events"])
        if len(hit) < 2:
            continue
        _, _, summary = analyse_shot(_noisy(truth, seed, ppm), mod)
        c = summary["carom"]
        total += 1
        ok = (summary["cue_ball"] == cue and [c["first_object"], c["second_object"]] == hit[:2]
              and c["cushions_before_second"] == before and c["point_made"] == (before >= 3))
        right += ok
    if total < 5:
        pytest.skip(f"only {total} simulator carom shots reach both balls with these seeds")
    assert right >= 0.9 * total, (right, total)


def test_break_shots_never_move_still_balls():
    """A rack break (dozens of contacts inside a frame or two) is not resolvable at 20 fps; what
    must hold: the strike, and nothing attributed to a ball that never moved."""
    for name, seed in (("blackball", 1), ("snooker", 2)):
        mod = modality_preset(name)
        truth = _truth(name, seed, "rack")
        _, events, summary = analyse_shot(_noisy(truth, seed, mod.camera.px_per_mm(640)), mod)
        strike = next(e for e in truth.extra["events"] if e["type"] == "strike")
        assert summary["cue_ball"] == strike["balls"][0] and abs(summary["strike"]["frame"] - strike["frame"]) <= 2
        for b in truth.balls:
            if truth.extra["sim"]["distance_mm"][b.id] == 0.0:
                assert not any(b.id in e["balls"] for e in events), (name, b.id)
