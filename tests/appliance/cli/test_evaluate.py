import json

import numpy as np
import pytest

from appliance.cli import main
from molt_core.shot import BallTrack, ShotTrack, shot_to_dict


def _shot(offset=0.0, swap=False):
    n = 20
    a = np.column_stack([10 + 3 * np.arange(n), np.full(n, 30.0)])
    b = np.column_stack([np.full(n, 100.0), np.full(n, 100.0)])
    if swap:
        a, b = b, a
    balls = [BallTrack("white", "white", 6.0, np.arange(n), a + offset, a / 0.3, np.zeros(n), np.zeros(n, bool)),
             BallTrack("red", "red", 6.0, np.arange(n), b + offset, b / 0.3, np.zeros(n), np.zeros(n, bool))]
    corners = np.array([[0, 0], [199, 0], [199, 149], [0, 149]], float)
    return ShotTrack("carom", 20.0, (200, 150), n, corners, (1854.0, 935.0), balls)


def _write(path, shot):
    path.write_text(json.dumps(shot_to_dict(shot)))
    return str(path)


def test_evaluate_prints_table_and_json(tmp_path, capsys):
    gt = _write(tmp_path / "gt.json", _shot())
    pred = _write(tmp_path / "pred.json", _shot(offset=1.0))
    assert main(["evaluate", gt, pred]) == 0
    out = capsys.readouterr().out
    assert "IDF1" in out and "MOTA" in out and "MOTP (px)" in out and "Jaccard (1 moving)" in out
    assert "1.414" in out                      # MOTP: a (1, 1) px offset
    assert main(["evaluate", gt, pred, "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["idf1"] == 1.0 and m["mota"] == 1.0 and m["motp_px"] == pytest.approx(2 ** 0.5, abs=1e-3)
    assert m["per_ball"]["white"]["moving"] is True and m["per_ball"]["red"]["moving"] is False


def test_evaluate_swapped_labels_still_matches_identities(tmp_path, capsys):
    gt = _write(tmp_path / "gt.json", _shot())
    pred = _write(tmp_path / "pred.json", _shot(swap=True))
    assert main(["evaluate", gt, pred, "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["identity"] == {"white": "red", "red": "white"} and m["idf1"] == 1.0


def test_evaluate_bad_input_is_one_line_error(tmp_path, capsys):
    gt = _write(tmp_path / "gt.json", _shot())
    assert main(["evaluate", gt, str(tmp_path / "missing.json")]) == 2
    err = capsys.readouterr().err
    assert "missing.json: no such shot file" in err and err.count("\n") == 1
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert main(["evaluate", gt, str(bad)]) == 2
    assert "bad.json: not valid JSON" in capsys.readouterr().err
    (tmp_path / "schema.json").write_text(json.dumps({"schema": "other/1"}))
    assert main(["evaluate", gt, str(tmp_path / "schema.json")]) == 2
    assert "schema.json: not a molt-shot/1 shot: shot: schema is 'other/1'" in capsys.readouterr().err
    d = shot_to_dict(_shot())
    d["frame_size"] = [400, 300]
    (tmp_path / "size.json").write_text(json.dumps(d))
    assert main(["evaluate", gt, str(tmp_path / "size.json")]) == 2
    assert "frame sizes differ" in capsys.readouterr().err
    assert main(["evaluate", gt, gt, "--match-px", "-1"]) == 2
