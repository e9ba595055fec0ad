"""The serial panel's line protocol, without any I/O: split bytes into lines, parse the panel's
commands, format the box's messages. The full specification is docs/panel-protocol.md.

Everything here is pure (bytes and str in, str and small frozen dataclasses out) so it can be
tested on lists of byte strings, and so a second implementation (the reference sketch in
deploy/panel/, a test's fake panel) can follow the same rules.

Lines are ASCII, at most ``MAX_LINE_BYTES`` bytes before the terminator; CR, LF or CRLF end a
line and empty lines are ignored. Panel -> box: ``MODE <m>``, ``PIN``, ``REFIND``, ``STATUS?``,
``PING`` (keywords are case-insensitive). Box -> panel: ``STATE <s>``, ``SHOT <id> <balls>
<potted>``, ``MODE <m>``, ``OK <cmd> [<arg>]``, ``ERR <code> [<detail>]``, ``PONG``.
"""
import re
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Tuple

from appliance.state import STATES

MAX_LINE_BYTES = 128
"""Longest line accepted or sent, in bytes, not counting the terminator."""

# Commands the panel may send, with the number of arguments each takes.
COMMANDS: Dict[str, int] = {"MODE": 1, "PIN": 0, "REFIND": 0, "STATUS?": 0, "PING": 0}

# Keywords only the box sends. A line starting with one of these that arrives at the box is
# an echo (a terminal with local echo, TX wired to RX, loop://), never a command: it is
# ignored without a reply, so an echoing link cannot turn an ERR into an endless ERR loop.
BOX_KEYWORDS = ("STATE", "SHOT", "OK", "ERR", "PONG")

# ERR codes (the first word after ERR); the rest of an ERR line is free text for people.
ERR_UNKNOWN_COMMAND = "unknown-command"
ERR_BAD_ARGUMENT = "bad-argument"
ERR_LINE_TOO_LONG = "line-too-long"
ERR_BAD_BYTES = "bad-bytes"
ERR_NO_SHOT = "no-shot"
ERR_FAILED = "failed"
ERR_CODES = (ERR_UNKNOWN_COMMAND, ERR_BAD_ARGUMENT, ERR_LINE_TOO_LONG, ERR_BAD_BYTES, ERR_NO_SHOT,
             ERR_FAILED)

_TOKEN = re.compile(r"^[A-Za-z0-9_.:\-]{1,64}$")
_PRINTABLE = frozenset(range(0x20, 0x7F)) | {0x09}


class ProtocolError(ValueError):
    """A line the box cannot act on; ``code`` is one of ``ERR_CODES``, ``detail`` says why."""

    def __init__(self, code: str, detail: str) -> None:
        super().__init__(f"{code}: {detail}")
        self.code = code
        self.detail = detail


@dataclass(frozen=True)
class Command:
    """One parsed panel command: ``name`` in ``COMMANDS`` (upper case), ``arg`` its argument
    (lower case, for MODE) or None."""

    name: str
    arg: Optional[str] = None


@dataclass(frozen=True)
class Received:
    """One item split from the byte stream: a decoded ``line`` (str, stripped, non-empty), or
    an ``error`` (an ERR code) for a line that was too long or held bytes outside printable ASCII."""

    line: Optional[str] = None
    error: Optional[str] = None
    detail: str = ""


