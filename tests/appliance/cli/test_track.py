"""molt track end to end (simulate -> track -> evaluate) and its bad-input contract: a one-line
error naming the file and the problem, exit 2, and no output file (or temporary) left behind."""
import json
import stat
import xml.etree.ElementTree as ET

import cv2
import numpy as np
import pytest

pytest.importorskip("molt_core.detect")
pytest.importorskip("molt_core.tracker")
sim = pytest.importorskip("molt_core.sim")

from appliance.cli import main  # noqa: E402
from molt_core.table import modality_preset  # noqa: E402


@pytest.fixture(scope="module")
def clip():
    return sim.simulate_shot(modality_preset("carom"), 2, tier="clean")


def _write_avi(path, frames, fps=20.0):
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h))
    for f in frames:
        vw.write(f)
    vw.release()
    return str(path)


def _no_outputs(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") or p.suffix in (".json", ".x3d", ".tmp"))


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in err if line.startswith("molt track: error:")]
    assert len(errors) == 1, err
    for n in needles:
        assert n in errors[0], errors[0]
    return errors[0]


def test_simulate_track_evaluate_end_to_end(tmp_path, capsys):
    pytest.importorskip("appliance.cli.simulate")
    sdir = tmp_path / "sim"
    assert main(["simulate", "--modality", "carom", "--seed", "2", "--tier", "clean", "--out", str(sdir)]) == 0
    out, x3d = tmp_path / "shot.json", tmp_path / "shot.x3d"
    assert main(["track", str(sdir / "clip.avi"), "--modality", "carom", "--out", str(out), "--x3d", str(x3d)]) == 0
    d = json.loads(out.read_text())
    assert d["schema"] == "molt-shot/1" and d["modality"] == "carom" and d["frame_size"] == [640, 480]
    assert {b["id"] for b in d["balls"]} == {"white", "yellow", "red"}
    assert d["source"] == str(sdir / "clip.avi") and "quality" in d
    root = ET.fromstring(x3d.read_text().split("\n", 2)[2])
    assert root.get("version") == "4.0" and len(root.findall(".//PositionInterpolator")) == 3
    capsys.readouterr()
    assert main(["evaluate", str(sdir / "truth.json"), str(out), "--json"]) == 0
    m = json.loads(capsys.readouterr().out)
    assert m["per_ball"]["white"]["pred_id"] == "white"
    assert m["idf1"] > 0.6 and m["motp_px"] < 2.0
    assert _no_outputs(tmp_path) == ["shot.json", "shot.x3d"]


def test_track_frames_folder_and_config(tmp_path, clip):
    frames_dir = tmp_path / "frames"
    frames_dir.mkdir()
    for i, f in enumerate(clip.frames[:12]):
        cv2.imwrite(str(frames_dir / f"{i:04d}.png"), f)
    cfg = tmp_path / "molt.toml"
    corners = np.asarray(clip.truth.corners_px).tolist()
    cfg.write_text("[game]\nmodality = \"carom\"\n[baize]\ncorners_px = " + json.dumps(corners) + "\n[tracker]\nseed = 5\n")
    out = tmp_path / "shot.json"
    assert main(["track", f"frames:{frames_dir}?fps=20", "--config", str(cfg), "--out", str(out)]) == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o644   # readable by others, not mkstemp's 0600
    d = json.loads(out.read_text())
    assert d["n_frames"] == 12 and d["quality"]["baize_source"] == "manual" and d["quality"]["seed"] == 5
    assert all(len(b["track"]) == 12 for b in d["balls"])


