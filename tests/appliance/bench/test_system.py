"""The bench's daemon figures from structured data: events, status samples, RSS samples."""
from appliance.bench import report
from appliance.bench.system import _summarise, match_shots


def test_match_shots_tolerances():
    truth = [[53, 156], [308, 411]]
    assert match_shots([(54, 150), (309, 410)], truth) == ([], [])
    missed, invented = match_shots([(57, 156), (655, 656)], truth)
    assert missed == [[53, 156], [308, 411]] and invented == [[57, 156], [655, 656]]
    assert match_shots([(53, 167)], truth)[0] == [[53, 156], [308, 411]]   # end 11 frames off


def _ev(kind, t, **data):
    return {"kind": kind, "data": dict(data, time=t), "received": t}


def test_summary_latency_from_events_and_rss_while_tracked():
    events = [
        _ev("state", 100.0, state="shot"),
        _ev("shot_start", 100.0, start_frame=53),
        _ev("shot_end", 106.0, start_frame=53, end_frame=154, declared_at=105.95),
        _ev("shot", 106.05, id="a", start_frame=53, end_frame=154, n_balls=10),
        _ev("shot_start", 120.0, start_frame=309),
        _ev("shot_end", 126.0, start_frame=309, end_frame=410, declared_at=125.9),
        _ev("shot", 126.6, id="b", start_frame=309, end_frame=410, n_balls=10),
    ]
    rss = [(99.0, {"VmRSS": 400 * 1024, "RssAnon": 100 * 1024, "RssFile": 300 * 1024}),   # boot, not in a shot
           (101.0, {"VmRSS": 220 * 1024, "RssAnon": 150 * 1024, "RssFile": 70 * 1024}),
           (125.0, {"VmRSS": 240 * 1024, "RssAnon": 160 * 1024, "RssFile": 80 * 1024})]
    statuses = [(130.0, {"frames_dropped": 3, "frames_dropped_capture": 1, "frames_dropped_tracking": 2,
                         "tracking_backlog": 7})]
    out = _summarise([], rss, events, statuses, {"skipped": "x"}, 20.0)
    assert [s["latency_s"] for s in out["shots"]] == [0.1, 0.7]
    assert out["latency_max_s"] == 0.7
    assert out["rss_peak_mb"] == 400.0 and out["rss_shot_peak_mb"] == 240.0
    assert out["rss_shot_peak_anon_mb"] == 160.0 and out["rss_shot_peak_file_mb"] == 80.0
    assert [s["rss_peak_mb"] for s in out["shots"]] == [220.0, 240.0]
    assert (out["frames_dropped_capture"], out["frames_dropped_tracking"], out["frames_dropped_in_shots"]) == (1, 2, 3)
    assert out["tracking_backlog_max"] == 7
    # the targets read these figures: 0.7 s fails the latency bar, 240 MB passes the memory one
    out.update({"session": {"truth_shots": [[53, 156], [308, 411]]}, "shots_missed": [], "shots_invented": []})
    ok = {t["target"]: t["ok"] for t in report.targets([], [], None, out)}
    assert ok["shot end to listed < 0.5 s"] is False and ok["daemon RSS during a snooker shot < 300 MB"] is True
    assert ok["daemon: shots missed + invented (start 3, end 10 frames)"] is True
