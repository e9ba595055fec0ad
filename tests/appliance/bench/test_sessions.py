"""The session scorer (appliance.bench.sessions): lists of frame numbers in, counts out."""
import pytest

from appliance.bench.sessions import score_session, summarise_sessions

TRUTH = [(29, 94), (133, 243), (284, 385)]


def test_every_shot_found_with_its_errors():
    s = score_session(TRUTH, [(30, 100), (131, 240), (284, 396)])
    assert (s["found"], s["within"], s["missed"], s["merged"], s["split"], s["invented"]) == (3, 2, 0, 0, 0, 0)
    assert s["start_errors"] == [1, -2, 0]
    assert s["end_errors"] == [6, -3, 11]           # the third is 11 frames late: outside the 10
    assert s["outcome"] == ["found", "found", "found"]


def test_the_issue_example_one_missed_two_merged():
    # issue 13: the truth (29-94), (133-243), (284-385); the box stored (134-382)
    s = score_session(TRUTH, [(134, 382)])
    assert s["outcome"] == ["missed", "merged", "merged"]
    assert (s["found"], s["missed"], s["merged"], s["merges"], s["invented"], s["stored"]) == (0, 1, 2, 1, 0, 1)
    assert s["start_errors"] == [] and s["end_errors"] == []


def test_split_and_invented():
    s = score_session([(10, 50), (100, 140)], [(11, 25), (30, 52), (60, 80), (101, 139)])
    assert s["outcome"] == ["split", "found"]
    assert (s["split"], s["split_parts"], s["invented"], s["found"], s["within"]) == (1, 2, 1, 1, 1)
    assert s["stored_outcome"] == ["split_part", "split_part", "invented", "matched"]


def test_touching_is_not_overlapping():
    # a stored shot starting on the true end frame shares no frame with it: invented, and the true one missed
    s = score_session([(10, 50)], [(50, 60)])
    assert s["outcome"] == ["missed"] and s["invented"] == 1
    s = score_session([(10, 50)], [(49, 60)])
    assert s["outcome"] == ["found"] and s["start_errors"] == [39] and s["within"] == 0


def test_a_merge_wins_over_a_split():
    # the second true shot is touched by a merge and by a shot of its own: merged, not split
    s = score_session([(0, 10), (20, 30)], [(5, 22), (25, 31)])
    assert s["outcome"] == ["merged", "merged"] and s["merges"] == 1 and s["split"] == 0
    assert s["stored_outcome"] == ["merge", "split_part"]  # a piece of a true shot that is counted merged
    assert s["invented"] == 0


def test_zero_length_and_bad_shots():
    s = score_session([(10, 10)], [(10, 12)])
    assert s["outcome"] == ["found"]
    with pytest.raises(ValueError, match="stored shot 1"):
        score_session(TRUTH, [(1, 5), (9, 3)])
    with pytest.raises(ValueError, match="true shot 0"):
        score_session([("a",)], [])


def test_nothing_stored_or_nothing_true():
    assert score_session(TRUTH, [])["missed"] == 3
    s = score_session([], [(1, 4)])
    assert s["invented"] == 1 and s["truth"] == 0


def test_summary_adds_up_and_gives_error_figures():
    a = score_session(TRUTH, [(30, 100), (131, 240), (284, 396)])
    b = score_session(TRUTH, [(134, 382)])
    out = summarise_sessions([a, b], latencies_s=[0.2, 3.0, 0.4, 1.0])
    assert (out["sessions"], out["truth"], out["found"], out["merged"], out["missed"]) == (2, 6, 3, 2, 1)
    assert out["start_error"] == {"n": 3, "mean_abs": 1.0, "median": 0.0, "worst": -2.0}
    assert out["end_error"]["worst"] == 11.0 and out["end_error"]["median"] == 6.0
    assert out["end_error"]["mean_abs"] == pytest.approx(20 / 3)
    assert out["latency_s"] == {"n": 4, "median": pytest.approx(0.7), "worst": 3.0}
    empty = summarise_sessions([])
    assert empty["truth"] == 0 and empty["start_error"]["median"] is None and empty["latency_s"]["worst"] is None


def _row(name, modality, truth, stored, latency, analysis):
    return {"name": name, "modality": modality, "truth": truth, "stored": stored, "latency_s": latency,
            "analysis_s": analysis, "frames_dropped": 0, "score": score_session(truth, stored)}


