"""``molt warmup``: compile (or load from the cache) every Numba kernel the daemon uses, so the box
never compiles in a shot (``appliance.daemon.warmup``). ``make install`` and ``deploy/install.sh`` run it
with the cache the daemon uses (``NUMBA_CACHE_DIR``; without it Numba caches beside the sources).

Prints one line of figures (and, with ``--list``, every kernel with its signatures and this
run's compilations); exits 1 if a step failed (the daemon would then compile in its first shot).
"""
import argparse
from typing import Any

from appliance.errors import MoltError


class WarmupFailed(MoltError):
    """A warm-up step failed: exit 1 (not 2, which says the configuration is wrong)."""

    exit_code = 1


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("-c", "--config", metavar="FILE", help="config file whose game, lens and tracker are warmed "
                                                    "(default $MOLT_CONFIG or /etc/molt/molt.toml, else the defaults)")
    p.add_argument("-m", "--modality", metavar="M", help="game: blackball, carom or snooker (overrides the config)")
    p.add_argument("--simulator", action="store_true",
                   help="also the simulated table's kernels (the synth: source of `make run`)")
    p.add_argument("--list", action="store_true", help="print every kernel: signatures, cache hits, compilations")


def cache_location() -> str:
    """Where Numba keeps its cache in this process (NUMBA_CACHE_DIR, else beside the sources)."""
    from numba.core.config import CACHE_DIR
    return CACHE_DIR or "beside the sources (__pycache__)"


def run(args: Any) -> int:
    from appliance.cli.run import apply_overrides
    from appliance.config import load_config
    from appliance.daemon.warmup import kernel_stats, warm_kernels
    cfg = load_config(args.config)
    if args.modality:
        ns = argparse.Namespace(source=None, modality=args.modality, state_dir=None, listen=None, panel=None)
        cfg = apply_overrides(cfg, ns, args.config or "config")
    report = warm_kernels(cfg, simulator=bool(args.simulator))
    if args.list:
        for st in kernel_stats().values():
            print(f"{st.name:60s} signatures {st.signatures:2d}  loaded {st.cache_hits:2d}  compiled {st.cache_misses:2d}")
    print(f"molt warmup: {report.summary()}; cache: {cache_location()}")
    if report.failures:
        raise WarmupFailed("warm-up incomplete (these kernels compile in the first shot instead): "
                           + "; ".join(report.failures))
    return 0
