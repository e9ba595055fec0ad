"""``molt config check FILE``: ok and what the file describes, or exit 2 naming the file and key."""
import json
from pathlib import Path

from appliance.cli import main

DATA = Path(__file__).resolve().parents[2] / "data"
ROOT = Path(__file__).resolve().parents[3]


def test_check_prints_the_game_the_file_describes(capsys):
    assert main(["config", "check", str(DATA / "realrig-snooker.toml")]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{DATA / 'realrig-snooker.toml'}: ok")
    assert "22 balls (15 red," in out and "52.3 mm" in out and "1881 x 943 mm" in out


def test_check_json_is_json_only(capsys):
    assert main(["config", "check", "--json", str(DATA / "carom-match.toml")]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["modality"] == "carom" and data["table"]["length_mm"] == 2840.0
    assert [b["diameter_mm"] for b in data["balls"]] == [61.5, 61.5, 61.5] and data["table"]["pockets"] == []


def test_check_of_a_bad_file_exits_2_naming_file_and_key(tmp_path, capsys):
    bad = tmp_path / "molt.toml"
    bad.write_text('[game]\nmodality = "snooker"\n[game.table]\npreset = "pool_9"\n')
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "game.table.preset" in err and "did you mean 'pool_9ft'" in err
    assert main(["config", "check", str(tmp_path / "absent.toml")]) == 2
    assert "config file not found" in capsys.readouterr().err


def test_installer_checks_the_config_with_the_verb():
    text = (ROOT / "deploy" / "install.sh").read_text()
    assert '"$VENV/bin/molt" config check "$CONF_DIR/molt.toml"' in text
