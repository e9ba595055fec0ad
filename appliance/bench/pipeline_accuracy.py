"""The pipeline's accuracy per tier: rendered shots of every modality through the whole pipeline
(baize, detection and MOLT from the raw clip frames, nothing given but the modality), scored
against the simulator's exact truth with the paper's metrics.

    python -m appliance.bench.pipeline_accuracy --tier realistic --seeds 3 [--json FILE] [--paper-faithful] [--look random]

prints one row per modality (the mean over its seeds) and the targets, and with ``--json`` the
per-clip figures. The gates tests/appliance/bench/test_pipeline_accuracy.py and test_accuracy_looks.py hold
checked-in baselines of these figures (tests/baselines/accuracy.json, accuracy_looks.json).
"""
import argparse
import json
import sys
import time
from typing import Any, Callable, Dict, List, Optional, Sequence

from molt_core.table import MODALITIES, modality_preset

TIERS = ("clean", "realistic", "hard", "halfrate", "looks")  # looks: realistic over a randomised look per seed
METRICS = ("idf1", "mota", "motp_px", "jaccard")
# Issue 2's targets on realistic renders: (comparison, value).
TARGETS: Dict[str, Any] = {"idf1": (">=", 0.98), "mota": (">=", 0.97), "motp_px": ("<=", 1.0), "jaccard": (">=", 0.80)}


def run_clip(modality_name: str, seed: int, tier: str = "realistic", paper_faithful: bool = False,
             look: Optional[str] = None) -> Dict[str, Any]:
    """Simulate one shot, track it from its raw frames, score it. Returns the metrics of
    ``evaluate_tracks`` (without the per-ball detail) plus ``modality``, ``seed``, ``tier``,
    ``n_frames``, ``balls_detected``, ``balls`` and ``track_s`` (wall time of the pipeline);
    under a drawn look (``look``, molt_core.sim.looks, or the tier's, e.g. ``looks``) also
    ``look``: its cloth, lamp count and whether the cue ball is the small one. The tracker is
    given the nominal game (the preset), whatever the look's ball set."""
    from molt_core.metrics import evaluate_tracks
    from molt_core.pipeline import PipelineOptions, track_frames
    from molt_core.sim import simulate_shot
    m = modality_preset(modality_name)
    clip = simulate_shot(m, seed, tier=tier, look=look)
    t0 = time.perf_counter()
    row: Dict[str, Any] = {"modality": modality_name, "seed": int(seed), "tier": tier, "n_frames": len(clip.frames),
                           "balls": len(clip.truth.balls)}
    drawn = clip.truth.extra["sim"].get("look")
    if drawn is not None:
        row["look"] = look_label(drawn)
    try:
        shot = track_frames(clip.frames, m, clip.fps, PipelineOptions(paper_faithful=paper_faithful, insights=False))
    except ValueError as exc:  # no baize, too few balls: the clip scores nothing
        row.update({"error": str(exc), "idf1": 0.0, "mota": 0.0, "motp_px": None, "jaccard": 0.0, "id_switches": 0,
                    "track_s": time.perf_counter() - t0})
        return row
    row["track_s"] = round(time.perf_counter() - t0, 3)
    metrics = evaluate_tracks(clip.truth, shot)
    row["balls_detected"] = len(shot.balls)
    for k in ("idf1", "mota", "motp_px", "jaccard", "id_switches", "fp", "fn", "targets", "n_moving"):
        row[k] = metrics[k]
    row["lost_balls"] = sorted(g for g, b in metrics["per_ball"].items() if b["pred_id"] is None)
    return row


def look_label(look: Dict[str, Any]) -> Dict[str, Any]:
    """The few facts of a drawn look (truth ``sim.look``) that explain a clip's figures."""
    scale = look["radius_scale"]
    return {"name": look["name"], "cloth": look["cloth"], "baize_rgb": look["baize_rgb"], "lamps": len(look["lamps_mm"]),
            "jpeg_quality": look["tier"]["jpeg_quality"], "exposure_s": look["tier"]["exposure_s"],
            "diameter_scale": scale[0] if len(set(scale)) == 1 else [min(scale), max(scale)]}