def test_sessions_section_table_and_targets():
    from appliance.bench import report
    from appliance.bench.session_runner import summary
    rows = [_row("carom_realistic_club_s0", "carom", TRUTH, [(30, 100), (131, 240), (284, 390)], [0.2, 0.3, 0.4],
                 [0.1, 0.0, 0.2]),
            _row("carom_realistic_club_s1", "carom", TRUTH, [(134, 382)], [2.5], [1.5])]
    ind = [_row("snooker_realistic_session01_s1", "snooker", [(26, 133), (173, 253), (309, 394)],
                [(27, 135), (174, 250), (309, 400)], [0.5, 0.6, 0.7], [0.2, 0.2, 0.3])]
    ses = {"rows": rows, "independent_rows": ind, "by_modality": {"carom": summary(rows)},
           "independent": summary(ind), "settings": {"tier": "realistic", "shots": 3, "realtime": True}}
    assert ses["by_modality"]["carom"]["analysis_s"] == {"n": 4, "median": 0.2, "worst": 1.5}
    tg = {t["target"]: t for t in report.targets([], [], None, None, (), ses)}
    club = tg["sessions club carom: every shot stored, start 3 / end 10 frames, none merged or invented"]
    assert club["ok"] is False and club["value"].startswith("3/6 (2 merged, 0 split, 1 missed")
    assert tg["sessions club carom: listed <= 1 s after the end is declared (worst)"] == \
        {"target": "sessions club carom: listed <= 1 s after the end is declared (worst)", "value": 2.5, "ok": False}
    assert tg["sessions independent: every shot stored, start 3 / end 10 frames, none merged or invented"]["ok"] is True
    assert tg["sessions independent: listed <= 1 s after the end is declared (worst)"]["ok"] is True
    text = report.render({"sessions": ses})
    assert "club carom (realistic, 3 shots)" in text and "snooker_realistic_session01_s1" in text
    assert "independent, all" in text and "analysis worst" in text
    line = next(ln for ln in text.splitlines() if ln.startswith("snooker_realistic_session01_s1"))
    assert "3/3" in line and "+6" in line.split()  # end error worst: 6 frames late
    skipped = dict(ses, independent={"skipped": "no clips under /nowhere"})
    assert "Independent session clips: skipped (no clips under /nowhere)" in report.render({"sessions": skipped})
    assert "Sessions: failed (boom)" in report.render({"sessions": {"error": "boom"}})


def test_independent_session_clips_are_listed(tmp_path):
    import json

    from appliance.bench.session_runner import independent_sessions
    for name in ("snooker_hard_session02_s1", "carom_realistic_shot00_s1", "pool_x_session01_s1"):
        d = tmp_path / name
        d.mkdir()
        (d / "video.avi").write_bytes(b"")
        (d / "gt_shots.json").write_text(json.dumps({"fps": 20.0, "n_frames": 300,
                                                     "shots": [{"start_frame": 5, "end_frame": 40}]}))
    got = independent_sessions(tmp_path)
    assert [(g["name"], g["modality"], g["truth"]) for g in got] == [("snooker_hard_session02_s1", "snooker", [[5, 40]])]
    (tmp_path / "snooker_hard_session02_s1" / "gt_shots.json").write_text("{}")
    with pytest.raises(ValueError, match="snooker_hard_session02_s1.*gt_shots.json"):
        independent_sessions(tmp_path)


@pytest.mark.slow
def test_a_rendered_shot_through_the_daemon_is_scored(tmp_path):
    """play_session on a real daemon (file: source, lossless): the calm one-shot session's shot
    is stored, found, with its latency and analysis time."""
    from appliance.bench.session_runner import play_session
    from appliance.bench.system import write_session_video
    from molt_core.sim import simulate_session
    ses = simulate_session("carom", 1, shots=1, tier="clean")
    video = tmp_path / "s.avi"
    write_session_video(ses.frames, ses.fps, video)
    truth = [(s.extra["start_frame"], s.extra["end_frame"]) for s in ses.shots]
    played = play_session(video, "carom", realtime=False, insights=False, timeout_s=600)
    assert "error" not in played and played["frames_captured"] == len(ses.frames)
    s = score_session(truth, played["stored"])
    assert s["found"] == 1 and s["invented"] == 0, (truth, played)
    assert len(played["latency_s"]) == 1 and played["latency_s"][0] is not None and played["latency_s"][0] >= 0
    assert played["analysis_s"][0] is not None and played["analysis_s"][0] >= 0


def test_invented_shots_are_told_by_the_disturbance_they_overlap():
    from appliance.bench.session_runner import _row, summary
    item = {"name": "x", "modality": "carom", "video": None, "truth": [[10, 50], [200, 260]],
            "disturbances": [["respot", 80, 120], ["passer_by", 205, 240], ["ball_in_hand", 150, 170]]}
    played = {"stored": [[11, 49], [90, 110], [130, 140], [201, 258]], "latency_s": [0.1] * 4, "analysis_s": [0.0] * 4}
    row = _row(item, played)
    assert row["invented_during"] == ["respot", "nothing listed"] and "video" not in row
    assert summary([row])["invented_during"] == {"respot": 1, "nothing listed": 1}
