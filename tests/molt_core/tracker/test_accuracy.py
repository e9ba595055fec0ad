"""Accuracy gate: MOLT on rendered shots (molt_core.sim), initialised from the truth at frame 0,
scored by molt_core.metrics. The baseline below is checked in; a regression fails the build.

The full table (every modality, clean/realistic/hard renders, peers) is ``make bench``; these two
clips are a heavy snooker shot (22 balls) and a fast hard-tier carom shot.
"""
import numpy as np
import pytest

from molt_core.sim import simulate_shot
from molt_core.tracker.bench import evaluate_sim

# Figures of molt as shipped on these clips when the baseline was taken, and the floor (or
# ceiling, for MOTP) a run must keep: the targets, and no more than a small slack below
# the baseline.
BASELINE = {
    ("snooker", 4, "realistic"): {"idf1": 1.0, "mota": 1.0, "motp_px": 0.17, "jaccard": 0.975},
    ("carom", 3, "hard"): {"idf1": 1.0, "mota": 1.0, "motp_px": 0.08, "jaccard": 0.971},
}
TARGETS = {
    "realistic": {"idf1": 0.995, "mota": 0.99, "motp_px": 0.5, "jaccard": 0.90},
    "hard": {"idf1": 0.98, "mota": 0.97, "motp_px": 1.0, "jaccard": 0.80},
}
SLACK = {"idf1": 0.005, "mota": 0.01, "motp_px": 0.15, "jaccard": 0.03}
# The paper-faithful baseline on the snooker clip (it is the baseline we beat, not a target).
PAPER_SNOOKER = {"idf1": 0.62, "mota": 0.40, "motp_px": 1.29, "jaccard": 0.43}


@pytest.fixture(scope="module")
def clips():
    return {key: simulate_shot(key[0], key[1], key[2]) for key in BASELINE}


@pytest.mark.parametrize("key", list(BASELINE), ids=lambda k: f"{k[0]}-{k[1]}-{k[2]}")
def test_shipped_keeps_its_baseline_and_the_targets(clips, key):
    r = evaluate_sim(key[0], key[1], key[2], "shipped", clip=clips[key])
    base = BASELINE[key]
    goal = TARGETS[key[2]]
    for name in ("idf1", "mota", "jaccard"):
        floor = max(goal[name], base[name] - SLACK[name])
        assert r[name] >= floor, f"{name} {r[name]:.4f} below {floor:.4f} on {key}"
    ceiling = min(goal["motp_px"], base["motp_px"] + SLACK["motp_px"])
    assert r["motp_px"] <= ceiling, f"MOTP {r['motp_px']:.3f} px above {ceiling:.3f} on {key}"
    assert r["id_switches"] == 0
    q = r["quality"]
    assert q["mode"] == "shipped" and 0.95 <= q["confidence"] <= 1.0


def test_shipped_beats_the_paper_faithful_mode_on_every_metric(clips):
    key = ("snooker", 4, "realistic")
    ship = evaluate_sim(*key, "shipped", clip=clips[key])
    paper = evaluate_sim(*key, "paper", clip=clips[key])
    assert ship["idf1"] > paper["idf1"] + 0.2 and ship["mota"] > paper["mota"] + 0.3
    assert ship["motp_px"] < paper["motp_px"] / 2 and ship["jaccard"] > paper["jaccard"] + 0.3
    # the paper as written stays what it was: a drift either way means the baseline changed
    for name, value in PAPER_SNOOKER.items():
        assert paper[name] == pytest.approx(value, abs=0.15), (name, paper[name])


@pytest.mark.parametrize("key", list(BASELINE), ids=lambda k: f"{k[0]}-{k[1]}-{k[2]}")
def test_circle_fit_shows_its_worth(clips, key):
    """The circle_fit improvement on its own: centres from the balls' silhouettes instead of
    their colour centroids (0.26 -> 0.17 px and 0.16 -> 0.08 px when it was added)."""
    on = evaluate_sim(*key, "shipped", clip=clips[key])
    off = evaluate_sim(*key, "shipped", clip=clips[key], circle_fit=False)
    assert on["motp_px"] < 0.75 * off["motp_px"], (on["motp_px"], off["motp_px"])
    assert on["jaccard"] >= off["jaccard"] - 0.002 and on["idf1"] >= off["idf1"] and on["mota"] >= off["mota"]


def test_truth_initialised_tracks_cover_every_frame(clips):
    key = ("carom", 3, "hard")
    clip = clips[key]
    from molt_core.geometry import BaizeGeometry
    from molt_core.tracker import MoltParams
    from molt_core.tracker.bench import track_truth_start

    geom = BaizeGeometry(tuple(map(tuple, np.asarray(clip.truth.corners_px).tolist())), tuple(clip.truth.size_mm))
    tr, _ = track_truth_start(clip.truth, clip.frames, MoltParams.shipped("carom", geom.px_per_mm()))
    res = tr.result()
    assert set(res) == {b.id for b in clip.truth.balls}
    for ta in res.values():
        assert list(ta.frames) == list(range(len(clip.frames)))
        assert np.all(np.isfinite(ta.xy_px))


def test_still_green_on_green_baize_is_not_walked_off_its_place():
    """Realistic snooker seed 0, through the whole pipeline (detection, then MOLT): the green sits
    still on the green baize all shot, nothing hits it, and its weak colour match made it wander
    (mean 3.65 px off the truth, 13 % of frames within 2 px, before a still object ball that no
    ball could have hit was held at its lock when found within a radius of it: 2.41 px, 55 %)."""
    from molt_core.metrics import _positions
    from molt_core.pipeline import PipelineOptions, track_frames
    from molt_core.table import modality_preset

    clip = simulate_shot("snooker", 0, "realistic")
    shot = track_frames(clip.frames, modality_preset("snooker"), clip.fps, PipelineOptions(insights=False))
    frames = np.arange(clip.truth.n_frames)
    gids, gp, _ = _positions(clip.truth, frames)
    pids, pp, _ = _positions(shot, frames)
    truth = gp[:, gids.index("green")]
    assert np.all(truth == truth[0])  # the premise: the green never moves
    err = np.linalg.norm(pp[:, pids.index("green")] - truth, axis=1)
    assert np.all(np.isfinite(err))
    assert err.mean() < 3.0 and (err < 2.0).mean() > 0.4, (err.mean(), (err < 2.0).mean())
