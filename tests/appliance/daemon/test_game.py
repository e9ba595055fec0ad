"""A switch of game on the running daemon (panel MODE, admin API) keeps the configured ball set
for the configured game: away to another game and back gives the configured Modality again."""
from appliance.config import build_modality
from appliance.daemon import Daemon
from appliance.daemon.sdnotify import Notifier
from tests.helpers.daemon_helpers import (
    FakePipeline,
    ScriptSource,
    make_config,
    run_in_thread,
    session_script,
    wait_for,
)


def test_away_and_back_restores_the_custom_set(tmp_path):
    script, _ = session_script(shots=0, still=200)
    cfg = make_config(tmp_path, game={"modality": "carom", "ball_diameter_mm": 61.5,
                                      "balls": [{"colour": "white"}, {"colour": "yellow"}, {"colour": "red"}]})
    configured = build_modality(cfg.game)
    assert configured.balls[0].radius_mm == 30.75
    d = Daemon(cfg, notifier=Notifier(""), open_source=lambda url, rt: ScriptSource(script, pace_s=0.005),
               make_pipeline=FakePipeline, exit_at_end=True, install_signals=False, http_port=0)
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: d.ready, 20)
        assert d.loop.modality == configured
        d.controller.set_modality("snooker")
        assert wait_for(lambda: d.loop.modality.name == "snooker", 10)
        assert d.loop.modality.balls[0].radius_mm == 25.5 and len(d.loop.modality.balls) == 22
        d.controller.set_modality("carom")
        assert wait_for(lambda: d.loop.modality.name == "carom", 10)
        assert d.loop.modality == configured
        assert d.status.snapshot()["modality"] == "carom"
    finally:
        d.request_stop("test")
        t.join(30)
    assert result == [0]
