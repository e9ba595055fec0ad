"""The accuracy gate: a few rendered realistic shots (one per modality) through the whole
pipeline, compared with the checked-in baseline tests/baselines/accuracy.json. A drop beyond
the tolerance fails. After a deliberate change, regenerate the baseline with

    .venv/bin/python -m appliance.bench.pipeline_accuracy --tier realistic --seeds 3 --json tests/baselines/accuracy.json
"""
import json
from pathlib import Path

import pytest

pytest.importorskip("molt_core.detect")
pytest.importorskip("molt_core.tracker")
pytest.importorskip("molt_core.sim")

from appliance.bench.pipeline_accuracy import format_table, meets_targets, run_tier, summarise  # noqa: E402

BASELINE = Path(__file__).resolve().parents[2] / "baselines" / "accuracy.json"
# One clip per modality, other seeds than the bench gate (tests/baselines/bench.json) uses.
GATE = (("carom", 2), ("blackball", 2), ("snooker", 0))
# How far a figure may fall below its baseline (float differences across platforms, not more).
TOLERANCE = {"idf1": 0.02, "mota": 0.02, "jaccard": 0.03, "motp_px": 0.15}


def _baseline():
    data = json.loads(BASELINE.read_text())
    return {(r["modality"], r["seed"], r["tier"]): r for r in data["clips"]}, data


def test_baseline_file_is_complete_and_consistent():
    rows, data = _baseline()
    assert data["tier"] == "realistic" and not data["paper_faithful"]
    for name, seed in GATE:
        assert (name, seed, "realistic") in rows, f"baseline has no {name} seed {seed}: regenerate it"
    # The summary stored is the one its rows give.
    again = summarise(data["clips"])
    for k in ("idf1", "mota", "motp_px", "jaccard"):
        assert again["all"][k] == pytest.approx(data["summary"]["all"][k], abs=1e-9)


@pytest.mark.parametrize("name,seed", GATE)
def test_accuracy_does_not_regress(name, seed):
    rows, _ = _baseline()
    base = rows[(name, seed, "realistic")]
    got = run_tier([name], [seed], "realistic")
    row = got["clips"][0]
    print(format_table(got))
    assert row["n_frames"] == base["n_frames"], "the simulator renders another clip for this seed: regenerate the baseline"
    assert "error" not in row, row.get("error")
    for k in ("idf1", "mota", "jaccard"):
        assert row[k] >= base[k] - TOLERANCE[k], f"{name} seed {seed}: {k} {row[k]:.4f} < baseline {base[k]:.4f}"
    assert row["motp_px"] <= base["motp_px"] + TOLERANCE["motp_px"], \
        f"{name} seed {seed}: MOTP {row['motp_px']:.3f} px > baseline {base['motp_px']:.3f}"


def test_targets_are_checked_the_right_way_round():
    assert meets_targets({"idf1": 0.99, "mota": 0.98, "motp_px": 0.5, "jaccard": 0.9}) == \
        {"idf1": True, "mota": True, "motp_px": True, "jaccard": True}
    assert meets_targets({"idf1": 0.97, "mota": 0.98, "motp_px": 1.5, "jaccard": None}) == \
        {"idf1": False, "mota": True, "motp_px": False, "jaccard": False}
    with pytest.raises(ValueError, match="tier 'muddy'"):
        run_tier(["carom"], [0], "muddy")
    with pytest.raises(ValueError, match="modality 'pool'"):
        run_tier(["pool"], [0])
