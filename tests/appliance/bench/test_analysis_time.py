"""The speed section's shot analysis figures: the 30 s 22-ball break case, the per-clip
measurement and its report (no timing asserted: the figures are the bench's)."""
import numpy as np
import pytest

from appliance.bench import analysis_time, report


def test_break_case_is_a_30_s_22_ball_snooker_break_with_noise():
    shot = analysis_time.break_shot(0)
    assert shot.modality == "snooker" and len(shot.balls) == 22 and shot.n_frames == 600
    moved = [b for b in shot.balls if np.ptp(b.xy_mm[~b.potted], axis=0).max() > 50.0]
    assert len(moved) >= 5                   # a break: the pack is spread
    still = shot.balls[0].xy_px[:15]         # before the strike: noise only
    assert 0.15 < float(np.std(np.diff(still, axis=0))) / np.sqrt(2.0) < 0.5
    with pytest.raises(ValueError, match="sample_break: seconds=0.5"):
        analysis_time.break_shot(0, seconds=0.5)


def test_measure_reports_every_clip_the_median_worst_break_and_nano_estimates():
    short = analysis_time.break_shot(1, seconds=8.0)
    from molt_core.table import modality_preset
    snooker = modality_preset("snooker")
    an = analysis_time.measure([("a", short, snooker), ("b", short, snooker)], repeats=1, break_seconds=8.0)
    assert set(an["per_clip_s"]) == {"a", "b"} and an["balls"] == {"a": 22, "b": 22}
    assert an["worst_s"] == max(an["per_clip_s"].values())
    assert an["nano_worst_s"] == pytest.approx(an["worst_s"] * analysis_time.NANO_FACTOR)
    assert an["nano_break_s"] == pytest.approx(an["break_s"] * analysis_time.NANO_FACTOR)
    assert an["break_balls"] == 22 and "160 frames" in an["break_what"]


def test_report_prints_the_analysis_table_and_judges_the_break_budget():
    an = {"per_clip_s": {"snooker x": 0.2}, "balls": {"snooker x": 20}, "median_s": 0.2, "worst_s": 0.2,
          "break_s": 0.45, "break_balls": 22, "break_what": "snooker break", "budget_s": 0.3, "nano_factor": 4.5,
          "nano_median_s": 0.9, "nano_worst_s": 0.9, "nano_break_s": 2.025}
    speed = {"core_fps": {"snooker": 1.0}, "paper_faithful_core_fps": {"snooker": 1.0}, "speedup": {"snooker": 1.0},
             "frame_fps": {"snooker": 1.0}, "clip": {"snooker": "x"}, "jit": {}, "analysis": an}
    text = report.render({"speed": speed})
    assert "Shot analysis" in text and "worst over the clips" in text and "2.025" in text
    t = {x["target"]: x["ok"] for x in report.targets([], [], speed, None)}
    assert t["30 s 22-ball break analysed <= 0.3 s (1 thread)"] is False
    an["break_s"] = 0.25
    t = {x["target"]: x["ok"] for x in report.targets([], [], speed, None)}
    assert t["30 s 22-ball break analysed <= 0.3 s (1 thread)"] is True
