"""``molt bench`` from the command line: the speed JSON on the last line, bad flags."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[3]


def molt(*args, cwd):
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return subprocess.run([sys.executable, "-m", "appliance", "bench", *args], cwd=cwd, env=env, text=True,
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, timeout=900)


def test_quick_speed_json_is_the_last_line(tmp_path):
    out = tmp_path / "res" / "bench.json"
    proc = molt("--json", "--sections", "speed", "--quick", "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.count("\n") == 1          # --json: JSON only on stdout
    speed = json.loads(proc.stdout)
    for key in ("core_fps", "frame_fps", "paper_faithful_core_fps"):
        assert set(speed[key]) == {"blackball", "carom", "snooker"}, key
        assert all(isinstance(v, float) and v > 0 for v in speed[key].values()), key
    assert speed["numba_num_threads"] == "1"           # measured on one thread
    assert speed["n_trackers"]["snooker"] == 2000 + 21 * 400
    # the per-frame path in both camera formats, frame_fps being the default format's
    fmt = speed["frame_fps_format"]
    assert set(speed["frame_fps_by_format"]) == {"MJPG", "YUYV"} and fmt in ("MJPG", "YUYV")
    assert speed["frame_fps"] == speed["frame_fps_by_format"][fmt]
    assert all(set(ms) >= {"decode_ms", "motion_ms", "track_ms"} for ms in speed["frame_path_ms"].values())
    assert {"cold_s", "warm_s", "compile_s", "cache_load_s"} <= set(speed["jit"])  # None with --quick
    saved = json.loads(out.read_text())
    assert saved["speed"]["core_fps"] == speed["core_fps"] and saved["args"]["sections"] == ["speed"]
    assert "core fps" in out.with_suffix(".txt").read_text()  # the table is kept beside the results


@pytest.mark.parametrize("args, message", [
    (["--sections", "accuracy,nope"], "--sections 'accuracy,nope': unknown nope; allowed: accuracy,"),
    (["--methods", "SORT"], "--methods 'SORT': unknown SORT"),
    (["--seeds", "9"], "--seeds 9: must be in 1..4"),
    (["--sessions", "0"], "--sessions 0: must be in 1..100"),
])
def test_bad_flags_are_named(tmp_path, args, message):
    proc = molt(*args, "--out", str(tmp_path / "b.json"), cwd=tmp_path)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert not (tmp_path / "b.json").exists()


def test_merge_combines_sections_and_recomputes_targets(tmp_path):
    speed = {"core_fps": {"snooker": 1500.0}, "paper_faithful_core_fps": {"snooker": 100.0},
             "speedup": {"snooker": 15.0}, "frame_fps": {"snooker": 300.0}, "clip": {"snooker": "x"}, "jit": {}}
    a = tmp_path / "a.json"
    b = tmp_path / "b.json"
    a.write_text(json.dumps({"bench": "molt-bench/1", "speed": {"error": "old"}, "real": {"skipped": "absent"}}))
    b.write_text(json.dumps({"bench": "molt-bench/1", "speed": speed}))
    out = tmp_path / "m.json"
    proc = molt("--merge", str(a), str(b), "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    merged = json.loads(out.read_text())
    assert merged["speed"]["core_fps"] == {"snooker": 1500.0} and merged["real"] == {"skipped": "absent"}
    ok = {t["target"]: t["ok"] for t in merged["targets"]}
    assert ok["snooker core >= 1000 fps (1 thread)"] is True and ok["snooker frame path >= 400 fps (1 thread)"] is False
    assert "Real clips: skipped (absent)" in proc.stdout
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    proc = molt("--merge", str(bad), "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2 and "not a molt bench results file" in proc.stderr


def test_merge_adds_up_the_slow_peers_window_rows(tmp_path):
    def row(clip, method, **extra):
        r = {"clip": clip, "method": method, "tier": "hard", "modality": "carom", "idf1": 0.9, "mota": 0.9,
             "motp_px": 0.4, "jaccard": 0.8, "id_switches": 1, "fps": 5.0}
        r.update(extra)
        return r
    a = {"bench": "molt-bench/1", "accuracy": {"rows": [row("c1", "molt")], "slow_peer_frames": 30,
                                              "window_rows": [row("c1", "molt", window=[8, 37]),
                                                              row("c1", "CSRT", window=[8, 37], idf1=0.95)]}}
    b = {"bench": "molt-bench/1", "accuracy": {"rows": [row("c2", "molt")], "slow_peer_frames": 30,
                                              "window_rows": [row("c2", "CSRT", window=[5, 34], idf1=0.5)]}}
    (tmp_path / "a.json").write_text(json.dumps(a))
    (tmp_path / "b.json").write_text(json.dumps(b))
    out = tmp_path / "m.json"
    proc = molt("--merge", str(tmp_path / "a.json"), str(tmp_path / "b.json"), "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    acc = json.loads(out.read_text())["accuracy"]
    assert sorted((r["clip"], r["method"]) for r in acc["rows"]) == [("c1", "molt"), ("c2", "molt")]
    assert sorted((r["clip"], r["method"]) for r in acc["window_rows"]) == [("c1", "CSRT"), ("c1", "molt"),
                                                                            ("c2", "CSRT")]
    csrt = [e for e in acc["window_summary"] if e["method"] == "CSRT"][0]
    assert csrt["clips"] == 2 and csrt["idf1"] == 0.725
    assert "30-frame window from 2 frames before the strike" in proc.stdout
    table = (tmp_path / "m.txt").read_text()                 # the printed table, kept beside the JSON
    assert "30-frame window from 2 frames before the strike" in table and table in proc.stdout + "\n"
    # molt is compared with CSRT on c1 only, the clip both ran: behind on IDF1 there
    assert "hard carom molt ahead of CSRT (30-frame window)" in proc.stdout


def test_merge_keeps_the_later_sessions_section(tmp_path):
    from appliance.bench.session_runner import summary
    from appliance.bench.sessions import score_session
    row = {"name": "carom_realistic_club_s0", "modality": "carom", "truth": [[10, 50]], "stored": [[11, 52]],
           "latency_s": [0.4], "analysis_s": [0.1], "score": score_session([[10, 50]], [[11, 52]])}
    ses = {"rows": [row], "independent_rows": [], "by_modality": {"carom": summary([row])},
           "independent": {"skipped": "absent"}, "settings": {"tier": "realistic", "shots": 1, "realtime": True}}
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"bench": "molt-bench/1", "sessions": {"error": "old"}}))
    b.write_text(json.dumps({"bench": "molt-bench/1", "sessions": ses}))
    out = tmp_path / "m.json"
    proc = molt("--merge", str(a), str(b), "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    merged = json.loads(out.read_text())
    assert merged["sessions"]["rows"][0]["stored"] == [[11, 52]]
    tg = {t["target"]: t["ok"] for t in merged["targets"]}
    assert tg["sessions club carom: every shot stored, start 3 / end 10 frames, none merged or invented"] is True
    assert "club carom (realistic, 1 shots)" in proc.stdout
