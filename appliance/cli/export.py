"""``molt export [--since DATE] [--state-dir DIR] [--config FILE] [--json] DEST``: copy the stored
shots into DEST for a backup, one folder per shot as the store keeps them
(``DEST/<id>/shot.json, shot.x3d, thumbnail.png, meta.json``) plus its ``tracks.csv``.

Reads the store's folders only (no index, no lock), so it runs beside the daemon. A shot already
complete in DEST is skipped, so a nightly run copies the new shots only. Each folder is written
under a temporary name and renamed once whole. To restore, copy the folders back into the
state directory's ``shots/`` and restart molt: the index is rebuilt from the folders
(deploy/README.md, "Backup").
"""
import argparse
import datetime as _dt
import json
import os
import shutil
import sys
from pathlib import Path
from typing import Dict, List, Optional

from appliance.errors import MoltError
from appliance.store.files import FILES, META, fsync_dir, id_time, valid_shot_id

EXAMPLES = """examples:
  molt export /media/usb/molt-backup
  molt export --since 2026-12-01 /media/usb/molt-backup
  molt export --since 2026-12-21T18:00:00Z --state-dir ./var --json ./backup
"""
CSV_NAME = "tracks.csv"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EXAMPLES
    parser.add_argument("dest", metavar="DEST", help="the backup folder (created if missing)")
    parser.add_argument("--since", default=None, metavar="DATE",
                        help="only shots from this UTC date or time on (2026-12-01 or 2026-12-01T18:00:00Z)")
    parser.add_argument("--state-dir", default=None, metavar="DIR", help="the store (default: the config's store.state_dir)")
    parser.add_argument("--config", "-c", default=None, metavar="FILE", help="config file (TOML)")
    parser.add_argument("--json", "-j", action="store_true", help="print what was exported as JSON only")


def parse_since(text: str) -> float:
    """'2026-12-01', '2026-12-01T18:00', '2026-12-01T18:00:00Z' or with an offset -> Unix seconds
    (UTC when no zone is given). MoltError naming the value."""
    t = text.strip()
    if t.endswith("Z") or t.endswith("z"):
        t = t[:-1] + "+00:00"
    try:
        d = _dt.datetime.fromisoformat(t)
    except ValueError:
        raise MoltError(f"--since {text!r}: expected a date or time like 2026-12-01 or 2026-12-01T18:00:00Z") from None
    if d.tzinfo is None:
        d = d.replace(tzinfo=_dt.timezone.utc)
    return d.timestamp()


def _state_dir(args: argparse.Namespace) -> Path:
    if args.state_dir:
        return Path(args.state_dir)
    from appliance.config import load_config
    return Path(load_config(args.config).store.state_dir)


def export_shots(state_dir: Path, dest: Path, since_s: Optional[float] = None) -> Dict[str, List[str]]:
    """Copy every shot folder (from ``since_s`` on) into ``dest``: {"exported", "skipped", "gone"}
    lists of ids. MoltError naming the folder when the store or the destination is unusable."""
    from appliance.exports.tracks_csv import tracks_csv
    shots = state_dir / "shots"
    if not shots.is_dir():
        raise MoltError(f"{state_dir}: no shot store here (no shots/ folder); give --state-dir")
    try:
        dest.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MoltError(f"{dest}: cannot create the backup folder: {exc.strerror or exc}") from None
    out: Dict[str, List[str]] = {"exported": [], "skipped": [], "gone": []}
    for shot_id in sorted(p.name for p in shots.iterdir() if valid_shot_id(p.name)):
        if since_s is not None and id_time(shot_id) < since_s:
            continue
        target = dest / shot_id
        names = FILES + (META, CSV_NAME)
        if target.is_dir() and all((target / n).is_file() for n in names):
            out["skipped"].append(shot_id)
            continue
        tmp = dest / f".{shot_id}.{os.getpid()}.tmp"
        try:
            shutil.rmtree(str(tmp), ignore_errors=True)
            tmp.mkdir()
            for name in FILES + (META,):
                shutil.copy2(str(shots / shot_id / name), str(tmp / name))
            record = json.loads((tmp / "shot.json").read_text(encoding="utf-8"))
            (tmp / CSV_NAME).write_text(tracks_csv(record), encoding="utf-8", newline="")
            for name in names:
                with open(str(tmp / name), "rb") as fh:
                    os.fsync(fh.fileno())
            if target.exists():
                shutil.rmtree(str(target))
            os.rename(str(tmp), str(target))
        except FileNotFoundError:  # deleted (retention, admin) while we copied it
            shutil.rmtree(str(tmp), ignore_errors=True)
            out["gone"].append(shot_id)
            continue
        except (OSError, ValueError) as exc:
            shutil.rmtree(str(tmp), ignore_errors=True)
            raise MoltError(f"{target}: cannot export shot {shot_id}: {exc}") from None
        out["exported"].append(shot_id)
    fsync_dir(dest)
    return out


def run(args: argparse.Namespace) -> int:
    since = parse_since(args.since) if args.since else None
    state = _state_dir(args)
    result = export_shots(state, Path(args.dest), since)
    if args.json:
        sys.stdout.write(json.dumps(dict(result, dest=str(args.dest), state_dir=str(state))) + "\n")
        return 0
    print(f"exported {len(result['exported'])} shots to {args.dest} ({len(result['skipped'])} already there"
          f"{', %d deleted meanwhile' % len(result['gone']) if result['gone'] else ''})")
    return 0


__all__ = ["export_shots", "parse_since"]
