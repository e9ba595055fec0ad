"""``molt config check FILE``: validate a config file as the daemon would, without starting it.

Prints one line per section of interest (the game it builds, the source, the HTTP bind) and
exits 0; a bad file is one line naming the file, the key and what is allowed, exit 2 (the
installer runs this before it installs the unit)."""
import argparse
import json
import sys

from appliance.config import build_modality, load_config
from appliance.config_game import describe_modality

EXAMPLES = """examples:
  molt config check /etc/molt/molt.toml
  molt config check --json tests/data/realrig-snooker.toml
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EXAMPLES
    sub = parser.add_subparsers(dest="config_command", metavar="ACTION")
    sub.required = True
    check = sub.add_parser("check", help="validate a config file (exit 2 naming the key when it is wrong)",
                           epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    check.add_argument("file", metavar="FILE", help="the TOML config file (e.g. /etc/molt/molt.toml)")
    check.add_argument("--json", "-j", action="store_true", help="print the game it describes as JSON only")


def run(args: argparse.Namespace) -> int:
    cfg = load_config(args.file, required=True)
    m = build_modality(cfg.game)
    if args.json:
        out = {"file": args.file, "ok": True, "modality": m.name, "min_balls": m.min_balls,
               "balls": [{"id": b.id, "colour": b.colour, "diameter_mm": round(2.0 * b.radius_mm, 4)} for b in m.balls],
               "table": {"length_mm": m.table.length_mm, "width_mm": m.table.width_mm,
                         "pockets": [{"kind": p.kind, "centre_mm": list(p.centre_mm), "radius_mm": p.radius_mm}
                                     for p in m.table.pockets()]},
               "source": cfg.source.url, "http": f"{cfg.http.host}:{cfg.http.port}"}
        sys.stdout.write(json.dumps(out) + "\n")
        return 0
    print(f"{args.file}: ok")
    print(f"  game    {describe_modality(m)}")
    print(f"  source  {cfg.source.url or 'synth:' + m.name + ' (none set: a synthetic table)'}")
    print(f"  http    {cfg.http.host}:{cfg.http.port}, admin {'on' if cfg.http.admin_token else 'off (no admin_token)'}")
    return 0
