"""The serial panel driven through real pyserial on a pty pair (the test plays the panel)."""
import threading
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

import pytest

from appliance.panel import Panel
from appliance.state import STATES, Controller, EventBus, Status
from tests.helpers.panelpty import PtyPanel, wait_for


class MemoryStore:
    """The two store calls the controller's PIN path uses, in memory."""

    def __init__(self, shots: Optional[List[Dict[str, Any]]] = None) -> None:
        self.shots = list(shots or [])

    def latest(self) -> Optional[Dict[str, Any]]:
        return self.shots[-1] if self.shots else None

    def pin(self, shot_id: str, pinned: bool) -> None:
        for s in self.shots:
            if s["id"] == shot_id:
                s["pinned"] = pinned
                return
        raise KeyError(shot_id)


class RecordingController(Controller):
    def __init__(self, store: Any, status: Status) -> None:
        super().__init__(store, status)
        self.refinds = 0
        self.fail_refind: Optional[Exception] = None

    def refind_baize(self) -> None:
        if self.fail_refind is not None:
            raise self.fail_refind
        self.refinds += 1
        self.status.update(baize_confidence=None)


SHOT = {"id": "20240502-201500-250", "n_balls": 22, "n_potted": 1, "pinned": False}


@pytest.fixture
def box(tmp_path):
    """A status, bus and controller as the daemon has them, and a symlink the panel is opened by."""
    bus = EventBus()
    status = Status(bus, modality="snooker")
    store = MemoryStore()
    ctl = RecordingController(store, status)
    link = tmp_path / "usb-molt-panel"
    panels: List[Panel] = []
    plugged: List[PtyPanel] = []

    class Box:
        pass

    b = Box()
    b.bus, b.status, b.store, b.ctl, b.link = bus, status, store, ctl, link

    def make_panel(**kw: Any) -> Panel:
        kw.setdefault("reopen_backoff_max_s", 0.2)
        kw.setdefault("reopen_backoff_min_s", 0.02)
        p = Panel(kw.pop("url", str(link)), 115200, ctl, bus, status, **kw)
        panels.append(p)
        return p.start()

    def plug() -> PtyPanel:
        pty = PtyPanel(link)
        plugged.append(pty)
        return pty

    b.make_panel, b.plug = make_panel, plug
    yield b
    for p in panels:
        p.stop()
    for pty in plugged:
        pty.unplug()


def connected(box):
    pty = box.plug()
    panel = box.make_panel()
    assert panel.wait_connected(5.0)
    return pty, panel


def test_status_block_is_sent_when_the_port_opens(box):
    pty, panel = connected(box)
    assert pty.expect("STATE idle") == "STATE idle"
    assert pty.expect("MODE snooker") == "MODE snooker"
    assert panel.port_name == str(box.link)


def test_ping_and_status_query(box):
    box.store.shots.append(dict(SHOT))
    pty, panel = connected(box)
    pty.sync()
    pty.send(b"STATUS?\n")
    block = [pty.expect(lambda s: s.startswith("STATE"))]
    while block[-1] != "OK STATUS?":
        block.append(pty.expect(lambda s: True))
    # with no shot event seen yet, the last stored shot is reported
    assert block == ["STATE idle", "MODE snooker", "SHOT 20240502-201500-250 22 1", "OK STATUS?"]


def test_mode_changes_the_status_and_is_announced(box):
    pty, panel = connected(box)
    pty.sync()
    pty.send(b"MODE carom\n")
    assert pty.expect(lambda s: s.startswith("OK MODE")) == "OK MODE carom"
    assert pty.expect(lambda s: s.startswith("MODE")) == "MODE carom"
    assert box.status.snapshot()["modality"] == "carom"
    pty.send(b"mode BLACKBALL\r\n")  # case-insensitive, CRLF
    assert pty.expect(lambda s: s.startswith("OK MODE")) == "OK MODE blackball"
    wait_for(lambda: box.status.snapshot()["modality"] == "blackball", what="modality blackball")


