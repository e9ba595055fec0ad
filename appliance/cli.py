"""``molt``: the command line. Each verb lives in its own module with ``add_arguments`` and ``run``."""
import argparse
import importlib
import logging
import sys
from typing import List, Optional

from appliance.errors import MoltError

# verb -> (module, one-line help). Modules are imported only when their verb runs.
COMMANDS = {
    "run": ("appliance.cmd_run", "run the daemon: capture, shot detection, tracking, store, HTTP viewer"),
    "track": ("appliance.cmd_track", "track a recorded shot and write its shot file (and X3D)"),
    "simulate": ("appliance.cmd_simulate", "render a synthetic shot clip with exact ground truth"),
    "evaluate": ("appliance.cmd_evaluate", "compare a predicted shot file with ground truth"),
    "calibrate": ("appliance.cmd_calibrate", "chessboard lens calibration into a config file"),
    "bench": ("appliance.cmd_bench", "accuracy and speed benchmarks"),
    "export": ("appliance.cmd_export", "copy the stored shots (and their tracks.csv) into a folder, for backups"),
    "config": ("appliance.cmd_config", "check a config file: `molt config check FILE`"),
    "panel-test": ("appliance.cmd_panel_test", "drive a connected serial panel through every state"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="molt", description="molt: the shot camera for club billiards tables")
    parser.add_argument("-v", "--verbose", action="store_true", help="log debug messages")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        try:
            importlib.import_module(module).add_arguments(p)
        except ImportError as exc:  # a verb whose module is missing must not break the others
            p.set_defaults(_import_error=str(exc))
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s", stream=sys.stderr)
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
