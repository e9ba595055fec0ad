"""The accuracy gate over randomised looks (tier ``looks``: the realistic camera and player, the
cloth, balls, lamps, camera figures and ball diameters drawn from the seed): a few shots through
the whole pipeline, compared with the checked-in baseline tests/baselines/accuracy_looks.json.
A drop beyond the tolerance fails; so does a look that is no longer the one the baseline was
measured on. After a deliberate change, regenerate the baseline with

    .venv/bin/python -m appliance.bench.pipeline_accuracy --tier looks --seeds 4 --json tests/baselines/accuracy_looks.json

The baseline also holds the looks the tracker fails on today (carom seed 0: the yellow in the
dim far corner of a one-lamp green table; carom seed 3: a dim white on red cloth; blackball
seed 1: a red on red cloth); they are listed, not gated, until the tracker finds them.
"""
import json
from pathlib import Path

import pytest

pytest.importorskip("molt_core.detect")
pytest.importorskip("molt_core.tracker")
pytest.importorskip("molt_core.sim")

from appliance.bench.pipeline_accuracy import format_table, run_tier, summarise  # noqa: E402

BASELINE = Path(__file__).resolve().parents[2] / "baselines" / "accuracy_looks.json"
# One clip per game, each on another cloth and lamp count: blackball seed 1 (red cloth, a red
# ball lost today: the gate keeps the rest), carom seed 2 (blue, 2 lamps), snooker seed 0
# (grey, one lamp, MOTP 1 px).
GATE = (("blackball", 1, "red"), ("carom", 2, "blue"), ("snooker", 0, "grey"))
TOLERANCE = {"idf1": 0.02, "mota": 0.02, "jaccard": 0.03, "motp_px": 0.15}


def _baseline():
    data = json.loads(BASELINE.read_text())
    return {(r["modality"], r["seed"]): r for r in data["clips"]}, data


def test_baseline_covers_every_cloth_and_is_consistent():
    rows, data = _baseline()
    assert data["tier"] == "looks" and not data["paper_faithful"]
    assert {r["look"]["cloth"] for r in data["clips"]} == {"green", "olive", "blue", "red", "grey", "purple"}
    for name, seed, cloth in GATE:
        assert rows[(name, seed)]["look"]["cloth"] == cloth, f"{name} seed {seed}: the look changed: regenerate"
    again = summarise(data["clips"])
    for k in ("idf1", "mota", "jaccard"):
        assert again["all"][k] == pytest.approx(data["summary"]["all"][k], abs=1e-9)


@pytest.mark.parametrize("name,seed,cloth", GATE)
def test_accuracy_over_randomised_looks_does_not_regress(name, seed, cloth):
    rows, _ = _baseline()
    base = rows[(name, seed)]
    got = run_tier([name], [seed], "looks")
    row = got["clips"][0]
    print(format_table(got))
    assert row["look"] == base["look"], "the look drawn for this seed changed: regenerate the baseline"
    assert row["n_frames"] == base["n_frames"], "the simulator renders another clip for this seed: regenerate the baseline"
    assert "error" not in row, row.get("error")
    for k in ("idf1", "mota", "jaccard"):
        assert row[k] >= base[k] - TOLERANCE[k], f"{name} seed {seed} ({cloth}): {k} {row[k]:.4f} < baseline {base[k]:.4f}"
    assert row["motp_px"] <= base["motp_px"] + TOLERANCE["motp_px"], \
        f"{name} seed {seed} ({cloth}): MOTP {row['motp_px']:.3f} px > baseline {base['motp_px']:.3f}"
    assert set(row["lost_balls"]) <= set(base["lost_balls"]), f"{name} seed {seed}: newly lost {row['lost_balls']}"


def test_a_look_is_asked_for_by_name():
    with pytest.raises(ValueError, match="unknown look 'shiny'"):
        run_tier(["carom"], [0], "realistic", look="shiny")
