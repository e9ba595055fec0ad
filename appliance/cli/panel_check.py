"""``molt panel-test PORT``: drive a connected serial panel through every state so a club can check
its wiring, and print every line the panel sends back.

It plays the box with the real ``Panel`` code (the same thread, parser and replies the daemon
uses) on a stand-in status and controller: STATE idle/armed/shot/processing, a SHOT line, each
MODE, then it listens for the MODE, PIN and REFIND buttons. Run it with the daemon stopped (the
port is opened exclusively). Exit 0 when the panel answered cleanly and every button was seen.
"""
import argparse
import threading
import time
from typing import Any, List, Tuple

from appliance.errors import MoltError
from appliance.state import STATES, Controller, EventBus, Status
from molt_core.table import MODALITIES

# What the reference panel in deploy/panel/ shows for each message (docs/panel-protocol.md).
REFERENCE_LED = {
    "idle": "blue, steady",
    "armed": "green, steady",
    "shot": "red, steady (recording)",
    "processing": "yellow, blinking",
    "SHOT": "two white flashes, then back to the state colour",
    "MODE": "the mode colour for one second (blackball: magenta, carom: cyan, snooker: white)",
}
BUTTONS = ("MODE", "PIN", "REFIND")


class _TestController(Controller):
    """Accepts every command as the daemon would, without a store or a camera."""

    def __init__(self, status: Status, shot_id: str) -> None:
        super().__init__(None, status)
        self.shot_id = shot_id
        self.lock = threading.Lock()
        self.seen: List[str] = []

    def _saw(self, name: str) -> None:
        with self.lock:
            self.seen.append(name)

    def set_modality(self, name: str) -> None:
        super().set_modality(name)
        self._saw("MODE")

    def pin_last(self) -> str:
        self._saw("PIN")
        return self.shot_id

    def refind_baize(self) -> None:
        self._saw("REFIND")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("port", metavar="PORT",
                        help="the panel's port: /dev/serial/by-id/..., /dev/ttyACM0, /dev/ttyTHS1, or a pyserial URL")
    parser.add_argument("--baud", type=int, default=115200, help="line speed in bit/s (default 115200)")
    parser.add_argument("--step-s", type=float, default=1.5,
                        help="how long each state is shown, seconds (default 1.5)")
    parser.add_argument("--boot-wait-s", type=float, default=2.5,
                        help="wait after opening, seconds: an Arduino Nano resets when the port opens (default 2.5)")
    parser.add_argument("--listen-s", type=float, default=20.0,
                        help="how long to wait for the MODE, PIN and REFIND buttons, seconds; 0 skips the "
                             "button check (default 20)")
    parser.add_argument("--open-timeout-s", type=float, default=5.0,
                        help="give up if the port cannot be opened within this time, seconds (default 5)")


def _check(args: argparse.Namespace) -> None:
    for name, lo, hi in (("step_s", 0.01, 60.0), ("boot_wait_s", 0.0, 60.0), ("listen_s", 0.0, 600.0),
                         ("open_timeout_s", 0.1, 120.0)):
        value = getattr(args, name)
        if not lo <= value <= hi:
            raise MoltError(f"--{name.replace('_', '-')} must be in [{lo}, {hi}] s, got {value}")
    if not 1200 <= args.baud <= 4_000_000:
        raise MoltError(f"--baud must be in [1200, 4000000] bit/s, got {args.baud}")


def run(args: argparse.Namespace) -> int:
    from appliance.panel import Panel  # pyserial only when this verb runs

    _check(args)
    t0 = time.monotonic()
    received: List[Tuple[str, str]] = []
    lock = threading.Lock()

    def monitor(direction: str, text: str) -> None:
        arrow = {"rx": "panel>", "tx": "box>  ", "bad": "BAD>  "}.get(direction, direction)
        with lock:
            if direction != "tx":
                received.append((direction, text))
        print(f"{time.monotonic() - t0:7.2f}  {arrow} {text}", flush=True)

    bus = EventBus()
    status = Status(bus, state="idle", modality="snooker", source="panel-test")
    shot_id = time.strftime("%Y%m%d-%H%M%S-000")
    ctl = _TestController(status, shot_id)
    try:
        panel = Panel(args.port, args.baud, ctl, bus, status, reopen_backoff_max_s=1.0, monitor=monitor)
    except ValueError as exc:
        raise MoltError(str(exc)) from None
    panel.start()
    try:
        if not panel.wait_connected(args.open_timeout_s):
            raise MoltError(f"cannot open {args.port} within {args.open_timeout_s:g} s: {panel.last_error} "
                            f"(is the daemon running? is the user in the dialout group?)")
        print(f"opened {args.port} at {args.baud} baud; waiting {args.boot_wait_s:g} s for the panel to start",
              flush=True)
        _pause(panel, args.boot_wait_s, args.port)
        for state in (s for s in STATES if s in REFERENCE_LED):  # "starting" has no colour of its own
            print(f"-- STATE {state}: the LED should be {REFERENCE_LED[state]}", flush=True)
            if status.snapshot()["state"] == state:
                bus.publish("state", {"state": state})  # already current: say it again for the test
            else:
                status.update(state=state)
            _pause(panel, args.step_s, args.port)
        status.update(state="idle")
        print(f"-- SHOT: the LED should show {REFERENCE_LED['SHOT']}", flush=True)
        bus.publish("shot", {"id": shot_id, "n_balls": 15, "n_potted": 2})
        _pause(panel, args.step_s, args.port)
        current = status.snapshot()["modality"]
        for m in [x for x in MODALITIES if x != current] + [current]:
            print(f"-- MODE {m}: the LED should show {REFERENCE_LED['MODE']}", flush=True)
            status.update(modality=m)
            _pause(panel, args.step_s, args.port)
        if args.listen_s > 0:
            print(f"-- press MODE, PIN and REFIND now (listening for {args.listen_s:g} s)", flush=True)
            deadline = time.monotonic() + args.listen_s
            while time.monotonic() < deadline and not set(BUTTONS) <= set(ctl.seen):
                _pause(panel, 0.05, args.port)
    finally:
        panel.stop()
    return _summary(received, ctl.seen, args.listen_s > 0)


def _pause(panel: Any, seconds: float, port: str) -> None:
    """Wait ``seconds`` while the panel thread works; MoltError if the port goes away meanwhile."""
    deadline = time.monotonic() + seconds
    while True:
        if not panel.connected:
            raise MoltError(f"{port}: the panel went away during the test: {panel.last_error}")
        left = deadline - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(left, 0.05))


def _summary(received: List[Tuple[str, str]], seen: List[str], check_buttons: bool) -> int:
    good = [t for d, t in received if d == "rx"]
    bad = [t for d, t in received if d == "bad"]
    problems: List[str] = []
    print(f"-- the panel sent {len(good)} line(s) and {len(bad)} unreadable line(s)")
    if not good:
        problems.append("no line from the panel: check TX/RX (crossed over: panel TX to box RX), GND, "
                        "the port name and the baud rate; the reference panel sends STATUS? when it starts")
    if bad:
        problems.append("unreadable lines: usually a baud rate mismatch (try --baud) or a missing common GND")
    if check_buttons:
        for b in BUTTONS:
            print(f"   button {b:<6} {'seen' if b in seen else 'NOT SEEN'}")
        missing = [b for b in BUTTONS if b not in seen]
        if missing:
            problems.append(f"no press seen from {', '.join(missing)}: check that button's pin and its wire to GND")
    for p in problems:
        print(f"PROBLEM: {p}")
    if not problems:
        print("OK: the panel works")
    return 1 if problems else 0
