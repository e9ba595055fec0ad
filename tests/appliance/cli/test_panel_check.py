"""``molt panel-test`` against a fake panel on a pty pair."""
import threading

import pytest

from appliance.cli import main
from appliance.errors import MoltError
from tests.helpers.panelpty import PtyPanel

FAST = ["--boot-wait-s", "0.05", "--step-s", "0.05", "--open-timeout-s", "3"]


def play_reference_panel(pty: PtyPanel, press_buttons: bool = True) -> threading.Thread:
    """Behave like deploy/panel/: ask STATUS? once the box speaks, press the buttons at the end."""

    def panel() -> None:
        pty.expect(lambda s: s.startswith("STATE"))
        pty.send(b"STATUS?\n")
        pty.expect("MODE carom", timeout_s=10.0)
        pty.expect("MODE snooker", timeout_s=10.0)  # the last MODE step
        if press_buttons:
            pty.send(b"MODE blackball\n")
            pty.send(b"PIN\n")
            pty.send(b"REFIND\n")

    t = threading.Thread(target=panel, daemon=True)
    t.start()
    return t


def test_drives_every_state_and_sees_every_button(capsys):
    pty = PtyPanel()
    try:
        t = play_reference_panel(pty)
        rc = main(["panel-test", pty.path, *FAST, "--listen-s", "10"])
        t.join(5.0)
    finally:
        pty.unplug()
    out = capsys.readouterr().out
    assert rc == 0, out
    got = pty.received
    for line in ["STATE idle", "STATE armed", "STATE shot", "STATE processing", "MODE blackball", "MODE carom",
                 "MODE snooker", "OK STATUS?", "OK MODE blackball", "OK REFIND"]:
        assert line in got, (line, got)
    order = [s for s in got if s.startswith("STATE")]
    assert order[-5:] == ["STATE idle", "STATE armed", "STATE shot", "STATE processing", "STATE idle"]
    shots = [s for s in got if s.startswith("SHOT")]
    assert len(shots) == 1 and shots[0].endswith(" 15 2")
    assert any(s.startswith("OK PIN ") for s in got)
    assert "panel> STATUS?" in out and "panel> REFIND" in out and "box>   STATE shot" in out
    assert "-- STATE processing: the LED should be yellow, blinking" in out
    assert "OK: the panel works" in out


def test_missing_button_fails_and_says_which(capsys):
    pty = PtyPanel()
    try:
        t = play_reference_panel(pty, press_buttons=False)
        rc = main(["panel-test", pty.path, *FAST, "--listen-s", "0.3"])
        t.join(5.0)
    finally:
        pty.unplug()
    out = capsys.readouterr().out
    assert rc == 1
    assert "button PIN    NOT SEEN" in out
    assert "PROBLEM: no press seen from MODE, PIN, REFIND" in out


def test_silent_panel_and_garbage_are_reported(capsys):
    pty = PtyPanel()
    try:
        def garbage() -> None:
            pty.expect(lambda s: s.startswith("STATE"))
            pty.send(b"\xf0\x0f\xaa\n")  # what a baud rate mismatch looks like

        t = threading.Thread(target=garbage, daemon=True)
        t.start()
        rc = main(["panel-test", pty.path, *FAST, "--listen-s", "0"])
        t.join(5.0)
    finally:
        pty.unplug()
    out = capsys.readouterr().out
    assert rc == 1
    assert "no line from the panel" in out and "baud rate mismatch" in out
    assert "BAD>   bad-bytes" in out


def test_unopenable_port_is_a_one_line_error(tmp_path, capsys):
    rc = main(["panel-test", str(tmp_path / "no-such-tty"), "--open-timeout-s", "0.3"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "molt panel-test: error: cannot open" in err and "no-such-tty" in err


@pytest.mark.parametrize("argv, match", [
    (["--baud", "50"], r"--baud must be in \[1200, 4000000\]"),
    (["--step-s", "0"], r"--step-s must be in"),
    (["--listen-s", "-1"], r"--listen-s must be in"),
])
def test_bad_arguments_name_the_option(argv, match):
    import argparse

    from appliance.cli import panel_check
    parser = argparse.ArgumentParser()
    panel_check.add_arguments(parser)
    args = parser.parse_args(["loop://", *argv])
    with pytest.raises(MoltError, match=match):
        panel_check.run(args)


def test_bad_url_scheme_is_a_molt_error():
    import argparse

    from appliance.cli import panel_check
    parser = argparse.ArgumentParser()
    panel_check.add_arguments(parser)
    with pytest.raises(MoltError, match="nosuch"):
        panel_check.run(parser.parse_args(["nosuch://x"]))
