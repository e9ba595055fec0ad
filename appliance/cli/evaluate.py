"""``molt evaluate GT PRED [--json] [--match-px PX]``: the paper's tracking metrics of a predicted
shot file against its ground truth (both molt-shot/1), as a table or as JSON."""
import argparse
import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional

from appliance.errors import MoltError
from molt_core.metrics import evaluate_tracks
from molt_core.shot import ShotFormatError, ShotTrack, shot_from_dict


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("gt", metavar="GT", help="ground-truth shot file (molt-shot/1 JSON, e.g. truth.json)")
    parser.add_argument("pred", metavar="PRED", help="predicted shot file (molt-shot/1 JSON, e.g. from molt track)")
    parser.add_argument("--json", "-j", action="store_true", help="print the metrics as JSON instead of a table")
    parser.add_argument("--match-px", type=float, default=None, metavar="PX",
                        help="match threshold in pixels (default: each true ball's radius)")


def load_shot_file(path: str) -> ShotTrack:
    """Read and check a molt-shot/1 JSON file; MoltError naming the file and the problem."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MoltError(f"{path}: no such shot file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise MoltError(f"{path}: cannot read shot file: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MoltError(f"{path}: not valid JSON: {exc}") from None
    try:
        return shot_from_dict(data)
    except (ShotFormatError, ValueError, TypeError) as exc:
        raise MoltError(f"{path}: not a molt-shot/1 shot: {exc}") from None


def _num(x: Optional[float], fmt: str = "{:.4f}") -> str:
    return "-" if x is None else fmt.format(x)


def format_metrics(m: Dict[str, Any], title: str = "") -> str:
    """The metrics dict of ``evaluate_tracks`` as a plain-text table (summary, then per ball)."""
    lines: List[str] = []
    if title:
        lines.append(title)
    rows = [("IDF1", _num(m["idf1"])), ("MOTA", _num(m["mota"])), ("MOTP (px)", _num(m["motp_px"], "{:.3f}")),
            (f"Jaccard ({m['n_moving']} moving)", _num(m["jaccard"])), ("ID switches", str(m["id_switches"])),
            ("false positives", str(m["fp"])), ("misses", str(m["fn"])),
            ("targets / hypotheses", f"{m['targets']} / {m['hypotheses']}"), ("frames", str(m["n_frames"]))]
    w = max(len(r[0]) for r in rows)
    lines += [f"  {k:<{w}}  {v}" for k, v in rows]
    lines.append("")
    head = ("ball", "pred", "moving", "frames", "matched", "mean px", "max px", "Jaccard")
    body = []
    for gid, b in m["per_ball"].items():
        body.append((gid, b["pred_id"] or "-", "yes" if b["moving"] else "no", str(b["frames"]), str(b["matched_frames"]),
                     _num(b["mean_px"], "{:.2f}"), _num(b["max_px"], "{:.2f}"), _num(b["jaccard"], "{:.3f}")))
    widths = [max(len(str(r[i])) for r in [head] + body) for i in range(len(head))]
    for r in [head] + body:
        lines.append("  " + "  ".join(str(c).ljust(widths[i]) if i < 3 else str(c).rjust(widths[i]) for i, c in enumerate(r)))
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    gt = load_shot_file(args.gt)
    pred = load_shot_file(args.pred)
    if args.match_px is not None and not args.match_px > 0:
        raise MoltError(f"--match-px={args.match_px}: must be > 0")
    try:
        m = evaluate_tracks(gt, pred, match_px=args.match_px)
    except ValueError as exc:
        raise MoltError(f"{args.gt} vs {args.pred}: {exc}") from None
    if args.json:
        json.dump(m, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print(format_metrics(m, f"{args.pred} against {args.gt}"))
    return 0
