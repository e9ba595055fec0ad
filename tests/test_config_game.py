"""[game]'s shortcuts (ball_diameter_mm, counted balls, table presets) give the same Modality as
the long form; unknown names and keys are errors with a suggestion; a switch of game keeps the
configured set for the configured game."""
import sys
from pathlib import Path

import pytest

from appliance.config import build_modality, config_and_modality, game_for_modality, load_config, parse_config
from appliance.errors import MoltError
from molt_core.table import modality_preset
from molt_core.table_presets import TABLE_PRESETS

if sys.version_info >= (3, 11):
    import tomllib as _toml
else:  # pragma: no cover
    import tomli as _toml

DATA = Path(__file__).resolve().parent / "data"
SNOOKER_COLOURS = ("yellow", "green", "brown", "blue", "pink", "black", "white")


def _long_snooker(diameter_mm):
    """The snooker set written out ball by ball, as realrig-snooker.toml used to (22 entries)."""
    reds = [{"id": f"red_{i}", "colour": "red", "diameter_mm": diameter_mm} for i in range(1, 16)]
    return reds + [{"id": c, "colour": c, "diameter_mm": diameter_mm} for c in SNOOKER_COLOURS]


def _modality(game):
    return build_modality(parse_config({"game": game}).game)


def test_ball_diameter_and_counted_balls_give_the_long_forms_modality():
    long_form = _modality({"modality": "snooker", "balls": _long_snooker(52.3)})
    by_size = _modality({"modality": "snooker", "ball_diameter_mm": 52.3})
    counted = _modality({"modality": "snooker", "ball_diameter_mm": 52.3,
                         "balls": [{"colour": "red", "count": 15}] + [{"colour": c} for c in SNOOKER_COLOURS]})
    assert by_size == long_form
    assert counted == long_form
    assert [b.id for b in long_form.balls][:2] == ["red_1", "red_2"] and long_form.ball("pink").radius_mm == 52.3 / 2
    # the size reached every ball, and only the size changed from the preset
    preset = modality_preset("snooker")
    assert [(b.id, b.colour) for b in by_size.balls] == [(b.id, b.colour) for b in preset.balls]
    assert {b.radius_mm for b in by_size.balls} == {26.15} and {b.radius_mm for b in preset.balls} == {25.5}


def test_realrig_file_in_short_form_is_its_old_long_form():
    short = load_config(str(DATA / "realrig-snooker.toml"))
    data = _toml.loads((DATA / "realrig-snooker.toml").read_text())
    data["game"].pop("ball_diameter_mm")
    data["game"]["balls"] = _long_snooker(52.3)
    assert build_modality(short.game) == build_modality(parse_config(data).game)
    assert build_modality(short.game).min_balls == 1


def test_table_preset_gives_the_long_form_and_its_keys_still_override():
    long_form = _modality({"modality": "carom", "table": {"length_mm": 2840.0, "width_mm": 1420.0},
                           "balls": [{"id": c, "colour": c, "diameter_mm": 61.5} for c in ("white", "yellow", "red")],
                           "min_balls": 3})
    assert _modality({"modality": "carom", "table": {"preset": "carom_match"}}) == long_form
    carom_file = build_modality(load_config(str(DATA / "carom-match.toml")).game)
    assert (carom_file.table.length_mm, carom_file.balls[0].radius_mm, carom_file.min_balls) == (2840.0, 30.75, 3)

    snooker = _modality({"modality": "snooker", "table": {"preset": "snooker_regulation"}})
    assert (snooker.table.length_mm, snooker.table.width_mm) == (3569.0, 1778.0)
    assert snooker.balls[0].radius_mm == 26.25 and snooker.table.corner_pocket_radius_mm == 43.0
    nine = _modality({"modality": "blackball", "table": {"preset": "pool_9ft", "width_mm": 1260.0},
                      "ball_diameter_mm": 57.0})
    assert (nine.table.length_mm, nine.table.width_mm, nine.table.side_pocket_radius_mm) == (2540.0, 1260.0, 63.5)
    assert nine.balls[3].radius_mm == 28.5  # [game] ball_diameter_mm beats the preset's 57.15
    eight = _modality({"modality": "blackball", "table": {"preset": "pool_8ft"}})
    assert (eight.table.length_mm, eight.table.width_mm, eight.balls[0].radius_mm) == (2235.0, 1118.0, 57.15 / 2)
    assert _modality({"modality": "carom", "table": {"preset": "paper"}}) == modality_preset("carom")
    assert set(TABLE_PRESETS) == {"paper", "snooker_regulation", "pool_9ft", "pool_8ft", "carom_match"}