def test_unknown_mode_is_an_err_and_changes_nothing(box):
    pty, panel = connected(box)
    pty.sync()
    pty.send(b"MODE pool\n")
    err = pty.expect(lambda s: s.startswith("ERR"))
    assert err.startswith("ERR bad-argument MODE unknown modality 'pool'")
    assert "blackball, carom, snooker" in err
    assert box.status.snapshot()["modality"] == "snooker"


def test_pin_pins_the_last_shot(box):
    box.store.shots.append({"id": "20240502-200000-000", "n_balls": 22, "n_potted": 0, "pinned": False})
    box.store.shots.append(dict(SHOT))
    pty, panel = connected(box)
    pty.sync()
    pty.send(b"PIN\n")
    assert pty.expect(lambda s: s.startswith("OK PIN")) == "OK PIN 20240502-201500-250"
    assert box.store.shots[-1]["pinned"] is True
    assert box.store.shots[0]["pinned"] is False


def test_pin_without_a_shot_is_an_err(box):
    pty, panel = connected(box)
    pty.sync()
    pty.send(b"PIN\n")
    assert pty.expect(lambda s: s.startswith("ERR")) == "ERR no-shot PIN no shot stored yet"


def test_refind_goes_through_the_controller(box):
    pty, panel = connected(box)
    pty.sync()
    pty.send(b"REFIND\n")
    assert pty.expect(lambda s: s.startswith("OK")) == "OK REFIND"
    assert box.ctl.refinds == 1
    box.ctl.fail_refind = RuntimeError("camera gone")
    pty.send(b"REFIND\n")
    assert pty.expect(lambda s: s.startswith("ERR")) == "ERR failed REFIND RuntimeError: camera gone"
    assert pty.sync() == []  # still serving
    assert panel.running


def test_every_state_change_and_shot_reaches_the_panel(box):
    pty, panel = connected(box)
    pty.sync()
    for state in STATES[1:] + STATES[:1]:
        box.status.update(state=state)
        assert pty.expect(lambda s: s.startswith("STATE")) == f"STATE {state}"
    box.bus.publish("shot", {"id": "20240502-210000-001", "n_balls": 16, "n_potted": 2})
    assert pty.expect(lambda s: s.startswith("SHOT")) == "SHOT 20240502-210000-001 16 2"
    box.status.update(modality="carom")  # e.g. from the admin API
    assert pty.expect(lambda s: s.startswith("MODE")) == "MODE carom"
    box.bus.publish("frame", {"index": 3})  # not a panel event: nothing is sent
    box.bus.publish("shot", {"id": "bad id with spaces", "n_balls": 1, "n_potted": 0})  # dropped
    assert pty.sync() == []
    pty.send(b"STATUS?\n")
    assert pty.expect(lambda s: s.startswith("SHOT")) == "SHOT 20240502-210000-001 16 2"
    assert panel.stats()["events_dropped"] == 1


def test_bad_input_is_answered_and_survived(box):
    pty, panel = connected(box)
    pty.sync()
    pty.send(b"\xff\xfe\x00\x01garbage\n")
    assert pty.expect(lambda s: s.startswith("ERR")).startswith("ERR bad-bytes 4 byte(s)")
    pty.send(b"A" * 1000 + b"\n")
    assert pty.expect(lambda s: s.startswith("ERR")) == "ERR line-too-long longer than 128 bytes"
    pty.send(b"FROB 1 2\n")
    assert pty.expect(lambda s: s.startswith("ERR")) == "ERR unknown-command FROB"
    pty.send(b"PING twice\n")
    assert pty.expect(lambda s: s.startswith("ERR")) == "ERR bad-argument PING takes no argument, got 1"
    # a line the box itself sends is an echo, ignored without a reply (no ERR ping-pong)
    pty.send(b"ERR bad-bytes\nSTATE idle\nOK PIN\n")
    assert pty.sync() == []
    assert panel.stats()["echoes_ignored"] == 3
    pty.send(b"MODE carom\n")
    assert pty.expect(lambda s: s.startswith("OK")) == "OK MODE carom"
    assert box.status.snapshot()["modality"] == "carom"


