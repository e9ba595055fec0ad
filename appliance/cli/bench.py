"""``molt bench [--quick] [--json] [--out FILE] [--sections accuracy,real,speed,system,sessions]``,
``molt bench --fingerprint [--json]`` (the tracks' sha1 on a fixed clip set: ``appliance.bench.fingerprint``).

Accuracy of molt as shipped, the paper-faithful configuration and the peers (OpenCV trackers,
per-frame circle detection with Hungarian association) on rendered shots of every modality and
tier and on the real overhead clips; speed on one thread; the daemon's memory, latency and
frames dropped under HTTP load; whole club-like sessions (rendered, and the independent renderer's
session clips) through the daemon, scored shot by shot (``appliance.bench.session_runner``). Prints a table and writes everything to a JSON file (rewritten
after every clip, so a long run that is stopped keeps what it measured), the table beside it
(``bench.txt``). The slow OpenCV trackers run on a window of ``--slow-peer-frames`` frames of
each rendered clip (the first seed) and on the real clips whole (two or three balls each). With ``--json`` the
last line of stdout is one JSON object of the speed figures (``core_fps``, ``frame_fps``,
``paper_faithful_core_fps``, each keyed by modality).

The OpenCV trackers need opencv-contrib-python-headless 4.10 (``make bench`` builds that venv);
elsewhere they are reported unavailable and the rest runs.
"""
import argparse
import json
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

from appliance.errors import MoltError

log = logging.getLogger(__name__)

SECTIONS = ("accuracy", "real", "speed", "system", "sessions")
SLOW_FRAMES = 30  # the slow OpenCV trackers' window (accuracy.SLOW_PEERS: 15-30 ms per ball and frame)
DEFAULT_OUT = "bench-results/bench.json"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true",
                   help="fewer seeds and frames; the slow OpenCV trackers (CSRT, MIL, Boosting, TLD) only if named in --methods")
    p.add_argument("--json", "-j", action="store_true", help="print only the speed figures, as one JSON object (the table goes to the .txt file beside --out)")
    p.add_argument("--out", "-o", default=DEFAULT_OUT, metavar="FILE", help=f"the JSON results file (default {DEFAULT_OUT})")
    p.add_argument("--sections", default=",".join(SECTIONS), metavar="LIST",
                   help=f"comma-separated subset of {','.join(SECTIONS)} (default: all)")
    p.add_argument("--seeds", type=int, default=None, metavar="N",
                   help="rendered seeds per modality and tier, 1-4 (default 2; 1 with --quick)")
    p.add_argument("--slow-peer-seeds", type=int, default=1, metavar="N",
                   help="seeds on which the slow OpenCV trackers run (default 1: the first)")
    p.add_argument("--slow-peer-frames", type=int, default=SLOW_FRAMES, metavar="N",
                   help=f"the slow OpenCV trackers (CSRT, MIL, Boosting, TLD) run on N frames from just before "
                        f"the strike, and every method is also scored on that window (default {SLOW_FRAMES}; "
                        f"0: whole clips, several minutes per snooker clip each)")
    p.add_argument("--slow-peer-modalities", default="carom,blackball,snooker", metavar="LIST",
                   help="modalities on which the slow OpenCV trackers run (default: all)")
    p.add_argument("--slow-peer-tiers", default="clean,realistic,hard", metavar="LIST",
                   help="tiers on which the slow OpenCV trackers run (default: all)")
    p.add_argument("--methods", default=None, metavar="LIST", help="comma-separated methods (default: all)")
    p.add_argument("--modalities", default=None, metavar="LIST", help="comma-separated modalities (default: all)")
    p.add_argument("--tiers", default=None, metavar="LIST", help="comma-separated tiers (default: clean,realistic,hard,halfrate,looks)")
    p.add_argument("--write-baseline", action="store_true",
                   help="run only the accuracy gates' passes and write tests/baselines/bench.json (and, with the "
                        "independent renders present, tests/baselines/independent.json) from them")
    p.add_argument("--fingerprint", action="store_true",
                   help="measure nothing else: track the fixed clip set (appliance.bench.fingerprint) as molt track "
                        "does and print the sha1 of every ball's xy per clip and one overall (with --json: one JSON "
                        "object); a move that changes no behaviour leaves every line as it was")
    p.add_argument("--merge", nargs="+", default=None, metavar="FILE",
                   help="measure nothing: merge earlier result files (rows add up; otherwise later files win), "
                        "recompute the targets, print the table and write the merged file to --out")
    p.add_argument("--sessions", type=int, default=None, metavar="N",
                   help="rendered club sessions per modality in the sessions section, 1-100 (default 20; 3 with --quick)")
    p.add_argument("--realdata", default=None, metavar="DIR", help="the real footage folder (default $MOLT_REALDATA or ../shared/realdata)")
    p.add_argument("--real-config", default=None, metavar="FILE", help="the real rig's config (default tests/data/realrig-snooker.toml)")
    p.add_argument("--independent", default=None, metavar="DIR",
                   help="the independent renders' folder, tracked in the accuracy section (default $MOLT_INDEPENDENT "
                        "or ../shared/synthdata/independent-renders; 'none' to leave them out)")
    p.add_argument("--independent-kinds", default="shot", metavar="LIST",
                   help="which independent clips: shot, session or both (default shot)")


