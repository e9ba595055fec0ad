"""[game.table]'s pocket setting: typed, bounded, errors naming the key and the file, and the
values reaching TableSpec (defaults: the preset's pockets, centred on the cushion lines)."""
import pytest

from appliance.config import build_modality, load_config, parse_config
from appliance.errors import MoltError
from molt_core.table import modality_preset


def _game(**table):
    return {"game": {"modality": "snooker", "table": table}}


def test_pocket_setback_reaches_the_table_and_defaults_are_the_preset():
    cfg = parse_config(_game(side_pocket_diameter_mm=91.0, side_pocket_setback_mm=24.0, corner_pocket_setback_mm=-5.0))
    t = build_modality(cfg.game).table
    assert (t.side_pocket_setback_mm, t.corner_pocket_setback_mm) == (24.0, -5.0)
    assert t.pockets()[4].centre_mm == (t.length_mm / 2.0, -24.0)
    assert t.pockets()[0].centre_mm == (5.0, 5.0)
    assert build_modality(parse_config({}).game).table == modality_preset("snooker").table


@pytest.mark.parametrize("table, words", [
    ({"side_pocket_setbak_mm": 20.0}, ["unknown key", "game.table.side_pocket_setbak_mm"]),
    ({"side_pocket_setback_mm": 250.0}, ["game.table.side_pocket_setback_mm", "200"]),
    ({"side_pocket_setback_mm": "deep"}, ["game.table.side_pocket_setback_mm"]),
    ({"side_pocket_setback_mm": 45.0}, ["game.table.side_pocket_setback_mm=45.0", "side_pocket_diameter_mm=90"]),
    ({"corner_pocket_setback_mm": -31.0}, ["game.table.corner_pocket_setback_mm=-31.0", "corner_pocket_diameter_mm=86"]),
    ({"side_pocket_diameter_mm": 0.0, "side_pocket_setback_mm": 5.0}, ["game.table.side_pocket_setback_mm=5.0"]),
])
def test_bad_pocket_setting_is_named_with_file_and_key(tmp_path, table, words):
    lines = "\n".join(f"{k} = {v!r}".replace("'", '"') for k, v in table.items())
    path = tmp_path / "molt.toml"
    path.write_text(f'[game]\nmodality = "snooker"\n[game.table]\n{lines}\n')
    with pytest.raises(MoltError) as err:
        load_config(str(path))
    msg = str(err.value)
    assert msg.startswith(str(path))
    for w in words:
        assert w in msg, msg


def test_example_config_documents_the_pocket_keys_with_their_defaults():
    from pathlib import Path
    text = (Path(__file__).resolve().parents[1] / "deploy" / "molt.toml.example").read_text()
    assert "# corner_pocket_setback_mm = 0.0" in text
    assert "# side_pocket_setback_mm = 0.0" in text