class LineSplitter:
    """Turns a byte stream into lines, enforcing the length cap and the ASCII rule.

    ``feed(data)`` takes any chunk of bytes (a line may be split across chunks) and returns the
    complete lines it finished, in order. A line longer than ``max_line_bytes`` is reported once
    as ``line-too-long`` and the rest of it, up to the next terminator, is discarded, so a
    stream of garbage without newlines costs one error and bounded memory. ``reset()`` drops a
    partial line (a disconnect in the middle of a line) and returns how many bytes it dropped.
    """

    def __init__(self, max_line_bytes: int = MAX_LINE_BYTES) -> None:
        if not 8 <= int(max_line_bytes) <= 4096:
            raise ValueError(f"max_line_bytes must be in [8, 4096], got {max_line_bytes!r}")
        self.max_line_bytes = int(max_line_bytes)
        self._buf = bytearray()
        self._discarding = False

    def feed(self, data: bytes) -> List[Received]:
        out: List[Received] = []
        start = 0
        n = len(data)
        while start < n:
            end = _find_terminator(data, start)
            piece = data[start:n if end < 0 else end]
            if not self._discarding:
                room = self.max_line_bytes - len(self._buf)
                if len(piece) > room:
                    self._buf.clear()
                    self._discarding = True
                    out.append(Received(error=ERR_LINE_TOO_LONG,
                                        detail=f"longer than {self.max_line_bytes} bytes"))
                else:
                    self._buf += piece
            if end < 0:
                break
            if self._discarding:
                self._discarding = False
            elif self._buf:
                item = _decode(bytes(self._buf))
                self._buf.clear()
                if item is not None:
                    out.append(item)
            start = end + 1
        return out

    def reset(self) -> int:
        dropped = len(self._buf)
        self._buf.clear()
        self._discarding = False
        return dropped

    @property
    def pending_bytes(self) -> int:
        """Bytes of an unfinished line held so far."""
        return len(self._buf)


def _find_terminator(data: bytes, start: int) -> int:
    lf = data.find(b"\n", start)
    cr = data.find(b"\r", start)
    if lf < 0:
        return cr
    if cr < 0:
        return lf
    return min(lf, cr)


def _decode(raw: bytes) -> Optional[Received]:
    bad = [b for b in raw if b not in _PRINTABLE]
    if bad:
        return Received(error=ERR_BAD_BYTES,
                        detail=f"{len(bad)} byte(s) outside printable ASCII (first 0x{bad[0]:02x})")
    text = raw.decode("ascii").strip()
    if not text:
        return None  # whitespace only: ignored like an empty line
    return Received(line=text)


def is_echo(line: str) -> bool:
    """True for a line starting with a keyword only the box sends (see ``BOX_KEYWORDS``)."""
    word = line.split(None, 1)[0].upper() if line.strip() else ""
    return word in BOX_KEYWORDS


def parse_command(line: str) -> Command:
    """Parse one decoded line from the panel into a ``Command``.

    Raises ``ProtocolError`` (``unknown-command`` or ``bad-argument``) naming the word or
    argument at fault. Keywords are case-insensitive; a MODE argument is lower-cased (the
    controller decides whether the modality exists).
    """
    words = line.split()
    if not words:
        raise ProtocolError(ERR_UNKNOWN_COMMAND, "empty line")
    name = words[0].upper()
    if name not in COMMANDS:
        raise ProtocolError(ERR_UNKNOWN_COMMAND, sanitize(words[0], 24))
    nargs = COMMANDS[name]
    args = words[1:]
    if len(args) != nargs:
        want = "no argument" if nargs == 0 else f"{nargs} argument"
        raise ProtocolError(ERR_BAD_ARGUMENT, f"{name} takes {want}, got {len(args)}")
    if name == "MODE":
        arg = args[0].lower()
        if not _TOKEN.match(arg):
            raise ProtocolError(ERR_BAD_ARGUMENT, f"MODE {sanitize(arg, 24)}")
        return Command(name, arg)
    return Command(name)


def sanitize(text: str, max_chars: int = MAX_LINE_BYTES) -> str:
    """``text`` made safe for one protocol line: printable ASCII only (others become '?'),
    whitespace runs collapsed to one space, at most ``max_chars`` characters."""
    chars = [" " if c.isspace() else (c if 0x20 <= ord(c) < 0x7F else "?") for c in str(text)]
    out = " ".join("".join(chars).split())
    return out[:max_chars]


