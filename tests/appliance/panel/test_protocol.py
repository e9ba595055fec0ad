"""The panel line protocol without I/O: splitting, parsing, formatting (docs/panel-protocol.md)."""
import pytest

from appliance.panel import protocol as proto
from appliance.panel.protocol import Command, LineSplitter, ProtocolError, Received


def lines(items):
    return [i.line if i.line is not None else ("!" + i.error) for i in items]


# ----------------------------------------------------------------- splitting

def test_terminators_lf_cr_crlf_and_empty_lines():
    sp = LineSplitter()
    assert lines(sp.feed(b"PING\nPIN\r\nREFIND\r\n\n\r\r  \t \nSTATUS?\n")) == ["PING", "PIN", "REFIND", "STATUS?"]
    assert sp.pending_bytes == 0


def test_a_line_split_across_chunks_is_joined():
    sp = LineSplitter()
    out = []
    for ch in [b"MO", b"DE sn", b"ooker", b"\r", b"\nPI", b"NG\n"]:
        out += sp.feed(ch)
    assert lines(out) == ["MODE snooker", "PING"]


def test_one_byte_at_a_time():
    sp = LineSplitter()
    out = []
    for b in b"MODE carom\r\nPING\n":
        out += sp.feed(bytes([b]))
    assert lines(out) == ["MODE carom", "PING"]


def test_length_cap_is_exact():
    sp = LineSplitter(max_line_bytes=16)
    ok = b"A" * 16
    assert lines(sp.feed(ok + b"\n")) == ["A" * 16]
    assert lines(sp.feed(b"B" * 17 + b"\n")) == ["!line-too-long"]


def test_over_long_line_is_one_error_and_is_discarded_up_to_the_terminator():
    sp = LineSplitter()
    out = sp.feed(b"X" * 100)
    assert out == []
    out = sp.feed(b"X" * 100)              # crosses the cap: reported once
    assert lines(out) == ["!line-too-long"]
    out = sp.feed(b"Y" * 5000)             # still the same line: nothing more, bounded memory
    assert out == [] and sp.pending_bytes == 0
    assert lines(sp.feed(b"PING\nPING\n")) == ["PING"]  # the first was the tail of the long line
    assert lines(sp.feed(b"Z" * 300 + b"\nPING\n")) == ["!line-too-long", "PING"]


def test_bytes_outside_printable_ascii_reject_the_line_only():
    sp = LineSplitter()
    out = sp.feed(b"\xff\xfe\x00junk\nPI\x07NG\nPING\n\x80\n")
    assert lines(out) == ["!bad-bytes", "!bad-bytes", "PING", "!bad-bytes"]
    assert "0xff" in out[0].detail and "3 byte" in out[0].detail


def test_tab_is_allowed_and_whitespace_stripped():
    sp = LineSplitter()
    assert lines(sp.feed(b"  MODE\tcarom  \n")) == ["MODE\tcarom"]


def test_reset_drops_a_partial_line():
    sp = LineSplitter()
    assert sp.feed(b"MODE car") == []
    assert sp.pending_bytes == 8
    assert sp.reset() == 8
    assert lines(sp.feed(b"om\nPING\n")) == ["om", "PING"]


def test_splitter_rejects_a_silly_cap():
    with pytest.raises(ValueError, match="max_line_bytes"):
        LineSplitter(max_line_bytes=2)


# ----------------------------------------------------------------- parsing

@pytest.mark.parametrize("line, cmd", [
    ("PING", Command("PING")),
    ("ping", Command("PING")),
    ("PIN", Command("PIN")),
    ("REFIND", Command("REFIND")),
    ("status?", Command("STATUS?")),
    ("MODE snooker", Command("MODE", "snooker")),
    ("mode  BLACKBALL", Command("MODE", "blackball")),
    ("MODE\tcarom", Command("MODE", "carom")),
])
def test_parse_commands(line, cmd):
    assert proto.parse_command(line) == cmd


@pytest.mark.parametrize("line, code, fragment", [
    ("FOO", "unknown-command", "FOO"),
    ("STATUS", "unknown-command", "STATUS"),
    ("MODE", "bad-argument", "MODE takes 1 argument, got 0"),
    ("MODE snooker carom", "bad-argument", "got 2"),
    ("PING now", "bad-argument", "PING takes no argument"),
    ("MODE sn<>ker", "bad-argument", "MODE sn<>ker"),
])
def test_parse_errors_name_the_problem(line, code, fragment):
    with pytest.raises(ProtocolError) as info:
        proto.parse_command(line)
    assert info.value.code == code
    assert fragment in info.value.detail


def test_box_keywords_are_echoes():
    for line in ["STATE idle", "SHOT a 1 0", "OK PING", "ERR bad-bytes", "PONG", "pong"]:
        assert proto.is_echo(line)
    for line in ["PING", "MODE carom", "STATUS?", ""]:
        assert not proto.is_echo(line)


# ----------------------------------------------------------------- formatting

def test_formatters():
    assert proto.format_state("armed") == "STATE armed"
    assert proto.format_mode("carom") == "MODE carom"
    assert proto.format_shot("20240101-120000-123", 22, 3) == "SHOT 20240101-120000-123 22 3"
    assert proto.format_ok("PIN", "20240101-120000-123") == "OK PIN 20240101-120000-123"
    assert proto.format_ok("STATUS?") == "OK STATUS?"
    assert proto.format_err("failed", "REFIND boom\nnext\x00") == "ERR failed REFIND boom next?"
    assert proto.format_err("bad-bytes") == "ERR bad-bytes"
    assert proto.PONG == "PONG"


def test_err_lines_are_capped():
    line = proto.format_err("failed", "x" * 1000)
    assert len(line) == proto.MAX_LINE_BYTES


@pytest.mark.parametrize("call, match", [
    (lambda: proto.format_state("recording"), "state must be one of idle, armed, shot, processing"),
    (lambda: proto.format_mode("two words"), "modality must be"),
    (lambda: proto.format_shot("id with space", 1, 0), "shot id must be"),
    (lambda: proto.format_shot("a", 2, 3), "n_potted <= n_balls"),
    (lambda: proto.format_shot("a", -1, 0), "n_potted <= n_balls"),
    (lambda: proto.format_ok("HELLO"), "command must be one of"),
    (lambda: proto.format_err("oops"), "ERR code must be one of"),
])
def test_formatters_reject_bad_values(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_event_to_line():
    assert proto.event_to_line({"kind": "state", "data": {"state": "shot"}}) == "STATE shot"
    assert proto.event_to_line({"kind": "modality", "data": {"modality": "carom"}}) == "MODE carom"
    assert proto.event_to_line({"kind": "modality", "data": {"modality": None}}) is None
    assert proto.event_to_line({"kind": "shot", "data": {"id": "s1", "n_balls": 16, "n_potted": 1}}) == "SHOT s1 16 1"
    assert proto.event_to_line({"kind": "frame", "data": {}}) is None
    with pytest.raises(ValueError, match="n_balls"):
        proto.event_to_line({"kind": "shot", "data": {"id": "s1"}})
    with pytest.raises(ValueError, match="state must be"):
        proto.event_to_line({"kind": "state", "data": {}})


def test_status_lines():
    assert proto.status_lines({"state": "armed", "modality": "snooker"}, ("s1", 22, 0)) == [
        "STATE armed", "MODE snooker", "SHOT s1 22 0"]
    assert proto.status_lines({"state": "weird", "modality": None}, None) == ["STATE idle"]


def test_received_items_carry_text_or_error():
    assert Received(line="PING").error is None
