"""The reference panel sketch (deploy/panel/molt_panel) compiled for the host with g++ against a
stand-in Arduino.h, driven by scripts: LED colours per state, buttons, debounce, heartbeat, and
that everything it sends parses with the box's own parser."""
import shutil
import subprocess
from pathlib import Path
from typing import List, Tuple

import pytest

from appliance.panel import protocol as proto

ROOT = Path(__file__).resolve().parents[3]
SKETCH = ROOT / "deploy" / "panel" / "molt_panel" / "molt_panel.ino"
HOST = Path(__file__).resolve().parent / "panel_sketch"
LED_PINS = ("9", "10", "6")          # R, G, B on a Nano / Pro Micro
BTN_MODE, BTN_PIN, BTN_REFIND = 2, 3, 4

BLUE, GREEN, RED, YELLOW, OFF = (0, 0, 255), (0, 255, 0), (255, 0, 0), (255, 160, 0), (0, 0, 0)
MAGENTA, CYAN, WHITE = (255, 0, 255), (0, 255, 255), (255, 255, 255)


@pytest.fixture(scope="module")
def host_binary(tmp_path_factory) -> Path:
    gxx = shutil.which("g++")
    if gxx is None:
        pytest.skip("g++ is not installed: the sketch cannot be compiled for the host")
    out = tmp_path_factory.mktemp("sketch") / "molt_panel_host"
    cmd = [gxx, "-std=c++11", "-Wall", "-Wextra", "-Werror", "-I", str(HOST), "-x", "c++", str(SKETCH),
           "-x", "none", str(HOST / "host_main.cpp"), "-o", str(out)]
    res = subprocess.run(cmd, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    return out


def run(binary: Path, script: List[str]) -> Tuple[List[str], List[Tuple[int, int, int]]]:
    """Run a script; return the lines the sketch sent and the LED colours queried, in order."""
    res = subprocess.run([str(binary), *LED_PINS], input="\n".join(script) + "\n", capture_output=True,
                         text=True, timeout=30)
    assert res.returncode == 0, res.stderr
    tx, leds = [], []
    for line in res.stdout.splitlines():
        if line.startswith("TX "):
            tx.append(line[3:])
        elif line.startswith("LED "):
            leds.append(tuple(int(v) for v in line.split()[1:]))
    return tx, leds


def press(pin: int, hold_ms: int = 60) -> List[str]:
    return [f"press {pin}", f"wait {hold_ms}", f"release {pin}", "wait 60"]


def test_boot_asks_for_status_and_shows_no_box(host_binary):
    tx, leds = run(host_binary, ["wait 100", "led"])
    assert tx == ["STATUS?"]
    assert leds == [OFF]


def test_every_state_has_its_colour(host_binary):
    block = proto.status_lines({"state": "idle", "modality": "snooker"}, ("20240502-201500-250", 22, 1))
    script = [f"rx {line}" for line in block] + ["rx OK STATUS?", "wait 1200", "led"]
    for state in ("armed", "shot"):
        script += [f"rx {proto.format_state(state)}", "wait 5", "led"]
    script += ["rx STATE processing", "wait 1", "led", "wait 250", "led"]
    _, leds = run(host_binary, script)
    assert leds == [BLUE, GREEN, RED, YELLOW, OFF]


def test_shot_mode_pin_and_err_overlays(host_binary):
    script = ["rx STATE armed", "wait 1200",
              "rx SHOT 20240502-201500-250 22 1", "wait 10", "led", "wait 200", "led", "wait 700", "led",
              "rx MODE blackball", "wait 10", "led", "wait 1000", "led",
              "rx MODE carom", "wait 10", "led", "wait 1000",
              "rx OK PIN 20240502-201500-250", "wait 10", "led", "wait 700",
              "rx ERR no-shot PIN no shot stored yet", "wait 10", "led", "wait 700", "led"]
    _, leds = run(host_binary, script)
    assert leds == [WHITE, OFF, GREEN, MAGENTA, GREEN, CYAN, GREEN, RED, GREEN]


def test_mode_button_cycles_from_the_mode_the_box_reports(host_binary):
    script = (press(BTN_MODE) + ["rx STATE idle", "rx MODE carom"] + press(BTN_MODE) + ["rx MODE snooker"]
              + press(BTN_MODE))
    tx, _ = run(host_binary, script)
    assert tx == ["STATUS?", "MODE blackball", "MODE snooker", "MODE blackball"]


def test_pin_and_refind_buttons_and_debounce(host_binary):
    bounce = []
    for _ in range(4):  # contact bounce: 5 ms on, 5 ms off, then held
        bounce += [f"press {BTN_PIN}", "wait 5", f"release {BTN_PIN}", "wait 5"]
    script = (["press 3", "wait 10", "release 3", "wait 100"]  # a 10 ms glitch is not a press
              + bounce + press(BTN_PIN) + press(BTN_REFIND))
    tx, _ = run(host_binary, script)
    assert tx == ["STATUS?", "PIN", "REFIND"]


def test_everything_the_sketch_sends_parses_on_the_box(host_binary):
    script = ["rx STATE idle", "rx MODE snooker"] + press(BTN_MODE) + press(BTN_PIN) + press(BTN_REFIND) + ["wait 5100"]
    tx, _ = run(host_binary, script)
    assert tx == ["STATUS?", "MODE blackball", "PIN", "REFIND", "PING"]
    for line in tx:
        proto.parse_command(line)  # raises ProtocolError if the two sides disagree


def test_first_word_from_the_box_that_is_not_a_state_asks_for_status(host_binary):
    tx, _ = run(host_binary, ["wait 10", "rx PONG", "wait 10", "rx PONG", "wait 10"])
    assert tx == ["STATUS?", "STATUS?"]  # at boot, then once when the box is first heard


def test_heartbeat_silence_and_catch_up(host_binary):
    script = ["rx STATE idle", "wait 1000", "led", "wait 12500", "led",  # no word for 12 s: no box
              "rx PONG", "wait 5", "led"]                               # back: asks STATUS? again
    tx, leds = run(host_binary, script)
    assert leds == [BLUE, OFF, BLUE]
    assert tx.count("PING") == 2
    assert tx[-1] == "STATUS?"


def test_overlong_lines_and_garbage_are_ignored(host_binary):
    script = ["rx STATE armed", "rx " + "X" * 300 + "STATE shot", "rxhex ff00fe0a",
              "rx STATE bogus", "wait 1200", "led", "rx STATE shot", "wait 5", "led"]
    _, leds = run(host_binary, script)
    assert leds == [GREEN, RED]
