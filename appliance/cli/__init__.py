"""``molt``: the command line. Each verb lives in its own module of this package (``appliance.cli.<verb>``;
``panel-test`` is ``panel_check``) with ``add_arguments`` and ``run``.

Global flags go anywhere on the line (``molt -v track ...`` or ``molt track ... -v``):
``-v/--verbose`` (debug messages), ``-q/--quiet`` (warnings and errors only), ``-V/--version``.
One short-flag scheme across the verbs (``SHORT_FLAGS``): ``-c`` config, ``-m`` modality, ``-o``
output, ``-j`` JSON (only JSON on stdout then), and no other short flag. Under systemd (stderr is
the journal: ``$JOURNAL_STREAM``) log lines carry no timestamp of their own (the journal adds
one) and start with their syslog priority (``<3>`` error, ``<4>`` warning, ``<6>`` info,
``<7>`` debug), so ``journalctl -p warning`` filters them.
"""
import argparse
import importlib
import logging
import os
import sys
from typing import List, Optional

from appliance.errors import MoltError

# verb -> (module, one-line help). Modules are imported only when their verb runs.
COMMANDS = {
    "run": ("appliance.cli.run", "run the daemon: capture, shot detection, tracking, store, HTTP viewer"),
    "warmup": ("appliance.cli.warmup", "compile every kernel the daemon uses into the JIT cache (before it arms)"),
    "track": ("appliance.cli.track", "track a recorded shot and write its shot file (and X3D)"),
    "simulate": ("appliance.cli.simulate", "render a synthetic shot clip with exact ground truth"),
    "evaluate": ("appliance.cli.evaluate", "compare a predicted shot file with ground truth"),
    "calibrate": ("appliance.cli.calibrate", "chessboard lens calibration into a config file"),
    "bench": ("appliance.cli.bench", "accuracy and speed benchmarks"),
    "export": ("appliance.cli.export", "copy the stored shots (and their tracks.csv) into a folder, for backups"),
    "config": ("appliance.cli.config", "check a config file: `molt config check FILE`"),
    "panel-test": ("appliance.cli.panel_check", "drive a connected serial panel through every state"),
}

# The one short-flag scheme: a short flag always means the same long one.
SHORT_FLAGS = {"-c": "--config", "-m": "--modality", "-o": "--out", "-j": "--json",
               "-v": "--verbose", "-q": "--quiet", "-V": "--version", "-h": "--help"}

EXAMPLES = {
    "run": ["molt run", "molt run -c /etc/molt/molt.toml",
            "molt run --source synth:snooker --state-dir ./var --listen 127.0.0.1:8080"],
    "warmup": ["molt warmup", "molt warmup -c /etc/molt/molt.toml", "molt warmup --simulator --list"],
    "track": ["molt track clip.avi -m snooker -o shot.json --x3d shot.x3d",
              "molt track clip.avi -c molt.toml -o shot.json --csv tracks.csv --picture shot.svg --overlay overlay.mp4",
              "molt track 'synth:carom?seed=3' -o shot.json"],
    "simulate": ["molt simulate -m snooker --seed 3 -o sim/", "molt simulate -m carom --tier hard --shots 3 -o session/"],
    "evaluate": ["molt evaluate sim/truth.json shot.json", "molt evaluate sim/truth.json shot.json -j"],
    "calibrate": ["molt calibrate board-*.jpg -o /etc/molt/molt.toml --board 9x6 --square-mm 25"],
    "bench": ["molt bench --quick", "molt bench --sections speed -j", "molt bench --sections accuracy --seeds 1 -o bench.json"],
    "export": ["molt export /media/usb/molt-backup", "molt export --since 2026-12-01 /media/usb/molt-backup"],
    "config": ["molt config check /etc/molt/molt.toml", "molt config check -j molt.toml"],
    "panel-test": ["molt panel-test /dev/ttyUSB0", "molt panel-test 'loop://' --step-s 0.5"],
}