def _mean(rows: List[Dict[str, Any]], key: str) -> Optional[float]:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(sum(vals) / len(vals)) if vals else None


def summarise(rows: List[Dict[str, Any]]) -> Dict[str, Dict[str, Any]]:
    """Per modality (and ``all``): the mean of each metric over the clips, the ID switches summed."""
    out: Dict[str, Dict[str, Any]] = {}
    groups = sorted({r["modality"] for r in rows}, key=lambda n: MODALITIES.index(n) if n in MODALITIES else 99)
    for name in list(groups) + ["all"]:
        sel = [r for r in rows if name == "all" or r["modality"] == name]
        s: Dict[str, Any] = {k: _mean(sel, k) for k in METRICS}
        s["id_switches"] = int(sum(r.get("id_switches", 0) for r in sel))
        s["clips"] = len(sel)
        s["errors"] = sum(1 for r in sel if "error" in r)
        s["frames"] = int(sum(r["n_frames"] for r in sel))
        s["track_s"] = float(sum(r.get("track_s", 0.0) for r in sel))
        out[name] = s
    return out


def meets_targets(summary: Dict[str, Any]) -> Dict[str, bool]:
    """For one summary row: metric -> whether it meets issue 2's target."""
    ok = {}
    for k, (op, v) in TARGETS.items():
        x = summary.get(k)
        ok[k] = x is not None and (x >= v if op == ">=" else x <= v)
    return ok


def run_tier(modalities: Sequence[str] = MODALITIES, seeds: Sequence[int] = (0, 1, 2), tier: str = "realistic",
                 paper_faithful: bool = False, progress: Optional[Callable[[Dict[str, Any]], None]] = None,
                 look: Optional[str] = None) -> Dict[str, Any]:
    """Every (modality, seed) clip through ``run_clip``; returns ``{"tier", "seeds", "paper_faithful",
    "clips": [rows], "summary": {modality | "all": means}, "targets", "meets_targets"}`` (and
    ``"look"`` when one is asked for: a name of molt_core.sim.looks.LOOKS)."""
    from molt_core.sim.looks import check_look
    if tier not in TIERS:
        raise ValueError(f"tier {tier!r} is unknown; allowed: {', '.join(TIERS)}")
    if look is not None:
        check_look(look)
    for name in modalities:
        if name not in MODALITIES:
            raise ValueError(f"modality {name!r} is unknown; allowed: {', '.join(MODALITIES)}")
    rows = []
    for name in modalities:
        for seed in seeds:
            row = run_clip(name, int(seed), tier, paper_faithful, look)
            rows.append(row)
            if progress is not None:
                progress(row)
    summary = summarise(rows)
    out = {"tier": tier, "seeds": [int(s) for s in seeds], "paper_faithful": bool(paper_faithful), "clips": rows,
           "summary": summary, "targets": {k: list(v) for k, v in TARGETS.items()},
           "meets_targets": {name: meets_targets(s) for name, s in summary.items()}}
    if look is not None:
        out["look"] = look
    return out


def _f(x: Optional[float], fmt: str) -> str:
    return "-" if x is None else fmt.format(x)