def test_a_burst_of_hundreds_of_lines(box):
    pty, panel = connected(box)
    pty.sync()
    n = 300
    burst = b"".join(b"PING\n" + b"\x9bJUNK %d\n" % i + b"NOPE\n" for i in range(n))
    writer = threading.Thread(target=pty.send, args=(burst,))
    writer.start()
    wait_for(lambda: pty.received.count("PONG") >= n + 1, timeout_s=20.0, what=f"{n} PONGs")
    writer.join(5.0)
    assert pty.sync() is not None
    stats = panel.stats()
    # every bad line was either answered with ERR or counted as suppressed (flood guard)
    assert stats["errors_sent"] + stats["errors_suppressed"] == 2 * n
    assert stats["errors_suppressed"] > 0
    errs = [s for s in pty.received if s.startswith("ERR")]
    assert len(errs) == stats["errors_sent"]
    assert set(e.split()[1] for e in errs) <= {"bad-bytes", "unknown-command"}
    pty.send(b"MODE blackball\n")
    assert pty.expect(lambda s: s.startswith("OK")) == "OK MODE blackball"


def test_disconnect_mid_line_then_replug_reconnects(box):
    pty, panel = connected(box)
    pty.sync()
    pty.send(b"MODE car")  # the cable is pulled before the newline
    wait_for(lambda: panel.pending_input_bytes == 8, what="the partial line to arrive")
    assert box.status.snapshot()["panel_connected"] is True
    pty.unplug()
    wait_for(lambda: not panel.connected, what="the disconnect to be noticed")
    assert box.status.snapshot()["panel_connected"] is False
    assert panel.stats()["partial_lines_dropped"] == 1
    assert box.status.snapshot()["modality"] == "snooker"  # half a command is never acted on
    wait_for(lambda: panel.stats().get("open_failures", 0) >= 2, what="reopen attempts while unplugged")
    assert panel.running

    box.status.update(state="armed")  # happens while unplugged: reported on replug
    pty2 = box.plug()
    assert panel.wait_connected(5.0)
    assert pty2.expect(lambda s: s.startswith("STATE")) == "STATE armed"
    assert pty2.expect(lambda s: s.startswith("MODE")) == "MODE snooker"
    pty2.send(b"om\nMODE carom\n")  # the tail of the lost line is just a bad command now
    assert pty2.expect(lambda s: s.startswith("ERR")) == "ERR unknown-command om"
    assert pty2.expect(lambda s: s.startswith("OK")) == "OK MODE carom"
    assert panel.stats()["opens"] == 2
    assert panel.stats()["disconnects"] == 1
    assert box.status.snapshot()["panel_connected"] is True


def test_panel_absent_at_start_is_found_when_plugged(box):
    panel = box.make_panel()  # the symlink does not exist yet
    wait_for(lambda: panel.stats().get("open_failures", 0) >= 3, what="failed open attempts")
    assert not panel.connected and panel.running
    assert "usb-molt-panel" in panel.last_error
    pty = box.plug()
    assert panel.wait_connected(5.0)
    assert pty.sync() is not None


def test_callable_url_is_resolved_at_every_reopen(box, tmp_path):
    current = {}
    pty = PtyPanel()
    current["path"] = pty.path
    panel = box.make_panel(url=lambda: current["path"])
    try:
        assert panel.wait_connected(5.0)
        pty.sync()
        pty.unplug()
        wait_for(lambda: not panel.connected, what="disconnect")
        pty = PtyPanel()
        current["path"] = pty.path
        wait_for(lambda: panel.connected, what="reconnect to the new pty")
        assert panel.port_name == pty.path
        pty.send(b"PING\n")
        assert pty.expect("PONG") == "PONG"
    finally:
        pty.unplug()


def test_monitor_sees_both_directions(box):
    seen = []
    pty = box.plug()
    panel = box.make_panel(monitor=lambda d, s: seen.append((d, s)))
    assert panel.wait_connected(5.0)
    pty.send(b"\xffx\nPING\n")
    pty.expect("PONG")
    wait_for(lambda: ("tx", "PONG") in seen, what="monitor to see PONG")
    assert ("tx", "STATE idle") in seen and ("rx", "PING") in seen
    assert any(d == "bad" and s.startswith("bad-bytes") for d, s in seen)