PRIORITY = {logging.CRITICAL: 2, logging.ERROR: 3, logging.WARNING: 4, logging.INFO: 6, logging.DEBUG: 7}


class JournalFormatter(logging.Formatter):
    """``<priority>name: message``: the journal timestamps each line and reads the priority prefix."""

    def format(self, record: logging.LogRecord) -> str:
        prio = PRIORITY.get(record.levelno, 6 if record.levelno < logging.WARNING else 4)
        text = f"{record.name}: {record.getMessage()}"
        if record.exc_info:
            text += "\n" + self.formatException(record.exc_info)
        # a multi-line message keeps its priority on every line
        return "\n".join(f"<{prio}>{line}" for line in text.split("\n"))


def configure_logging(verbose: bool = False, quiet: bool = False, stream=None) -> logging.Handler:
    """One handler on the root logger: journal format under systemd, timestamped otherwise."""
    root = logging.getLogger()
    root.setLevel(logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO)
    ours = [h for h in root.handlers if getattr(h, "_molt", False)]
    if root.handlers and not ours and stream is None:
        return root.handlers[0]  # as logging.basicConfig: someone (a test runner) already logs
    for h in ours:
        root.removeHandler(h)
    handler = logging.StreamHandler(stream if stream is not None else sys.stderr)
    handler._molt = True  # type: ignore[attr-defined]
    if os.environ.get("JOURNAL_STREAM"):
        handler.setFormatter(JournalFormatter())
    else:
        handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root.addHandler(handler)
    return handler


def _common(version: str) -> argparse.ArgumentParser:
    """The global flags, accepted before the verb (defaults) and after it (SUPPRESS: given only)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("-v", "--verbose", action="store_true", default=argparse.SUPPRESS, help="log debug messages")
    p.add_argument("-q", "--quiet", action="store_true", default=argparse.SUPPRESS, help="log warnings and errors only")
    p.add_argument("-V", "--version", action="version", version=f"molt {version}")
    return p


def build_parser() -> argparse.ArgumentParser:
    from molt_core import __version__
    common = _common(__version__)
    parser = argparse.ArgumentParser(prog="molt", description="molt: the shot camera for club billiards tables",
                                     parents=[common], formatter_class=argparse.RawDescriptionHelpFormatter,
                                     epilog="examples:\n  molt run\n  molt track clip.avi -m snooker -o shot.json\n"
                                            "  molt <command> -h   (each command's flags and examples)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, (module, help_text) in COMMANDS.items():
        examples = "examples:\n" + "\n".join("  " + e for e in EXAMPLES.get(name, []))
        p = sub.add_parser(name, help=help_text, description=help_text, parents=[common], epilog=examples,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        p.set_defaults(_module=module)
        try:
            importlib.import_module(module).add_arguments(p)
        except ImportError as exc:  # a verb whose module is missing must not break the others
            p.set_defaults(_import_error=str(exc))
        _global_flags_below(p, common)
        if p.epilog != examples and p.epilog:  # a verb that set its own examples keeps them
            continue
        p.epilog = examples
    return parser


def _global_flags_below(parser: argparse.ArgumentParser, common: argparse.ArgumentParser) -> None:
    """Give a verb's own sub-commands (``config check``) the global flags too."""
    for action in parser._actions:  # argparse has no public walk over sub-commands
        if isinstance(action, argparse._SubParsersAction):
            for child in action.choices.values():
                for flag in common._actions:
                    if not any(o in child._option_string_actions for o in flag.option_strings):
                        child._add_action(flag)
                _global_flags_below(child, common)


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    configure_logging(getattr(args, "verbose", False), getattr(args, "quiet", False))
    if getattr(args, "_import_error", None):
        print(f"molt {args.command}: not available: {args._import_error}", file=sys.stderr)
        return 2
    try:
        return int(importlib.import_module(args._module).run(args) or 0)
    except MoltError as exc:
        print(f"molt {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