def _list(text: Optional[str], allowed: tuple, flag: str) -> Optional[List[str]]:
    if text is None:
        return None
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in allowed]
    if bad or not items:
        raise MoltError(f"{flag} {text!r}: {'unknown ' + ', '.join(bad) if bad else 'empty'}; allowed: {', '.join(allowed)}")
    return items


class _Results:
    """The results dict, written atomically to ``path`` whenever it changes."""

    def __init__(self, path: Path, args: Dict[str, Any]) -> None:
        self.path = path
        self.data: Dict[str, Any] = {"bench": "molt-bench/1", "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                                     "args": args, "environment": _environment()}
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise MoltError(f"--out {path}: cannot create folder {path.parent}: {exc.strerror or exc}") from None
        self.save()

    def save(self) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        try:
            tmp.write_text(json.dumps(self.data, indent=1, default=_json_default) + "\n", encoding="utf-8")
            os.replace(tmp, self.path)
        except OSError as exc:
            raise MoltError(f"--out {self.path}: cannot write: {exc.strerror or exc}") from None


def _json_default(o: Any) -> Any:
    import numpy as np
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def _environment() -> Dict[str, Any]:
    import platform

    import cv2
    import numpy as np

    from appliance.bench.peers import available_opencv_trackers
    return {"python": platform.python_version(), "machine": platform.machine(), "cpus": os.cpu_count(),
            "numpy": np.__version__, "opencv": cv2.__version__, "opencv_trackers": available_opencv_trackers(),
            "numba_num_threads": os.environ.get("NUMBA_NUM_THREADS")}


def run(args: argparse.Namespace) -> int:
    # numba reads this when first imported (the CLI imports no kernels before a verb runs): every
    # kernel of the bench process on one thread. Set here, not at import, so other verbs keep theirs.
    if "numba" not in sys.modules:
        os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    if "numpy" not in sys.modules:  # BLAS (numpy.linalg in the metrics and smoothing) too
        for key in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
            os.environ.setdefault(key, "1")
    from appliance.bench import accuracy, report
    if args.merge:
        return _merge(args, report)
    if getattr(args, "fingerprint", False):
        from appliance.bench import fingerprint
        result = fingerprint.run_fingerprint(log=log.info)
        print(json.dumps(result) if args.json else fingerprint.render(result))
        return 0
    if args.write_baseline:
        from appliance.bench.baseline import BASELINE, write_baseline
        data = write_baseline()
        for clip, figs in data["clips"].items():
            print(f"{clip}: " + ", ".join(f"{k} {v:.4g}" if v is not None else f"{k} -" for k, v in figs.items()))
        print(f"baseline: {BASELINE}")
        from appliance.bench import independent
        folder = Path(args.independent) if args.independent else independent.default_folder()
        if all((folder / c / "video.avi").is_file() for c in independent.GATE_CLIPS):
            ind = independent.write_gate_baseline(folder)
            for clip, figs in ind["clips"].items():
                print(f"{clip}: " + ", ".join(f"{k} {v:.4g}" if v is not None else f"{k} -" for k, v in figs.items()))
            print(f"baseline: {independent.GATE_BASELINE}")
        else:
            print(f"independent renders absent ({folder}): {independent.GATE_BASELINE} not written")
        return 0
    sections = _list(args.sections, SECTIONS, "--sections") or list(SECTIONS)
    methods = _list(args.methods, accuracy.METHODS, "--methods")
    modalities = _list(args.modalities, tuple(accuracy.SEEDS), "--modalities") or list(accuracy.SEEDS)
    tiers = _list(args.tiers, accuracy.TIERS, "--tiers") or list(accuracy.TIERS)
    n_seeds = args.seeds if args.seeds is not None else (accuracy.QUICK_SEEDS if args.quick else accuracy.FULL_SEEDS)
    if not (1 <= n_seeds <= 4):
        raise MoltError(f"--seeds {n_seeds}: must be in 1..4")
    n_sessions = getattr(args, "sessions", None)
    if n_sessions is None:
        from appliance.bench.session_runner import FULL_SESSIONS, QUICK_SESSIONS
        n_sessions = QUICK_SESSIONS if args.quick else FULL_SESSIONS
    if not (1 <= n_sessions <= 100):
        raise MoltError(f"--sessions {n_sessions}: must be in 1..100")
    if not (1 <= args.slow_peer_seeds <= 4):
        raise MoltError(f"--slow-peer-seeds {args.slow_peer_seeds}: must be in 1..4")
    if not (args.slow_peer_frames == 0 or 2 <= args.slow_peer_frames <= 10000):
        raise MoltError(f"--slow-peer-frames {args.slow_peer_frames}: must be 0 (whole clips) or in 2..10000")
    if methods is None:
        methods = [m for m in accuracy.METHODS if not (args.quick and m in accuracy.SLOW_PEERS)]
    slow_mods = _list(args.slow_peer_modalities, tuple(accuracy.SEEDS), "--slow-peer-modalities") or []
    slow_tiers = _list(args.slow_peer_tiers, accuracy.TIERS, "--slow-peer-tiers") or []
    res = _Results(Path(args.out), {"quick": args.quick, "sections": sections, "methods": methods, "seeds": n_seeds,
                                    "slow_peer_seeds": args.slow_peer_seeds, "slow_peer_modalities": slow_mods,
                                    "slow_peer_frames": args.slow_peer_frames,
                                    "slow_peer_tiers": slow_tiers, "modalities": modalities, "tiers": tiers,
                                    "sessions": n_sessions})
    say = log.info
    if "accuracy" in sections:
        _accuracy(res, methods, modalities, tiers, n_seeds, args.slow_peer_seeds, slow_mods, slow_tiers,
                  args.slow_peer_frames, say)
        if (methods is None or "molt" in methods) and (args.independent or "").lower() != "none":
            _independent(res, args, modalities, tiers, say)
    if "real" in sections:
        _real(res, methods, args, say)
    if "speed" in sections:
        from appliance.bench.speed import run_speed
        say("speed: one-thread children (a cold JIT compile takes a minute or more)")
        try:
            res.data["speed"] = run_speed(quick=args.quick)
        except (RuntimeError, ValueError, OSError) as exc:
            res.data["speed"] = {"error": str(exc)}
        res.save()
    if "system" in sections:
        from appliance.bench.system import run_system
        try:
            res.data["system"] = run_system(shots=2 if args.quick else 3, load_s=5.0 if args.quick else 10.0, log=say)
        except (RuntimeError, ValueError, OSError) as exc:
            res.data["system"] = {"error": str(exc)}
        res.save()
    if "sessions" in sections:
        _sessions(res, modalities, n_sessions, say)
    res.data["targets"] = report.targets(res.data.get("accuracy", {}).get("rows", []),
                                         res.data.get("real", {}).get("rows", []),
                                         res.data.get("speed") if "error" not in res.data.get("speed", {}) else None,
                                         res.data.get("system") if "error" not in res.data.get("system", {}) else None,
                                         res.data.get("accuracy", {}).get("window_rows", []),
                                         sessions=res.data.get("sessions"),
                                         independent=res.data.get("accuracy", {}).get("independent"))
    res.data["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    res.save()
    _print_table(report.render(res.data), res.path, quiet=args.json)
    if args.json:
        speed = res.data.get("speed")
        if speed is None:
            line: Dict[str, Any] = {"speed": "not run (add speed to --sections)"}
        else:
            line = {k: v for k, v in speed.items() if k not in ("clip",)}
        print(json.dumps(line, default=_json_default))
    return 0


def _merge(args: argparse.Namespace, report) -> int:
    merged: Dict[str, Any] = {"bench": "molt-bench/1", "merged_from": []}
    for name in args.merge:
        try:
            data = json.loads(Path(name).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise MoltError(f"--merge {name}: cannot read a results file: {exc}") from None
        if data.get("bench") != "molt-bench/1":
            raise MoltError(f"--merge {name}: not a molt bench results file (no 'bench': 'molt-bench/1')")
        merged["merged_from"].append({"file": name, "args": data.get("args"), "started": data.get("started")})
        merged["environment"] = data.get("environment")
        for key in SECTIONS:
            if key not in data:
                continue
            rows_old = (merged.get(key) or {}).get("rows")
            windows_old = list((merged.get(key) or {}).get("window_rows", []))
            rows_new = data[key].get("rows") if isinstance(data[key], dict) else None
            if rows_old is not None and rows_new is not None and key != "sessions":
                # row sections add up: one row per (clip, method), the later file's wins
                keep = {(r["clip"], r["method"]): r for r in rows_old + rows_new}
                merged[key] = dict(data[key], rows=list(keep.values()))
            else:
                merged[key] = data[key]
            if key == "accuracy" and isinstance(merged[key], dict):
                # the slow peers' window rows add up the same way
                keep = {(r["clip"], r["method"]): r for r in windows_old + list(data[key].get("window_rows", []))}
                merged[key] = dict(merged[key], window_rows=list(keep.values()))
    if "accuracy" in merged:
        merged["accuracy"]["summary"] = report.summarise(merged["accuracy"]["rows"])
        merged["accuracy"]["window_summary"] = report.summarise(merged["accuracy"].get("window_rows", []))
    speed, system = merged.get("speed"), merged.get("system")
    merged["targets"] = report.targets(merged.get("accuracy", {}).get("rows", []), merged.get("real", {}).get("rows", []),
                                       speed if speed and "error" not in speed else None,
                                       system if system and "error" not in system else None,
                                       merged.get("accuracy", {}).get("window_rows", []),
                                       sessions=merged.get("sessions"),
                                       independent=merged.get("accuracy", {}).get("independent"))
    res = _Results(Path(args.out), {"merge": args.merge})
    res.data = merged
    res.save()
    _print_table(report.render(merged), res.path)
    return 0


def _print_table(text: str, path: Path, quiet: bool = False) -> None:
    """Print the table and keep it beside the JSON file (``bench.json`` -> ``bench.txt``);
    ``quiet`` (--json: stdout is JSON only) keeps it in the file and says where on stderr."""
    table = path.with_suffix(".txt")
    try:
        table.write_text(text + "\n", encoding="utf-8")
    except OSError as exc:
        raise MoltError(f"--out {path}: cannot write the table {table}: {exc.strerror or exc}") from None
    if quiet:
        log.info("results: %s (table: %s)", path, table)
        return
    print(text)
    print(f"results: {path} (table: {table})")


def _accuracy(res: _Results, methods: List[str], modalities: List[str], tiers: List[str], n_seeds: int,
              slow_seeds: int, slow_modalities: List[str], slow_tiers: List[str], slow_frames: int, say) -> None:
    from appliance.bench import accuracy, report
    rows: List[Dict[str, Any]] = []
    windows: List[Dict[str, Any]] = []
    res.data["accuracy"] = {"rows": rows, "summary": [], "window_rows": windows, "window_summary": [],
                            "slow_peer_frames": slow_frames}
    from appliance.progress import Progress
    plan = list(accuracy.clip_plan(n_seeds, modalities, tiers))
    bar = Progress("bench accuracy", len(plan), "clips")
    for done, spec in enumerate(plan):
        bar(done)
        rank = accuracy.SEEDS[spec.modality].index(spec.seed)
        slow_ok = rank < slow_seeds and spec.modality in slow_modalities and spec.tier in slow_tiers
        these = [m for m in methods if slow_ok or m not in accuracy.SLOW_PEERS]
        window = slow_frames if slow_frames > 0 and slow_ok else None
        only = accuracy.SLOW_PEERS if window is not None else ()
        for r in accuracy.run_accuracy([spec], these, log=say, window_frames=window, window_only=only):
            (windows if "window" in r else rows).append(r)
        res.data["accuracy"]["summary"] = report.summarise(rows)
        res.data["accuracy"]["window_summary"] = report.summarise(windows)
        res.save()
    bar(len(plan))
    bar.close()


def _independent(res: _Results, args: argparse.Namespace, modalities: List[str], tiers: List[str], say) -> None:
    """The independent renders (appliance.bench.independent) into ``accuracy.independent``."""
    from appliance.bench import independent
    kinds = _list(args.independent_kinds, independent.KINDS, "--independent-kinds") or ["shot"]
    its = [t for t in tiers if t in independent.TIERS]
    if args.quick:
        its = its[:1]
    folder = Path(args.independent) if args.independent else independent.default_folder()
    if not its:
        res.data["accuracy"]["independent"] = {"skipped": f"no tier of {', '.join(independent.TIERS)} in --tiers"}
    else:
        res.data["accuracy"]["independent"] = independent.run_independent(folder, kinds, its, modalities, log=say)
    res.save()


def _real(res: _Results, methods: List[str], args: argparse.Namespace, say) -> None:
    from appliance.bench import real
    folder = Path(args.realdata) if args.realdata else real.default_realdata()
    if not (folder / real.CLIPS_DIR).is_dir():
        res.data["real"] = {"skipped": f"{folder / real.CLIPS_DIR} is absent"}
        res.save()
        return
    config = Path(args.real_config) if args.real_config else real.DEFAULT_CONFIG
    if not config.is_file():
        raise MoltError(f"--real-config {config}: file not found")
    try:
        rows = real.run_real(folder, methods, config, log=say)
    except (ValueError, FileNotFoundError) as exc:
        raise MoltError(str(exc)) from None
    res.data["real"] = {"rows": rows, "folder": str(folder), "config": str(config)}
    res.save()


def _sessions(res: _Results, modalities: List[str], count: int, say) -> None:
    """Club sessions per modality and the independent session clips through the daemon."""
    from appliance.bench import session_runner

    def saved(partial: Dict[str, Any]) -> None:
        res.data["sessions"] = partial
        res.save()
    try:
        res.data["sessions"] = session_runner.run_sessions(modalities, count, on_row=saved, log=say)
    except (RuntimeError, ValueError, OSError) as exc:
        res.data["sessions"] = {"error": str(exc)}
    res.save()
