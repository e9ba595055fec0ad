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
