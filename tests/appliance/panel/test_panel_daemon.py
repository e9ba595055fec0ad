"""Issue 6's done-when: the real pyserial panel code on a pty pair against a running daemon on a
synthetic source. Every panel command changes what /api/status (or the store) reports, every
state change reaches the panel, and an unplug followed by a replug reconnects."""
import httpx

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
from tests.helpers.panelpty import PtyPanel


def _status(d):
    return httpx.get(d.http_url + "/api/status", timeout=5).json()


def test_panel_drives_a_running_daemon(tmp_path):
    link = tmp_path / "ttyPANEL"
    panel = PtyPanel(link)
    # a still table, one shot, then a long still period so the daemon keeps running
    script, truth = session_script(shots=1, still=300)
    cfg = make_config(tmp_path, panel={"port": str(link), "reopen_backoff_max_s": 0.2})
    d = Daemon(cfg, notifier=Notifier(""), open_source=lambda url, rt: ScriptSource(script, pace_s=0.02),
               make_pipeline=FakePipeline, exit_at_end=False, install_signals=False, http_port=0)
    t, result = run_in_thread(d)
    try:
        assert wait_for(lambda: d.ready and d.panel is not None, 30)
        assert wait_for(lambda: _status(d).get("panel_connected") is True, 10)

        # MODE: the game switches and /api/status says so; the panel hears the new mode
        assert _status(d)["modality"] == "carom"
        panel.send("MODE snooker\n")
        panel.expect("OK MODE snooker")
        assert wait_for(lambda: _status(d)["modality"] == "snooker", 10)
        panel.expect("MODE snooker", timeout_s=10)
        panel.send("MODE pool9\n")
        assert panel.expect(lambda s: s.startswith("ERR")).startswith("ERR bad-argument MODE")

        # the shot: its state changes and the stored shot reach the panel
        panel.expect("STATE shot", timeout_s=30)
        shot_line = panel.expect(lambda s: s.startswith("SHOT "), timeout_s=30)
        shot_id = shot_line.split()[1]
        assert wait_for(lambda: _status(d)["last_shot_id"] == shot_id, 10)
        panel.expect("STATE idle", timeout_s=30)

        # PIN: the latest shot is pinned in the store the API serves
        panel.send("PIN\n")
        panel.expect(f"OK PIN {shot_id}")
        meta = httpx.get(f"{d.http_url}/api/shots/{shot_id}", timeout=5).json()
        assert meta["pinned"] is True

        # REFIND and STATUS?
        panel.send("REFIND\n")
        panel.expect("OK REFIND")
        panel.send("STATUS?\n")
        block = []
        while True:
            line = panel.expect(lambda s: True)
            block.append(line)
            if line == "OK STATUS?":
                break
        assert "MODE snooker" in block and any(s.startswith("STATE ") for s in block)
        assert any(s.startswith(f"SHOT {shot_id} ") for s in block)

        # garbage and an over-long line are answered or dropped; the daemon carries on
        panel.send(b"\xff\xfe\x00garbage\n" + b"X" * 600 + b"\n")
        assert panel.sync() is not None
        assert _status(d)["camera_connected"] is True

        # unplug: the API says so; replug on the same name: reconnected and answering
        panel.unplug()
        assert wait_for(lambda: _status(d).get("panel_connected") is False, 10)
        panel = PtyPanel(link)
        assert wait_for(lambda: _status(d).get("panel_connected") is True, 10)
        panel.sync()
        panel.send("MODE blackball\n")
        panel.expect("OK MODE blackball")
        assert wait_for(lambda: _status(d)["modality"] == "blackball", 10)
    finally:
        d.request_stop("test")
        t.join(30)
        panel.unplug()
    assert result == [0]
