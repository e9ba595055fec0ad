"""The accuracy gate: a small pass of molt over one short rendered shot per modality (realistic
tier), compared with the checked-in figures of ``tests/baselines/bench.json``.

A figure regresses when it is worse than the baseline by more than the tolerance: IDF1, MOTA
and Jaccard lower by more than ``drop``, MOTP higher by more than ``motp_px``, more ID switches
than the baseline plus ``id_switches``. Better figures pass (then refresh the file with
``molt bench --write-baseline``).
"""
import json
import time
from pathlib import Path
from typing import Any, Dict, List, Optional

from appliance.bench.accuracy import MOLT, SEEDS, ClipSpec, run_accuracy

BASELINE = Path(__file__).resolve().parents[2] / "tests" / "baselines" / "bench.json"
TOLERANCE = {"idf1": 0.01, "mota": 0.01, "jaccard": 0.02, "motp_px": 0.1, "id_switches": 1}
FIGURES = ("idf1", "mota", "motp_px", "jaccard", "id_switches")


def baseline_plan() -> List[ClipSpec]:
    """The clips of the gate: the first (short) bench seed of each modality, realistic tier."""
    return [ClipSpec(m, "realistic", seeds[0]) for m, seeds in SEEDS.items()]


def baseline_pass() -> Dict[str, Dict[str, Any]]:
    """molt's figures on ``baseline_plan()``: {clip name: {figure: value}}."""
    rows = run_accuracy(baseline_plan(), [MOLT])
    out: Dict[str, Dict[str, Any]] = {}
    for r in rows:
        if "error" in r:
            raise RuntimeError(f"{r['clip']}: molt failed: {r['error']}")
        out[r["clip"]] = {k: r[k] for k in FIGURES}
    return out


def load_baseline(path: Path = BASELINE) -> Dict[str, Any]:
    """The baseline file; ValueError naming the file and the missing key."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValueError(f"{path}: baseline not found (write it with `molt bench --write-baseline`)") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not JSON ({exc})") from None
    for key in ("clips", "tolerance"):
        if key not in data:
            raise ValueError(f"{path}: missing key {key!r}")
    return data


def regressions(baseline: Dict[str, Any], current: Dict[str, Dict[str, Any]],
                tolerance: Optional[Dict[str, float]] = None) -> List[str]:
    """One message per figure of ``current`` worse than ``baseline["clips"]`` beyond the tolerance
    (and per baseline clip missing from ``current``)."""
    tol = dict(TOLERANCE)
    tol.update(tolerance if tolerance is not None else baseline.get("tolerance", {}))
    out = []
    for clip, base in baseline["clips"].items():
        now = current.get(clip)
        if now is None:
            out.append(f"{clip}: not measured")
            continue
        for k in FIGURES:
            b, c = base.get(k), now.get(k)
            if b is None:
                continue
            if c is None:
                out.append(f"{clip}: {k} is missing (baseline {b})")
            elif k in ("motp_px", "id_switches"):
                if c > b + tol[k]:
                    out.append(f"{clip}: {k} {c:.4g} > baseline {b:.4g} + {tol[k]:g}")
            elif c < b - tol[k]:
                out.append(f"{clip}: {k} {c:.4f} < baseline {b:.4f} - {tol[k]:g}")
    return out


def write_baseline(path: Path = BASELINE) -> Dict[str, Any]:
    """Run the pass and write it as the new baseline file; returns what was written."""
    data = {"about": "molt's accuracy on the gate's rendered shots (appliance/bench/baseline.py); "
                     "tests/appliance/bench/test_baseline.py fails when molt falls below it beyond the tolerance",
            "written": time.strftime("%Y-%m-%d"), "tolerance": TOLERANCE, "clips": baseline_pass()}
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return data