def test_loop_url_echo_does_not_feed_back(box):
    """loop:// returns everything the box writes as panel input: nothing may loop."""
    panel = box.make_panel(url="loop://")
    assert panel.wait_connected(5.0)
    wait_for(lambda: panel.stats().get("echoes_ignored", 0) >= 1, what="the status block echoed back")
    box.status.update(modality="carom")
    box.status.update(modality="blackball")
    box.status.update(state="armed")
    wait_for(lambda: panel.stats().get("lines_out", 0) >= 5, what="events sent")
    wait_for(lambda: panel.stats().get("echoes_ignored", 0) >= 5, what="events echoed")
    stats = panel.stats()
    assert stats["lines_out"] == 5  # STATE idle, MODE snooker, MODE carom, MODE blackball, STATE armed
    assert stats.get("errors_sent", 0) == 0 and stats.get("commands", 0) == 0
    assert box.status.snapshot()["modality"] == "blackball"  # echoed MODE lines changed nothing


def test_a_panel_that_stops_reading_does_not_block_the_thread(box):
    pty = box.plug()
    panel = box.make_panel(write_timeout_s=0.05)
    assert panel.wait_connected(5.0)
    pty.sync()
    pty.pause()  # the panel stops reading; the pty buffer fills up
    for i in range(400):
        for j in range(100):
            box.bus.publish("shot", {"id": f"s{i}-{j}", "n_balls": 22, "n_potted": 0})
        time.sleep(0.01)  # let the panel thread write (publishing never waits for it)
        if panel.stats().get("writes_dropped", 0) > 0:
            break
    assert panel.stats().get("writes_dropped", 0) > 0
    assert panel.connected and panel.running
    pty.pause(False)  # the panel reads again: the same connection carries on
    pty.send(b"MODE carom\n")
    assert pty.expect("OK MODE carom", timeout_s=10.0) == "OK MODE carom"


def test_stop_closes_the_port_and_leaves_the_bus(box):
    pty, panel = connected(box)
    panel.stop()
    assert not panel.running and not panel.connected
    assert box.bus._subs == []


@pytest.mark.parametrize("kwargs, match", [
    ({"url": "nosuch://x"}, "panel url 'nosuch://x'"),
    ({"url": ""}, "panel url must be"),
    ({"url": None}, "panel url must be"),
    ({"baud": 300}, r"baud must be an int in \[1200, 4000000\], got 300"),
    ({"baud": "115200"}, "baud must be an int"),
    ({"reopen_backoff_max_s": 0.0}, r"reopen_backoff_max_s must be in \[0.1, 600.0\]"),
    ({"write_timeout_s": 100.0}, "write_timeout_s must be in"),
    ({"reopen_backoff_min_s": 5.0, "reopen_backoff_max_s": 1.0}, "exceeds"),
    ({"max_line_bytes": 4}, "max_line_bytes"),
])
def test_constructor_rejects_bad_arguments(box, kwargs, match):
    args = {"url": "loop://", "baud": 115200}
    args.update(kwargs)
    url, baud = args.pop("url"), args.pop("baud")
    with pytest.raises(ValueError, match=match):
        Panel(url, baud, box.ctl, box.bus, box.status, **args)


def test_panel_module_is_python38_syntax():
    import ast
    root = Path(__file__).resolve().parents[3] / "appliance"
    for name in ("panel/__init__.py", "panel/protocol.py"):
        ast.parse((root / name).read_text(), feature_version=(3, 8))


def test_a_real_panel_may_repeat_the_mode_just_announced(box):
    """Echo suppression applies only to a link that echoed a box-only line."""
    pty, panel = connected(box)
    pty.sync()
    box.status.update(modality="carom")
    pty.expect("MODE carom")
    box.status.update(modality="blackball")
    pty.expect("MODE blackball")
    pty.send(b"MODE carom\n")  # within a second of the box saying MODE carom
    assert pty.expect(lambda s: s.startswith("OK")) == "OK MODE carom"
    wait_for(lambda: box.status.snapshot()["modality"] == "carom", what="modality carom")
