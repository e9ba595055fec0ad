"""``molt simulate``: writes a readable clip and truth atomically, rejects bad input on one line."""
import json

import cv2
import numpy as np
import pytest

from appliance.cli import main
from molt_core.shot import shot_from_dict


def test_writes_clip_and_truth(tmp_path, capsys):
    out = tmp_path / "clip1"
    rc = main(["simulate", "--modality", "carom", "--seed", "2", "--tier", "realistic", "--out", str(out),
               "--width", "320", "--height", "240"])
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == ["clip.avi", "truth.json"]
    truth = shot_from_dict(json.loads((out / "truth.json").read_text()))
    cap = cv2.VideoCapture(str(out / "clip.avi"))
    frames = []
    while True:
        ok, img = cap.read()
        if not ok:
            break
        frames.append(img)
    cap.release()
    assert len(frames) == truth.n_frames
    assert frames[0].shape == (240, 320, 3)
    assert truth.frame_size == (320, 240)
    assert truth.extra["sim"]["seed"] == 2 and truth.extra["sim"]["tier"] == "realistic"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")], "temporary folder left behind"


def test_session_truth(tmp_path):
    out = tmp_path / "ses"
    rc = main(["simulate", "--modality", "carom", "--seed", "4", "--tier", "clean", "--out", str(out),
               "--width", "160", "--height", "120", "--shots", "2", "--style", "calm"])
    assert rc == 0
    doc = json.loads((out / "truth.json").read_text())
    assert doc["schema"] == "molt-sim-session/1"
    assert len(doc["shots"]) == 2
    shots = [shot_from_dict(s) for s in doc["shots"]]
    assert shots[0].extra["end_frame"] < shots[1].extra["start_frame"]
    kinds = {d["type"] for d in doc["disturbances"]}
    assert {"lights", "arm"} <= kinds
    assert doc["sim"]["style"] == "calm" and "club" not in doc["sim"]


def test_club_session_with_forced_behaviours(tmp_path):
    out = tmp_path / "club"
    rc = main(["simulate", "--modality", "carom", "--seed", "4", "--tier", "realistic", "--out", str(out),
               "--width", "96", "--height", "72", "--fps", "10", "--shots", "2", "--force", "passer_by,ball_in_hand",
               "--forbid", "quick_follow_up,in_view_at_start"])
    assert rc == 0
    doc = json.loads((out / "truth.json").read_text())
    club = doc["sim"]["club"]
    assert doc["sim"]["style"] == "club"
    assert club["options"]["passer_by"] is True and club["options"]["quick_follow_up"] is False
    assert club["happened"]["passer_by"] == 1 and club["happened"]["ball_in_hand"] == 1
    assert club["happened"]["quick_follow_up"] == 0 and club["happened"]["in_view_at_start"] == 0
    kinds = [d["type"] for d in doc["disturbances"]]
    assert "passer_by" in kinds and "ball_in_hand" in kinds and "lights" not in kinds
    assert len(club["players"]) == 2 and club["players"][0]["enter_frame"] > 0


@pytest.mark.parametrize("argv, needle", [
    (["--shots", "2", "--style", "busy"], "--style 'busy'"),
    (["--shots", "2", "--force", "dancing"], "--force 'dancing' is not a club behaviour; allowed: lean_in"),
    (["--shots", "2", "--force", "passer_by", "--forbid", "passer_by"], "both forced on and off"),
    (["--shots", "2", "--style", "calm", "--force", "passer_by"], "need --style club"),
    (["--force", "passer_by"], "give --shots K"),
])
def test_rejects_bad_club_options(tmp_path, capsys, argv, needle):
    rc = main(["simulate", "--modality", "carom", "--out", str(tmp_path / "o")] + argv)
    err = capsys.readouterr().err.strip()
    assert rc == 2 and needle in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_a_look_is_drawn_and_recorded(tmp_path):
    """--look green: the seed's randomised look on a green cloth, recorded in the truth, the
    frames written as rendered; --tier looks draws a random one."""
    out = tmp_path / "green"
    assert main(["simulate", "--modality", "carom", "--seed", "3", "--tier", "clean", "--look", "green", "--out", str(out),
                 "--width", "160", "--height", "120"]) == 0
    sim = json.loads((out / "truth.json").read_text())["sim"]
    assert sim["look"]["cloth"] == "green" and sim["tier"] == "clean"
    h, s, v = cv2.cvtColor(np.uint8([[[round(c * 255) for c in reversed(sim["look"]["baize_rgb"])]]]), cv2.COLOR_BGR2HSV)[0, 0]
    assert 60 <= h <= 82 and s > 150   # OpenCV hue is degrees / 2: the green family's 125-162
    out2 = tmp_path / "looks"
    assert main(["simulate", "--modality", "carom", "--seed", "3", "--tier", "looks", "--out", str(out2),
                 "--width", "160", "--height", "120"]) == 0
    sim2 = json.loads((out2 / "truth.json").read_text())["sim"]
    assert sim2["tier"] == "looks" and sim2["look"]["name"] == "random"