def test_a_ball_own_size_beats_the_games():
    m = _modality({"modality": "carom", "ball_diameter_mm": 61.5,
                   "balls": [{"colour": "white", "diameter_mm": 60.0}, {"colour": "yellow"}, {"colour": "red"}]})
    assert [(b.id, b.radius_mm) for b in m.balls] == [("white", 30.0), ("yellow", 30.75), ("red", 30.75)]
    prefixed = _modality({"modality": "blackball", "balls": [{"id": "spot", "colour": "red", "count": 2},
                                                             {"colour": "white"}]})
    assert [b.id for b in prefixed.balls] == ["spot_1", "spot_2", "white"]
    assert prefixed.balls[0].radius_mm == 28.5  # the modality's size when nothing else says


def test_custom_set_keeps_the_presets_min_balls_up_to_its_size():
    assert _modality({"modality": "carom", "balls": [{"colour": "white"}, {"colour": "yellow"},
                                                     {"colour": "red"}]}).min_balls == 3
    assert _modality({"modality": "carom", "balls": [{"colour": "white"}, {"colour": "red"}]}).min_balls == 2
    assert _modality({"modality": "snooker", "balls": [{"colour": "red", "count": 3}]}).min_balls == 2


@pytest.mark.parametrize("game, words", [
    ({"modality": "snoker"}, ["game.modality", "'snoker'", "did you mean 'snooker'", "blackball, carom, snooker"]),
    ({"modality": "bowls", "balls": [{"colour": "white"}]}, ["game.modality", "'bowls'", "allowed"]),
    ({"table": {"preset": "pool_9"}}, ["game.table.preset", "'pool_9'", "did you mean 'pool_9ft'"]),
    ({"balls": [{"colour": "red", "count": 2}, {"id": "red_2", "colour": "red"}]}, ["game.balls", "repeated: red_2"]),
    ({"balls": [{"colour": "Red"}]}, ["game.balls[0]", "'Red'", "give id"]),
    ({"balls": [{"colour": "purple"}]}, ["game.balls", "'purple'", "[game.colours.purple]"]),
    ({"modality": "carom", "balls": [{"colour": "white"}], "min_balls": 2}, ["game.min_balls=2", "1..1"]),
    ({"balls": []}, ["game.balls", "empty"]),
    ({"table": {"length_mm": 900.0, "width_mm": 1000.0}}, ["game.table", "width_mm=1000"]),
])
def test_bad_game_is_an_error_naming_the_file_and_the_key(tmp_path, game, words):
    with pytest.raises(MoltError) as err:
        parse_config({"game": game}, str(tmp_path / "molt.toml"))
    msg = str(err.value)
    assert msg.startswith(str(tmp_path / "molt.toml")), msg
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("text, words", [
    ("[game]\nball_diameter = 52.3\n", ["unknown key 'game.ball_diameter'", "did you mean 'ball_diameter_mm'"]),
    ("[game.table]\nlenght_mm = 2000.0\n", ["'game.table.lenght_mm'", "did you mean 'length_mm'"]),
    ('[[game.balls]]\ncolour = "red"\ncuont = 3\n', ["'game.balls.0.cuont'", "did you mean 'count'"]),
    ("[sorce]\nfps = 20.0\n", ["unknown key 'sorce'", "did you mean 'source'"]),
    ("[shot]\nzzz_q = 1\n", ["unknown key 'shot.zzz_q'"]),
])
def test_unknown_keys_get_a_suggestion(tmp_path, text, words):
    path = tmp_path / "molt.toml"
    path.write_text(text)
    with pytest.raises(MoltError) as err:
        load_config(str(path))
    msg = str(err.value)
    for w in words:
        assert w in msg, msg
    if "zzz" in text:
        assert "did you mean" not in msg


def test_switching_game_keeps_the_configured_set_for_the_configured_game():
    cfg = load_config(str(DATA / "realrig-snooker.toml"))
    configured = build_modality(cfg.game)
    carom = build_modality(game_for_modality(cfg.game, "carom"))
    assert [b.id for b in carom.balls] == ["white", "yellow", "red"] and carom.balls[0].radius_mm == 28.5
    assert carom.min_balls == 3 and carom.table.length_mm == 1881.0  # the same table and camera
    assert carom.camera == configured.camera
    assert build_modality(game_for_modality(cfg.game, "snooker")) == configured
    with pytest.raises(ValueError, match="did you mean 'carom'"):
        game_for_modality(cfg.game, "carrom")
    # the CLI's --modality goes the same way
    assert config_and_modality(str(DATA / "realrig-snooker.toml"), "snooker")[1] == configured
    with pytest.raises(MoltError, match="--modality 'snoker'.*did you mean 'snooker'"):
        config_and_modality(str(DATA / "realrig-snooker.toml"), "snoker")
