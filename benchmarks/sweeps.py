"""Sweep targets: a 200-design disc sweep with its Pareto plots, and the design tool's
recommendation for a 20 mm face and 0 to 20 N checked by localizing on 20 fresh rigs.

The recommendation is predicted on rigs 1000-1029 (``--rigs``) and checked on rigs 2000-2019 (never
seen by the sweep), the same method and trials per rig; the check passes where each
axis's median and 90th-percentile rig are within 20 % of the prediction.

Run: ``python -m benchmarks.sweeps --out DIR [--jobs N] [--skip-grid]``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from magsticker.sim.population import MethodSpec, run_population
from magsticker.spec.scene import load_scene
from magsticker.sweeps.design import DesignNeeds, candidate_spec, feasible, recommend, write_recommendation
from magsticker.sweeps.limits import describe_limits
from magsticker.sweeps.spec import load_sweep
from magsticker.sweeps.sweep import sweep
from magsticker.units import MM

SPEC = Path(__file__).resolve().parents[1] / "docs" / "sweeps" / "disc-size.toml"
AXES = ("u", "v", "n", "overall")


def grid_sweep(out: Path, jobs: int | None) -> None:
    spec = load_sweep(SPEC)
    t0 = time.perf_counter()
    result = sweep(spec, out / "disc-size", jobs=jobs)
    wall = time.perf_counter() - t0
    units = len(result.rows)
    cpu = sum(r["wall_s"] for r in result.rows)
    print(f"disc-size: {len(result.metrics)} designs, {units} units in {wall:.0f} s wall "
          f"({cpu / units * 1e3:.0f} ms of trial per unit); summary {result.summary}")
    best = min(result.metrics, key=lambda m: m.p90())
    print(f"  best p90 rig: design {best.design} ({best.label}) {best.p90():.3f} mm overall")


def design_check(out: Path, jobs: int | None, trials: int, rigs: int) -> None:
    needs = DesignNeeds(max_radius=10 * MM, max_thickness=4 * MM, force_range=20.0, standoff=10 * MM,
                        time_budget=10.0)
    spec = candidate_spec("paper-disc", needs, rigs=rigs, rig_seed=1000, trials=trials)
    built = feasible(spec, needs)
    result = sweep(spec, out / "design", jobs=jobs, built=built)
    rec = recommend(result.metrics, built, needs)
    path = write_recommendation(rec, out / "design" / "design.toml", "paper-disc-design")
    m = rec.metrics
    print(f"design: {len(built)} of {len(spec.grid[0][1]) * len(spec.grid[1][1])} candidates reach 20 N; "
          f"recommended {m.label} (met: {rec.met}); {describe_limits(m.limits)}")
    for first, label in ((2000, "20 fresh rigs"), (3000, "20 other fresh rigs (control)")):
        check = run_population(load_scene(path), MethodSpec("model"), rig_seeds=list(range(first, first + 20)),
                               trials=trials, jobs=jobs)
        pop = check["population"]
        for which, key in (("median", "median_rig"), ("p90", "p90_rig")):
            cells = []
            for a in AXES:
                pred, got = m.error.at(which, a), pop[key][a]
                rel = (got - pred) / pred if pred else float("nan")
                cells.append(f"{a} {pred:.3f} -> {got:.3f} ({rel:+.0%}{'' if abs(rel) <= 0.2 else ' NOT MET'})")
            print(f"  {which} rig, predicted -> {label} ({first}-{first + 19}): " + ", ".join(cells))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--jobs", type=int, default=None)
    p.add_argument("--trials", type=int, default=10, help="trials per rig of the design check")
    p.add_argument("--rigs", type=int, default=30, help="rigs per candidate of the design sweep")
    p.add_argument("--skip-grid", action="store_true", help="only the design check")
    args = p.parse_args(argv)
    if not args.skip_grid:
        grid_sweep(args.out, args.jobs)
    design_check(args.out, args.jobs, args.trials, args.rigs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
