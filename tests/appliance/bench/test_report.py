"""Summaries, targets and the printed table of the bench (hand-made rows, no tracking)."""
import numpy as np
import pytest

from appliance.bench import report
from appliance.bench.accuracy import ClipSpec, check_methods, clip_plan
from appliance.bench.real import frame_offsets, keyframe_errors, load_keyframes
from molt_core.shot import BallTrack, ShotTrack


def row(clip, method, tier="realistic", modality="snooker", **figs):
    base = {"clip": clip, "method": method, "tier": tier, "modality": modality, "idf1": 1.0, "mota": 1.0,
            "motp_px": 0.3, "jaccard": 0.95, "id_switches": 0, "fps": 100.0}
    base.update(figs)
    return base


def test_clip_plan_and_methods_are_checked():
    plan = clip_plan(1, ["carom"], ["hard"])
    assert plan == [ClipSpec("carom", "hard", 0)] and plan[0].name == "carom/hard/seed0"
    assert len(clip_plan(2)) == 5 * 3 * 2    # clean, realistic, hard, halfrate, looks
    assert clip_plan(1, ["snooker"], ["looks"]) == [ClipSpec("snooker", "looks", 1)]
    with pytest.raises(ValueError, match="n_seeds=0"):
        clip_plan(0)
    with pytest.raises(ValueError, match="unknown tier 'medium'"):
        clip_plan(1, tiers=["medium"])
    with pytest.raises(ValueError, match="unknown method 'SORT'"):
        check_methods(["molt", "SORT"])


def test_summary_means_and_errors():
    rows = [row("a", "molt", idf1=1.0, id_switches=1), row("b", "molt", idf1=0.8, id_switches=2),
            row("a", "KCF", idf1=0.5), {"clip": "b", "method": "KCF", "tier": "realistic", "modality": "snooker",
                                        "error": "unavailable: no"}]
    s = {e["method"]: e for e in report.summarise(rows)}
    assert s["molt"]["idf1"] == pytest.approx(0.9) and s["molt"]["id_switches"] == 3 and s["molt"]["clips"] == 2
    assert s["KCF"]["clips"] == 1 and s["KCF"]["errors"] == ["unavailable: no"]
    assert [e["method"] for e in report.summarise(rows)] == ["molt", "KCF"]  # the bench's method order


def test_targets_compare_molt_with_peers_on_common_clips():
    rows = [row("a", "molt", idf1=0.999), row("b", "molt", idf1=0.90),
            row("a", "CSRT", idf1=0.95, motp_px=0.2),         # better MOTP than molt on clip a
            row("a", "circle-hungarian", idf1=0.99), row("b", "circle-hungarian", idf1=0.95)]
    t = {x["target"]: x for x in report.targets(rows, [], None, None)}
    assert t["realistic snooker molt ahead of CSRT"]["ok"] is False
    assert "motp_px" in t["realistic snooker molt ahead of CSRT"]["value"]
    # molt's mean over a and b (0.9495) is behind circle's 0.97 on IDF1
    assert t["realistic snooker molt ahead of circle-hungarian"]["ok"] is False
    assert t["realistic snooker molt idf1 >= 0.995"]["ok"] is False
    assert t["realistic snooker molt motp_px <= 0.5"]["ok"] is True


def test_a_clip_molt_cannot_track_is_a_failed_target_not_a_clip_left_out():
    rows = [row("a", "molt", tier="looks", modality="carom"),
            {"clip": "b", "method": "molt", "tier": "looks", "modality": "carom", "error": "TooFewBalls: found 2 balls"},
            {"clip": "c", "method": "molt", "tier": "looks", "modality": "snooker", "error": "TooFewBalls: found 1 balls"}]
    t = {x["target"]: x for x in report.targets(rows, [], None, None)}
    assert t["looks carom molt tracks every clip"]["ok"] is False
    assert t["looks carom molt tracks every clip"]["value"] == "1 of 2 failed: TooFewBalls: found 2 balls"
    assert t["looks carom molt idf1 >= 0.98"]["ok"] is True          # the clip it tracked, on its own
    assert t["looks snooker molt tracks every clip"]["value"].startswith("1 of 1 failed")
    assert "looks snooker molt idf1 >= 0.98" not in t
    clean = {x["target"] for x in report.targets([row("a", "molt", tier="looks")], [], None, None)}
    assert not [k for k in clean if k.endswith("tracks every clip")]


def test_speed_and_system_targets():
    speed = {"core_fps": {"snooker": 1200.0}, "paper_faithful_core_fps": {"snooker": 100.0},
             "frame_fps": {"snooker": 350.0}}
    system = {"rss_peak_mb": 250.0, "rss_shot_peak_mb": 240.0, "rss_limit_mb": 300.0, "latency_max_s": 0.7,
              "latency_limit_s": 0.5, "frames_dropped_in_shots": 0, "http_load": {"frames_dropped_during": 2}}
    t = {x["target"]: x["ok"] for x in report.targets([], [], speed, system)}
    assert t["snooker core >= 1000 fps (1 thread)"] is True
    assert t["snooker core >= 10x paper-faithful"] is True
    assert t["snooker frame path >= 400 fps (1 thread)"] is False
    assert t["daemon RSS during a snooker shot < 300 MB"] is True
    assert t["shot end to listed < 0.5 s"] is False
    assert t["frames dropped under 50-client HTTP load"] is False


