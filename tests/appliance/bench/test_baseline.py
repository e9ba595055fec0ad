"""The accuracy gate: molt on one short rendered shot per modality (realistic tier) must not fall
below tests/baselines/bench.json beyond its tolerance."""
import copy

import pytest

from appliance.bench import baseline


def test_regressions_are_detected_beyond_the_tolerance():
    base = {"tolerance": {"idf1": 0.01, "mota": 0.01, "jaccard": 0.02, "motp_px": 0.1, "id_switches": 1},
            "clips": {"a": {"idf1": 0.99, "mota": 0.98, "motp_px": 0.4, "jaccard": 0.9, "id_switches": 1}}}
    same = copy.deepcopy(base["clips"])
    assert baseline.regressions(base, same) == []
    better = {"a": {"idf1": 1.0, "mota": 1.0, "motp_px": 0.2, "jaccard": 0.95, "id_switches": 0}}
    assert baseline.regressions(base, better) == []
    within = {"a": {"idf1": 0.981, "mota": 0.971, "motp_px": 0.49, "jaccard": 0.881, "id_switches": 2}}
    assert baseline.regressions(base, within) == []
    worse = {"a": {"idf1": 0.97, "mota": 0.96, "motp_px": 0.6, "jaccard": 0.85, "id_switches": 3}}
    msgs = baseline.regressions(base, worse)
    assert len(msgs) == 5 and any("idf1 0.9700 < baseline 0.9900" in m for m in msgs)
    assert baseline.regressions(base, {}) == ["a: not measured"]


def test_baseline_file_names_its_problems(tmp_path):
    with pytest.raises(ValueError, match="baseline not found"):
        baseline.load_baseline(tmp_path / "none.json")
    p = tmp_path / "b.json"
    p.write_text('{"clips": {}}')
    with pytest.raises(ValueError, match="missing key 'tolerance'"):
        baseline.load_baseline(p)


def test_molt_does_not_regress_on_the_gate_clips():
    base = baseline.load_baseline()
    assert set(base["clips"]) == {c.name for c in baseline.baseline_plan()}
    current = baseline.baseline_pass()
    problems = baseline.regressions(base, current)
    assert not problems, "molt regressed against tests/baselines/bench.json:\n" + "\n".join(problems)