def test_truncated_video_is_an_error_and_leaves_nothing(tmp_path, clip, capsys):
    full = _write_avi(tmp_path / "full.avi", clip.frames[:40])
    with open(full, "rb") as fh:
        data = fh.read()
    (tmp_path / "cut.avi").write_bytes(data[: len(data) // 2])
    out = tmp_path / "shot.json"
    assert main(["track", str(tmp_path / "cut.avi"), "--modality", "carom", "--out", str(out), "--x3d", str(tmp_path / "s.x3d")]) == 2
    _one_line_error(capsys, "cut.avi", "truncated")
    assert _no_outputs(tmp_path) == []


def test_unreadable_video_empty_folder_and_bad_bgrdat(tmp_path, capsys):
    out = tmp_path / "shot.json"
    (tmp_path / "junk.mp4").write_bytes(b"\x00junk" * 1000)
    assert main(["track", str(tmp_path / "junk.mp4"), "--modality", "carom", "--out", str(out)]) == 2
    _one_line_error(capsys, "junk.mp4", "cannot open as a video")
    (tmp_path / "empty").mkdir()
    assert main(["track", str(tmp_path / "empty"), "--modality", "carom", "--out", str(out)]) == 2
    _one_line_error(capsys, "empty", "empty folder")
    (tmp_path / "BGR.dat").write_bytes(bytes(640 * 480 * 3 * 2 + 7))
    assert main(["track", str(tmp_path / "BGR.dat"), "--modality", "carom", "--out", str(out)]) == 2
    _one_line_error(capsys, "BGR.dat", "not a whole number of 640x480 BGR24 frames", "7 bytes left over")
    assert _no_outputs(tmp_path) == []


def test_no_baize_and_too_few_balls(tmp_path, clip, capsys):
    out = tmp_path / "shot.json"
    grey = tmp_path / "grey"
    grey.mkdir()
    for i in range(3):
        cv2.imwrite(str(grey / f"{i}.png"), np.full((480, 640, 3), 120, np.uint8))
    assert main(["track", str(grey), "--modality", "carom", "--out", str(out)]) == 2
    _one_line_error(capsys, str(grey), "baize")
    # The same table with the balls painted out: fewer balls than carom's three.
    still = clip.frames[0]
    mask = np.zeros(still.shape[:2], np.uint8)
    for b in clip.truth.balls:
        x, y = b.xy_px[0]
        cv2.circle(mask, (int(round(x)), int(round(y))), int(b.radius_px * 2 + 3), 255, -1)
    empty = cv2.inpaint(still, mask, 5, cv2.INPAINT_TELEA)
    bare = tmp_path / "bare"
    bare.mkdir()
    for i in range(3):
        cv2.imwrite(str(bare / f"{i}.png"), empty)
    assert main(["track", str(bare), "--modality", "carom", "--out", str(out)]) == 2
    line = _one_line_error(capsys, str(bare))
    assert "ball" in line
    assert _no_outputs(tmp_path) == []


def test_unknown_modality_config_key_and_output_folder(tmp_path, clip, capsys):
    src = _write_avi(tmp_path / "c.avi", clip.frames[:5])
    out = tmp_path / "shot.json"
    assert main(["track", src, "--modality", "pool", "--out", str(out)]) == 2
    _one_line_error(capsys, "--modality 'pool'", "allowed: blackball, carom, snooker")
    bad = tmp_path / "bad.toml"
    bad.write_text("[game]\nmodality = \"carom\"\ncolour_typo = 1\n")
    assert main(["track", src, "--config", str(bad), "--out", str(out)]) == 2
    _one_line_error(capsys, "bad.toml", "unknown key 'game.colour_typo'")
    assert main(["track", src, "--modality", "carom", "--out", str(tmp_path / "nope" / "shot.json")]) == 2
    _one_line_error(capsys, "does not exist")
    assert main(["track", "synth:carom?seed=1", "--modality", "carom", "--out", str(out), "--seed", "-4"]) == 2
    _one_line_error(capsys, "--seed=-4")
    assert _no_outputs(tmp_path) == []


def test_live_source_is_refused(tmp_path, capsys, monkeypatch):
    import appliance.offline as offline

    class Live:
        finite = False

        def close(self):
            pass

    monkeypatch.setattr(offline, "open_source", lambda url, config=None: Live())
    assert main(["track", "v4l2:/dev/video0", "--modality", "carom", "--out", str(tmp_path / "s.json")]) == 2
    _one_line_error(capsys, "live source")


def test_write_failure_leaves_nothing(tmp_path, monkeypatch):
    import os

    from appliance.cli.track import write_atomically
    from appliance.errors import MoltError
    real_replace = os.replace
    calls = []

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError(28, "No space left on device", dst)
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", flaky)
    with pytest.raises(MoltError, match="No space left"):
        write_atomically([(str(tmp_path / "a.json"), b"{}"), (str(tmp_path / "b.x3d"), b"<X3D/>")])
    assert list(tmp_path.iterdir()) == []


def test_progress_bar_only_on_a_terminal(monkeypatch):
    import io

    from appliance.offline import progress_bar

    class Tty(io.StringIO):
        def isatty(self):
            return True

    tty = Tty()
    monkeypatch.setattr("sys.stderr", tty)
    bar = progress_bar(10)
    for i in range(1, 11):
        bar(i)
    bar.close()
    text = tty.getvalue()
    assert "\rtracking [" in text and "10/10 frames" in text and text.endswith("\n")
    pipe = io.StringIO()
    monkeypatch.setattr("sys.stderr", pipe)
    quiet = progress_bar(10)
    quiet(5)
    quiet.close()
    assert pipe.getvalue() == ""


def test_track_a_raw_bgr_dat(tmp_path, clip):
    """The paper dataset's format: 640x480 BGR24 frames back to back."""
    dat = tmp_path / "BGR.dat"
    dat.write_bytes(b"".join(f.tobytes() for f in clip.frames[:10]))
    out = tmp_path / "shot.json"
    assert main(["track", str(dat), "--modality", "carom", "--out", str(out)]) == 0
    d = json.loads(out.read_text())
    assert d["n_frames"] == 10 and d["fps"] == 20.0 and d["frame_size"] == [640, 480]
    white = next(b for b in d["balls"] if b["id"] == "white")
    x, y = white["track"][0]["x_px"], white["track"][0]["y_px"]
    assert np.hypot(x - clip.truth.ball("white").xy_px[0, 0], y - clip.truth.ball("white").xy_px[0, 1]) < 1.0