def _token(value: Any, what: str) -> str:
    text = str(value)
    if not _TOKEN.match(text):
        raise ValueError(f"{what} must be 1-64 characters of [A-Za-z0-9_.:-], got {value!r}")
    return text


def _line(text: str) -> str:
    return text[:MAX_LINE_BYTES]


def format_state(state: str) -> str:
    """``STATE <s>`` for ``s`` in ``STATES``; ValueError names a bad state."""
    if state not in STATES:
        raise ValueError(f"state must be one of {', '.join(STATES)}, got {state!r}")
    return f"STATE {state}"


def format_mode(modality: str) -> str:
    """``MODE <m>``: the box's current modality (a token, e.g. ``snooker``)."""
    return f"MODE {_token(modality, 'modality')}"


def format_shot(shot_id: str, n_balls: int, n_potted: int) -> str:
    """``SHOT <id> <balls> <potted>``: a stored shot, its ball count and balls potted (ints >= 0)."""
    nb, npot = int(n_balls), int(n_potted)
    if nb < 0 or npot < 0 or npot > nb:
        raise ValueError(f"shot counts must satisfy 0 <= n_potted <= n_balls, got n_balls={n_balls!r} "
                         f"n_potted={n_potted!r}")
    return f"SHOT {_token(shot_id, 'shot id')} {nb} {npot}"


def format_ok(command: str, arg: Optional[str] = None) -> str:
    """``OK <cmd> [<arg>]``: the acknowledgement of a panel command."""
    if command not in COMMANDS:
        raise ValueError(f"command must be one of {', '.join(COMMANDS)}, got {command!r}")
    return _line(f"OK {command}" if arg is None else f"OK {command} {_token(arg, 'argument')}")


def format_err(code: str, detail: str = "") -> str:
    """``ERR <code> [<detail>]``, cut to ``MAX_LINE_BYTES``; ``code`` is one of ``ERR_CODES``."""
    if code not in ERR_CODES:
        raise ValueError(f"ERR code must be one of {', '.join(ERR_CODES)}, got {code!r}")
    detail = sanitize(detail)
    return _line(f"ERR {code} {detail}" if detail else f"ERR {code}")


PONG = "PONG"


def event_to_line(event: Dict[str, Any]) -> Optional[str]:
    """The line an EventBus event becomes on the panel, or None if the panel does not show it.

    ``{"kind": "state", "data": {"state": s}}`` -> ``STATE s``; ``"modality"`` with
    ``{"modality": m}`` -> ``MODE m``; ``"shot"`` with ``{"id", "n_balls", "n_potted"}`` ->
    ``SHOT ...``. Other kinds give None; a malformed event of a shown kind raises ValueError.
    """
    kind = event.get("kind")
    data = event.get("data") or {}
    if kind == "state":
        return format_state(data.get("state"))
    if kind == "modality":
        if data.get("modality") is None:
            return None
        return format_mode(data["modality"])
    if kind == "shot":
        try:
            return format_shot(data["id"], data["n_balls"], data["n_potted"])
        except (KeyError, TypeError) as exc:
            raise ValueError(f"shot event needs id, n_balls, n_potted: {exc}") from None
    return None


def status_lines(snapshot: Dict[str, Any], last_shot: Optional[Tuple[str, int, int]]) -> List[str]:
    """The status block (without the final ``OK STATUS?``): ``STATE``, then ``MODE`` if the
    modality is known, then ``SHOT`` for ``last_shot`` = (id, n_balls, n_potted) if any.

    ``snapshot`` is ``Status.snapshot()``; an unknown state is reported as ``idle``.
    """
    state = snapshot.get("state")
    lines = [format_state(state if state in STATES else "idle")]
    modality = snapshot.get("modality")
    if modality is not None:
        lines.append(format_mode(modality))
    if last_shot is not None:
        lines.append(format_shot(*last_shot))
    return lines
