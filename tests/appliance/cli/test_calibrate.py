"""``molt calibrate``: chessboard photos in, a [lens] table in the config out, the rest kept."""
import os
import stat
import sys

import cv2
import numpy as np
import pytest

from appliance.cli import main
from appliance.cli.calibrate import lens_table, replace_lens_table
from appliance.config import build_lens, load_config
from appliance.errors import MoltError
from molt_core.geometry import LensModel

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

W, H = 640, 480


def _board_image(cols=9, rows=6, square=30):
    img = np.full(((rows + 3) * square, (cols + 3) * square), 235, np.uint8)
    for j in range(rows + 1):
        for i in range(cols + 1):
            if (i + j) % 2:
                y, x = (j + 1) * square, (i + 1) * square
                img[y:y + square, x:x + square] = 25
    return img


def _views(n=5):
    board = _board_image()
    bh, bw = board.shape
    out = []
    for k in range(n):
        a = 0.15 * (k - n // 2)
        src = np.float32([[0, 0], [bw, 0], [bw, bh], [0, bh]])
        dx, dy = 40 * np.cos(k), 30 * np.sin(k)
        dst = np.float32([[120 + dx, 90 + dy + 30 * a], [520 + dx, 80 + dy - 20 * a],
                          [540 + dx, 380 + dy + 20 * a], [100 + dx, 400 + dy - 30 * a]])
        m = cv2.getPerspectiveTransform(src, dst)
        out.append(cv2.warpPerspective(board, m, (W, H), borderValue=128))
    return out


@pytest.fixture(scope="module")
def board_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("boards")
    paths = []
    for i, img in enumerate(_views()):
        p = d / f"board{i}.png"
        cv2.imwrite(str(p), img)
        paths.append(str(p))
    return paths


def test_writes_the_lens_table_and_keeps_everything_else(tmp_path, board_files, capsys):
    cfg = tmp_path / "molt.toml"
    original = ('# my box\n[game]\nmodality = "carom"   # three balls\n\n'
                '[lens]\ncamera_matrix = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n'
                'dist_coeffs = [0.0, 0.0, 0.0, 0.0, 0.0]\nframe_size = [320, 240]\n\n'
                '# the viewer\n[http]\nport = 8081\n')
    cfg.write_text(original)
    assert main(["calibrate", *board_files, "--out", str(cfg), "--board", "9x6", "--square-mm", "30"]) == 0
    text = cfg.read_text()
    assert text.startswith('# my box\n[game]\nmodality = "carom"   # three balls\n')
    assert text.endswith("# the viewer\n[http]\nport = 8081\n")
    assert text.count("[lens]") == 1
    conf = load_config(str(cfg))
    assert conf.game.modality == "carom" and conf.http.port == 8081
    lens = build_lens(conf.lens)
    assert lens.frame_size == (W, H)
    assert 100.0 < lens.k()[0, 0] < 20000.0
    assert "RMS reprojection error" in capsys.readouterr().out


def test_creates_a_new_file(tmp_path, board_files):
    import grp
    cfg = tmp_path / "sub" / "new.toml"
    assert main(["calibrate", *board_files, "--out", str(cfg)]) == 0
    data = tomllib.loads(cfg.read_text())
    assert list(data) == ["lens"] and data["lens"]["frame_size"] == [W, H]
    st = cfg.stat()
    assert stat.S_IMODE(st.st_mode) == 0o640    # not mkstemp's 0600: the service's group reads it
    try:
        molt_gid = grp.getgrnam("molt").gr_gid
    except KeyError:
        molt_gid = None
    if os.geteuid() == 0 and molt_gid is not None:
        assert (st.st_uid, st.st_gid) == (0, molt_gid)


@pytest.mark.parametrize("mode", [0o640, 0o644, 0o600])
def test_a_replaced_config_keeps_its_mode_and_group(tmp_path, board_files, mode):
    cfg = tmp_path / "molt.toml"
    cfg.write_text('[game]\nmodality = "carom"\n')
    groups = os.getgroups() or [os.getgid()]
    gid = groups[-1]
    os.chown(str(cfg), -1, gid)
    os.chmod(str(cfg), mode)
    assert main(["calibrate", *board_files, "--out", str(cfg)]) == 0
    st = cfg.stat()
    assert stat.S_IMODE(st.st_mode) == mode and st.st_gid == gid
    assert "[lens]" in cfg.read_text()


def test_an_image_without_a_board_is_named(tmp_path, board_files, capsys):
    blank = tmp_path / "empty.png"
    cv2.imwrite(str(blank), np.full((H, W), 128, np.uint8))
    cfg = tmp_path / "molt.toml"
    cfg.write_text("[http]\nport = 8082\n")
    assert main(["calibrate", *board_files[:3], str(blank), "--out", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "empty.png: no 9x6 chessboard" in err and "\n" not in err.strip()
    assert cfg.read_text() == "[http]\nport = 8082\n"  # untouched


@pytest.mark.parametrize("argv, message", [
    (["--board", "9by6"], "must look like 9x6"),
    (["--board", "1x6"], "must be in [2, 50]"),
    (["--square-mm", "0"], "--square-mm 0.0 must be in"),
])
def test_bad_arguments_are_named(tmp_path, board_files, capsys, argv, message):
    assert main(["calibrate", *board_files, "--out", str(tmp_path / "x.toml"), *argv]) == 2
    assert message in capsys.readouterr().err


def test_missing_and_unreadable_images(tmp_path, capsys):
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not an image")
    assert main(["calibrate", str(tmp_path / "nope.png"), "--out", str(tmp_path / "x.toml")]) == 2
    assert "nope.png: no such image file" in capsys.readouterr().err
    assert main(["calibrate", str(junk), "--out", str(tmp_path / "x.toml")]) == 2
    assert "junk.png: not a readable image" in capsys.readouterr().err


def test_replace_lens_table_cases():
    lens = LensModel(((500.0, 0.0, 320.0), (0.0, 500.0, 240.0), (0.0, 0.0, 1.0)), (-0.1, 0.01, 0.0, 0.0, 0.0), (640, 480))
    table = lens_table(lens)
    parsed = tomllib.loads(table)["lens"]
    assert parsed["dist_coeffs"][0] == -0.1 and parsed["frame_size"] == [640, 480]
    assert replace_lens_table("", table, "f") == table
    assert replace_lens_table("[game]\nmodality = 'snooker'\n", table, "f") == "[game]\nmodality = 'snooker'\n\n" + table
    with pytest.raises(MoltError, match="dotted keys or an inline table"):
        replace_lens_table("lens.frame_size = [1, 2]\n", table, "f")
    with pytest.raises(MoltError, match="not valid TOML"):
        replace_lens_table("[game\n", table, "f")
    # A [lens] table last in the file, with a multi-line array.
    doc = "[game]\nmodality = 'carom'\n[lens]\ndist_coeffs = [\n  0.0,\n  0.0,\n]\n"
    out = replace_lens_table(doc, table, "f")
    assert tomllib.loads(out)["lens"]["dist_coeffs"] == [-0.1, 0.01, 0.0, 0.0, 0.0]
    assert tomllib.loads(out)["game"] == {"modality": "carom"}
