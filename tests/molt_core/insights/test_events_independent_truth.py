"""The events on the independent renders' TRUE tracks (../shared/synthdata/independent-renders,
its README): each shot clip's gt.json balls, 0.3 px of Gaussian noise added (the same
displacement in table mm), analysed as a tracked shot would be, and scored against the truth's
contact log (molt_core.metrics_events, 2 frames). This measures the event detection alone,
apart from the tracker: double contacts in a corner, fast bounces the exposure blurred, a ball
struck into a cushion and off it between two frames, a ball meeting another on its way off a
cushion. The non-break shots of each tier: precision at least 0.97, recall at least 0.955
(realistic, 74 of its 77 events) and 0.94 (hard, 130 of 138). P / R before the corner, blur,
way-out readings on this draw: realistic 0.973 / 0.948, hard 0.984 / 0.913; with them 0.974 /
0.961 and 0.992 / 0.949 (issue 14's bar, 0.95 on both, is for the tracker's tracks)."""
import collections
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from molt_core.insights import analyse_shot
from molt_core.metrics_events import score_events
from molt_core.shot import BallTrack, shot_from_dict
from molt_core.table import modality_preset

INDEPENDENT = Path(__file__).resolve().parents[3].parent / "shared" / "synthdata" / "independent-renders"
NOISE_PX = 0.3
MIN_PRECISION = 0.97
MIN_RECALL = {"realistic": 0.955, "hard": 0.94}


def _noisy_truth(truth, mod, rng):
    """The truth's tracks, its numeric ids named as the modality's balls of their colour (in
    order), with NOISE_PX of noise; (shot, {true id: molt id})."""
    pool = collections.defaultdict(list)
    for b in mod.balls:
        pool[b.colour].append(b.id)
    ident, balls = {}, []
    # the image scale along the balls' paths (mm per px; the moving balls')
    paths = [(np.linalg.norm(np.diff(b.xy_mm, axis=0), axis=1).sum(), np.linalg.norm(np.diff(b.xy_px, axis=0), axis=1).sum())
             for b in truth.balls if len(b.frames) > 1]
    mm_per_px = float(np.median([mm / px for mm, px in paths if px > 50.0]))
    for b in truth.balls:
        mid = pool[b.colour].pop(0)
        ident[b.id] = mid
        e = rng.normal(0.0, NOISE_PX, b.xy_px.shape)
        balls.append(BallTrack(mid, b.colour, b.radius_px, b.frames, b.xy_px + e, b.xy_mm + e * mm_per_px,
                               b.z_mm, b.potted))
    return dataclasses.replace(truth, balls=balls, extra={}), ident


@pytest.mark.parametrize("tier", ["realistic", "hard"])
def test_events_on_the_true_tracks_of_the_independent_shots_reach_the_bar(tier):
    if not INDEPENDENT.is_dir():
        pytest.skip(f"independent renders folder {INDEPENDENT} is absent (it is not part of a clone)")
    clips = sorted(p for p in INDEPENDENT.glob(f"*_{tier}_shot0*") if (p / "gt.json").is_file())
    if not clips:
        pytest.skip(f"no {tier} shot clips in {INDEPENDENT}")
    t = p = m = 0
    missed = []
    for clip in clips:
        truth = shot_from_dict(json.loads((clip / "gt.json").read_text(encoding="utf-8")))
        if "break" in [s.get("kind") for s in truth.extra.get("shots", [])]:
            continue   # breaks are measured, not held to the bar (issue 14)
        mod = modality_preset(truth.modality)
        shot, ident = _noisy_truth(truth, mod, np.random.default_rng(0))
        _, events, _ = analyse_shot(shot, mod)
        s = score_events(truth.extra["events"], events, ident, tol_frames=2)
        t, p, m = t + s["true"], p + s["predicted"], m + s["matched"]
        missed += [(clip.name, x["class"], x["frame"]) for x in s["missed"]]
    assert t > 50, (tier, t)                                     # the clips are there
    assert m / p >= MIN_PRECISION and m / t >= MIN_RECALL[tier], (tier, f"P {m / p:.3f} R {m / t:.3f} of {t}", missed)
