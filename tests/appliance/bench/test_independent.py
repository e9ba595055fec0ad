"""The independent renders (../shared/synthdata/independent-renders, another renderer and
physics engine): molt on a few short clips must not fall below tests/baselines/independent.json
beyond its tolerance, and the bench's block scores and summarises them."""
import json

import pytest

from appliance.bench import baseline, independent

FOLDER = independent.default_folder()
needs_clips = pytest.mark.skipif(not all((FOLDER / c / "video.avi").is_file() for c in independent.GATE_CLIPS),
                                 reason=f"the independent renders are absent ({FOLDER})")


def test_gate_baseline_names_every_gate_clip():
    base = baseline.load_baseline(independent.GATE_BASELINE)
    assert set(base["clips"]) == set(independent.GATE_CLIPS)
    for figs in base["clips"].values():
        assert set(figs) == set(independent.GATE_FIGURES)


def test_clip_selection_reads_names_and_skips_incomplete_folders(tmp_path):
    for name in ("snooker_hard_shot01_s1", "carom_realistic_session01_s1", "carom_realistic_shot00_s1", "notes"):
        (tmp_path / name).mkdir()
    for name in ("snooker_hard_shot01_s1", "carom_realistic_session01_s1"):
        (tmp_path / name / "video.avi").write_bytes(b"")
        (tmp_path / name / "gt.json").write_text("{}")
    (tmp_path / "carom_realistic_shot00_s1" / "gt.json").write_text("{}")   # no video: not a clip
    assert independent.clip_names(tmp_path) == ["snooker_hard_shot01_s1"]
    assert independent.clip_names(tmp_path, kinds=("session",)) == ["carom_realistic_session01_s1"]
    assert independent.clip_names(tmp_path, tiers=("realistic",)) == []
    assert independent.clip_names(tmp_path / "absent") == []
    with pytest.raises(ValueError, match="gt.json: not a readable"):
        independent.read_truth(tmp_path / "snooker_hard_shot01_s1")


def test_summary_pools_events_and_keeps_breaks_apart():
    def row(tier, mod, brk, idf1, t, p, m):
        return {"clip": f"{mod}_{tier}", "tier": tier, "modality": mod, "break": brk, "idf1": idf1, "mota": idf1,
                "motp_px": 0.4, "jaccard": 0.8, "id_switches": 1, "false_seen": 0.0, "uncertain_share": 0.1,
                "confidence": 0.9, "fps": 100.0, "events": {"true": t, "predicted": p, "matched": m}}
    rows = [row("realistic", "carom", False, 1.0, 10, 8, 8), row("realistic", "snooker", False, 0.8, 10, 12, 6),
            row("realistic", "snooker", True, 0.6, 40, 20, 10), {"clip": "x", "tier": "hard", "modality": "carom",
                                                                  "break": False, "error": "BaizeNotFound: no"}]
    s = {(e["tier"], e["modality"]): e for e in independent.summarise(rows)}
    allr = s[("realistic", "all")]
    assert allr["clips"] == 3 and allr["idf1"] == pytest.approx(0.8) and allr["id_switches"] == 3
    assert allr["events"] == {"precision": 14 / 20, "recall": 14 / 20, "true": 20, "predicted": 20, "matched": 14}
    assert allr["events_break"]["recall"] == pytest.approx(0.25)
    assert s[("hard", "carom")]["clips"] == 0 and s[("hard", "carom")]["errors"] == ["BaizeNotFound: no"]
    assert len(independent.table_rows(list(s.values()))) == len(s)


@needs_clips
def test_molt_does_not_regress_on_the_independent_gate_clips():
    base = baseline.load_baseline(independent.GATE_BASELINE)
    current = independent.gate_pass(FOLDER)
    problems = baseline.regressions(base, current)
    assert not problems, ("molt regressed against tests/baselines/independent.json:\n" + "\n".join(problems)
                          + "\nnow: " + json.dumps(current))