@pytest.mark.parametrize("argv, needle", [
    (["--modality", "pool"], "--modality 'pool'"),
    (["--tier", "extreme"], "--tier 'extreme'"),
    (["--seed", "-3"], "--seed -3"),
    (["--width", "10"], "--width 10"),
    (["--fps", "0"], "--fps 0"),
    (["--shots", "0"], "--shots 0"),
    (["--look", "shiny"], "--look 'shiny' is unknown; allowed: tier, random, green"),
])
def test_rejects_bad_input_on_one_line(tmp_path, capsys, argv, needle):
    base = {"--modality": "carom", "--tier": "clean", "--seed": "1"}
    args = ["simulate", "--out", str(tmp_path / "o")]
    given = dict(zip(argv[::2], argv[1::2]))
    for k, v in {**base, **given}.items():
        args += [k, v]
    rc = main(args)
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert needle in err and "\n" not in err
    assert not (tmp_path / "o").exists()


def test_refuses_a_non_empty_out_folder(tmp_path, capsys):
    out = tmp_path / "full"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    rc = main(["simulate", "--modality", "carom", "--seed", "1", "--tier", "clean", "--out", str(out)])
    assert rc == 2
    assert "not an empty folder" in capsys.readouterr().err
    assert (out / "keep.txt").read_text() == "mine"


def test_no_partial_output_when_writing_fails(tmp_path, monkeypatch, capsys):
    import appliance.cli.simulate as cmd

    def broken(path, frames, fps):
        (path).write_bytes(b"partial")
        raise OSError("disk full")
    monkeypatch.setattr(cmd, "write_avi", broken)
    out = tmp_path / "o"
    rc = main(["simulate", "--modality", "carom", "--seed", "1", "--tier", "clean", "--out", str(out),
               "--width", "160", "--height", "120"])
    assert rc == 2
    assert "disk full" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_write_avi_round_trip_and_empty_input(tmp_path):
    from appliance.cli.simulate import write_avi
    from appliance.errors import MoltError
    frames = [np.full((48, 64, 3), 100, np.uint8)] * 3
    write_avi(tmp_path / "ok.avi", frames, 20.0)
    with pytest.raises(MoltError, match="no frames"):
        write_avi(tmp_path / "none.avi", [], 20.0)


def _first_frame(folder):
    cap = cv2.VideoCapture(str(folder / "clip.avi"))
    ok, img = cap.read()
    cap.release()
    assert ok
    return img.astype(np.int16)


def test_config_table_is_rendered(tmp_path):
    """--config renders the config's table: a config that restates the preset gives the preset's
    frames; side pockets set back 25 mm change the frames near the side pockets only."""
    same = tmp_path / "same.toml"
    same.write_text('[game]\nmodality = "snooker"\n')
    moved = tmp_path / "moved.toml"
    moved.write_text('[game]\nmodality = "snooker"\n[game.table]\nside_pocket_setback_mm = 25.0\n')
    common = ["--seed", "3", "--tier", "clean", "--width", "320", "--height", "240"]
    assert main(["simulate", "--modality", "snooker", "--out", str(tmp_path / "preset")] + common) == 0
    assert main(["simulate", "--config", str(same), "--out", str(tmp_path / "same")] + common) == 0
    assert main(["simulate", "--config", str(moved), "--out", str(tmp_path / "moved")] + common) == 0
    preset, restated, setback = (_first_frame(tmp_path / n) for n in ("preset", "same", "moved"))
    assert np.array_equal(preset, restated)
    diff = np.abs(setback - preset).max(axis=2) > 40
    assert diff.any(), "the set-back side pockets were not drawn"
    ys, xs = np.nonzero(diff)
    assert np.all(np.abs(xs - 160) < 40), "frames differ away from the side pockets"
    truth = json.loads((tmp_path / "moved" / "truth.json").read_text())
    assert truth["modality"] == "snooker"


def test_config_errors_name_the_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[game.table]\nside_pocket_setbak_mm = 25.0\n')
    rc = main(["simulate", "--config", str(bad), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and str(bad) in err and "side_pocket_setbak_mm" in err
    assert not (tmp_path / "o").exists()
    rc = main(["simulate", "--out", str(tmp_path / "o")])
    assert rc == 2 and "--modality" in capsys.readouterr().err