def format_table(result: Dict[str, Any]) -> str:
    """The summary as a plain-text table, the targets underneath, misses marked with ``*``."""
    head = f"{'modality':<10} {'clips':>5} {'IDF1':>7} {'MOTA':>7} {'MOTP px':>8} {'Jaccard':>8} {'IDSW':>5} {'frames':>7} {'track s':>8}"
    mode = "paper-faithful MOLT" if result["paper_faithful"] else "molt as shipped"
    look = f", look {result['look']}" if result.get("look") else ""
    lines = [f"accuracy: tier {result['tier']}{look}, seeds {result['seeds']}, {mode}", head]
    for name, s in result["summary"].items():
        ok = result["meets_targets"][name]
        mark = {k: "" if ok[k] else "*" for k in ok}
        lines.append(f"{name:<10} {s['clips']:>5} {_f(s['idf1'], '{:.4f}') + mark['idf1']:>7} "
                     f"{_f(s['mota'], '{:.4f}') + mark['mota']:>7} {_f(s['motp_px'], '{:.3f}') + mark['motp_px']:>8} "
                     f"{_f(s['jaccard'], '{:.4f}') + mark['jaccard']:>8} {s['id_switches']:>5} {s['frames']:>7} "
                     f"{s['track_s']:>8.1f}")
    t = TARGETS
    lines.append(f"{'target':<10} {'':>5} {t['idf1'][0] + str(t['idf1'][1]):>7} {t['mota'][0] + str(t['mota'][1]):>7} "
                 f"{t['motp_px'][0] + str(t['motp_px'][1]):>8} {t['jaccard'][0] + str(t['jaccard'][1]):>8}")
    looked = [r for r in result["clips"] if "look" in r]
    if looked:
        lines.append("per clip (look: cloth, lamps, ball diameter factor):")
        for r in looked:
            lk = r["look"]
            lost = f" lost {', '.join(r['lost_balls'])}" if r.get("lost_balls") else ""
            lines.append(f"  {r['modality']:<10} seed {r['seed']:<3} {lk['cloth']:<7} {lk['lamps']} lamps d x{lk['diameter_scale']}: "
                         f"IDF1 {r['idf1']:.4f} MOTA {r['mota']:.4f} MOTP {_f(r['motp_px'], '{:.3f}')} "
                         f"Jaccard {_f(r['jaccard'], '{:.4f}')}{lost}")
    errors = [r for r in result["clips"] if "error" in r]
    for r in errors:
        lines.append(f"  {r['modality']} seed {r['seed']}: {r['error']}")
    return "\n".join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m appliance.bench.pipeline_accuracy", description=__doc__.split("\n\n")[0])
    p.add_argument("--tier", default="realistic", choices=TIERS)
    p.add_argument("--seeds", type=int, default=3, help="seeds per modality (default 3: seeds 0, 1, 2)")
    p.add_argument("--first-seed", type=int, default=0)
    p.add_argument("--modalities", default=",".join(MODALITIES), help="comma-separated (default: all three)")
    p.add_argument("--paper-faithful", action="store_true", help="score the paper-faithful MOLT instead")
    p.add_argument("--look", default=None, help="tier (the tier's own), random, or a cloth: green, olive, blue, red, grey, "
                                                "purple (molt_core.sim.looks; default: the tier's, random for --tier looks)")
    p.add_argument("--json", default=None, metavar="FILE", help="also write the full result as JSON ('-': stdout)")
    args = p.parse_args(argv)
    if not (1 <= args.seeds <= 100) or args.first_seed < 0:
        p.error("--seeds must be in [1, 100] and --first-seed >= 0")
    names = [n.strip() for n in args.modalities.split(",") if n.strip()]
    seeds = list(range(args.first_seed, args.first_seed + args.seeds))

    def show(row: Dict[str, Any]) -> None:
        err = f" error: {row['error']}" if "error" in row else ""
        lk = f" [{row['look']['cloth']} cloth, {row['look']['lamps']} lamps]" if "look" in row else ""
        print(f"  {row['modality']} seed {row['seed']}{lk}: IDF1 {row['idf1']:.4f} MOTA {row['mota']:.4f} "
              f"MOTP {_f(row['motp_px'], '{:.3f}')} px Jaccard {_f(row['jaccard'], '{:.4f}')} "
              f"({row['n_frames']} frames, {row.get('track_s', 0.0):.1f} s){err}", file=sys.stderr, flush=True)

    try:
        result = run_tier(names, seeds, args.tier, args.paper_faithful, progress=show, look=args.look)
    except ValueError as exc:
        print(f"accuracy: error: {exc}", file=sys.stderr)
        return 2
    print(format_table(result))
    if args.json == "-":
        print(json.dumps(result, indent=1))
    elif args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(result, fh, indent=1)
            fh.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