def test_render_prints_every_section():
    result = {"accuracy": {"summary": report.summarise([row("a", "molt")])},
              "real": {"skipped": "folder absent"},
              "speed": {"core_fps": {"snooker": 1.0}, "paper_faithful_core_fps": {"snooker": 1.0},
                        "speedup": {"snooker": 1.0}, "frame_fps": {"snooker": 1.0}, "clip": {"snooker": "x"},
                        "jit": {}},
              "system": {"error": "boom"}, "targets": [{"target": "t", "value": 1.0, "ok": True}]}
    text = report.render(result)
    for needle in ("IDF1", "Real clips: skipped (folder absent)", "core fps", "System: failed (boom)", "PASS"):
        assert needle in text


def track(bid, colour, frames, xy):
    n = len(frames)
    return BallTrack(bid, colour, 15.0, np.asarray(frames), np.asarray(xy, float), np.zeros((n, 2)), np.zeros(n),
                     np.zeros(n, bool))


def test_keyframe_errors_keep_one_track_per_ball():
    shot = ShotTrack("snooker", 30.0, (1280, 720), 3, np.zeros((4, 2)), (1881.0, 943.0), [
        track("white", "white", [0, 1, 2], [[100, 100], [110, 100], [120, 100]]),
        track("red_1", "red", [0, 1, 2], [[200, 200], [200, 200], [200, 200]]),
        track("red_2", "red", [0, 1], [[300, 300], [205, 200]]),
    ])
    kfs = [{"ball": "WHITE", "frame": 0, "pixel": [101, 100]}, {"ball": "RED", "frame": 0, "pixel": [201, 200]},
           {"ball": "RED", "frame": 1, "pixel": [204, 200]},   # red_2 is nearer now, but red_1 is kept
           {"ball": "WHITE", "frame": 2, "pixel": [120, 104]}, {"ball": "WHITE", "frame": 9, "pixel": [0, 0]}]
    r = keyframe_errors(shot, kfs)
    assert r["keyframes"] == 4 and r["outside_clip"] == 1 and r["missing"] == 0
    errs = [e["error_px"] for e in r["errors"][:4]]
    assert errs == pytest.approx([1.0, 1.0, 4.0, 4.0])
    assert r["errors"][2]["track"] == "red_1"
    assert r["within_3px"] == 2 and r["max_px"] == pytest.approx(4.0)
    shot.balls[0] = track("white", "white", [0, 1], [[100, 100], [110, 100]])
    assert keyframe_errors(shot, kfs[:4] + [{"ball": "WHITE", "frame": 2, "pixel": [1, 1]}])["missing"] == 2


def test_real_keyframes_load(realdata, tmp_path):
    clips = load_keyframes(realdata)
    assert len(clips) == 6 and all(c["video"].is_file() for c in clips.values())
    assert all({"ball", "frame", "pixel"} <= set(k) for c in clips.values() for k in c["keyframes"])
    # frame numbers corrected as the real-clip tests do (tests/data/realclip-frame-offsets.json)
    raw = load_keyframes(realdata, tmp_path / "none.json")
    for name, c in clips.items():
        off = frame_offsets().get(name, 0)
        assert c["frame_offset"] == off and raw[name]["frame_offset"] == 0
        assert [k["frame"] for k in c["keyframes"]] == [k["frame"] + off for k in raw[name]["keyframes"]]
        assert [k["listed_frame"] for k in c["keyframes"]] == [k["frame"] for k in raw[name]["keyframes"]]
    assert clips["video_12_0205_0208"]["frame_offset"] == -16


def test_frame_offsets_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "offsets.json"
    bad.write_text("{nope")
    with pytest.raises(ValueError, match="offsets.json: not JSON"):
        frame_offsets(bad)
    bad.write_text('{"offsets": {"clip": {"shift": 3}}}')
    with pytest.raises(ValueError, match="offsets.json: expected"):
        frame_offsets(bad)
    assert frame_offsets(tmp_path / "absent.json") == {}


def test_keyframes_file_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="keyframes file not found"):
        load_keyframes(tmp_path)
    (tmp_path / "overhead-snooker-clips").mkdir()
    (tmp_path / "overhead-snooker-clips" / "keyframes.json").write_text('{"clips": {"x": {"video": "x.mp4", '
                                                                       '"keyframes": [{"ball": "WHITE"}]}}}')
    with pytest.raises(ValueError, match="keyframes.json: clip x: keyframe .* lacks ball/frame/pixel"):
        load_keyframes(tmp_path)
