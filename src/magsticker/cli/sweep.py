"""``magsticker sweep SPEC.toml --out DIR``: many designs, each over a population of rigs."""

from __future__ import annotations

import argparse
from dataclasses import replace
from typing import TYPE_CHECKING

from .console import COUNT, SEED, check_output_dir, progress

if TYPE_CHECKING:
    from ..sweeps.metrics import DesignMetrics
    from ..sweeps.spec import SweepSpec


def add_run_options(p: argparse.ArgumentParser) -> None:
    """--rigs, --rig-seed, --jobs, --ray: shared by ``sweep`` and ``design``."""
    p.add_argument("--rigs", type=COUNT, default=None, metavar="N",
                   help="rigs per design (every truth imperfection of the scene, from rig seeds S..S+N-1)")
    p.add_argument("--rig-seed", type=SEED, default=None, metavar="S",
                   help="first rig seed (default 1000: seeds from 1000 on are for reporting, below for tuning)")
    p.add_argument("--jobs", type=COUNT, default=None, metavar="N",
                   help="worker processes (default: all cores; the results are the same for any N)")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run on Ray: 'auto' starts a local one, else a running cluster's address "
                        "(pip install 'magsticker[cluster]'); the same results as the local pool")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="localize many sticker, sensor and plan designs, each over a population "
                                     "of rigs; rows, a summary and Pareto plots")
    p.add_argument("spec", help="a sweep spec (TOML): a base scene, a method, rigs and trials, and the axes "
                                "to vary in [grid] and/or [random]")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", metavar="DIR", help="write results.parquet (one row per trial), run.json, "
                                                    "summary.md and the Pareto plots here")
    where.add_argument("--resume", metavar="DIR", help="finish the sweep in DIR: trials already there are not "
                                                       "run again")
    p.add_argument("--trials", type=COUNT, default=None, help="trials per rig (default: the spec's)")
    add_run_options(p)
    p.set_defaults(func=cmd_sweep)


def with_overrides(spec: SweepSpec, args: argparse.Namespace) -> SweepSpec:
    """The spec with --rigs, --rig-seed and --trials given on the command line."""
    changes = {k: getattr(args, k) for k in ("rigs", "rig_seed", "trials")
               if getattr(args, k, None) is not None}
    return replace(spec, **changes)


def cmd_sweep(args: argparse.Namespace) -> int:
    from ..sweeps.run import build_all
    from ..sweeps.spec import load_sweep
    from ..sweeps.sweep import sweep

    folder = check_output_dir(args.out or args.resume, "--out" if args.out else "--resume")
    assert folder is not None
    spec = with_overrides(load_sweep(args.spec), args)
    built = build_all(spec)  # every design checked before any work
    units = len(built) * spec.rigs * spec.trials
    prog, cb = progress(f"{len(built)} designs x {spec.rigs} rigs x {spec.trials} trials")
    with prog:
        result = sweep(spec, folder, resume=bool(args.resume), jobs=args.jobs, ray=args.ray, progress=cb,
                       built=built)
    print_best(result.metrics)
    print(f"{units} units; rows: {result.results}")
    print(f"summary: {result.summary}")
    for p in result.plots:
        print(f"plot: {p}")
    return 0


def print_best(metrics: list[DesignMetrics], n: int = 10) -> None:
    """The ``n`` designs with the best 90th-percentile rig, as a table."""
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"best {min(n, len(metrics))} of {len(metrics)} designs (90th-percentile rig, mm)")
    for col in ("design", "values", "p90 u", "p90 v", "p90 n", "p90 overall", "success", "arm s", "force N"):
        t.add_column(col, justify="left" if col == "values" else "right")
    for m in sorted(metrics, key=lambda m: m.p90())[:n]:
        cells = [m.error.at("p90", a) for a in ("u", "v", "n", "overall")]
        force = m.limits.force_range
        t.add_row(str(m.design), m.label, *("-" if v is None else f"{v:.3f}" for v in cells), f"{m.success:.0%}",
                  f"{m.arm_time:.1f}", "-" if force is None else f"{force:.1f}")
    console = Console()
    Console(width=max(console.width, 140) if not console.is_terminal else None).print(t)
