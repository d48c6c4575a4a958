"""Localization over a population of rigs, with the coverage of the reported uncertainty.

    python -m benchmarks.population --scenes paper-disc ring-lock rect-drawer --rigs 100 \\
        --trials 10 --method model --profile typical [--neighbour] --out DIR

For each scene: the per-axis mean error of the median, 90th-percentile and worst rig;
the success rate (ok and under 2 mm); and the coverage of the nominal 95 % interval the
method reports (the share of ok trials whose error on an axis is within 1.96 of its
reported sd). ``--profile`` names the truth sources beyond the scene's own (default
typical); ``--neighbour`` puts a second sticker 30 to 60 mm from the target on every rig
(``--neighbour-distance MM``: always that far). The ok trials on the second sticker (an
error over 20 mm) are counted apart.
Writes ``population.md`` and one JSON per scene into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from magsticker.executor import default_jobs
from magsticker.sim.population import REPORT_RIG_SEED, MethodSpec, profiled, run_population
from magsticker.spec.scene import load_scene
from magsticker.units import MM

from .runs import add_force_arg, occupied, refuse

Z95 = 1.959964


def coverage(result: dict) -> dict[str, float | None]:
    """Per axis, the share of ok trials whose |error| <= 1.96 reported sd (None without sds)."""
    out: dict[str, float | None] = {}
    for i, a in enumerate(("u", "v", "n")):
        if a not in result["axes"]:
            continue
        pairs = [(d["error_mm"][a], d["sd_mm"][i]) for d in result["trials_detail"]
                 if d["status"] == "ok" and "sd_mm" in d and a in d["error_mm"]]
        out[a] = float(np.mean([e <= Z95 * s for e, s in pairs])) if pairs else None
    return out


def over(result: dict, limit_mm: float) -> int:
    """How many ok trials missed by more than ``limit_mm``."""
    return sum(1 for d in result["trials_detail"] if d["status"] == "ok" and d["error_mm"]["overall"] > limit_mm)


def ambiguous(result: dict) -> int:
    """How many trials were refused because a second sticker lay near the start."""
    return sum(1 for d in result["trials_detail"] if d["reason"].startswith("ambiguous"))


def report_rows(scene: str, r: dict) -> list[str]:
    pop, cov = r["population"], coverage(r)
    rows = []
    for a in [x for x in ("u", "v", "n") if x in r["axes"]]:
        c = cov.get(a)
        rows.append(f"| {scene} | {a} | {pop['median_rig'][a]:.3f} | {pop['p90_rig'][a]:.3f} | "
                    f"{pop['worst_rig'][a]:.3f} | {'-' if c is None else f'{100 * c:.1f} %'} |")
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.population", description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="+", default=["paper-disc", "ring-lock", "rect-drawer"])
    p.add_argument("--method", default="model")
    p.add_argument("--rigs", type=int, default=100)
    p.add_argument("--rig-seed", type=int, default=REPORT_RIG_SEED)
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--seed", type=int, default=1, help="trial seed (the starts)")
    p.add_argument("--profile", choices=("none", "typical", "hostile"), default="typical")
    p.add_argument("--neighbour", action="store_true", help="a second sticker beside the target on every rig")
    p.add_argument("--neighbour-distance", type=float, default=None, metavar="MM",
                   help="the second sticker's distance from the target, mm (default: 30 to 60)")
    p.add_argument("--jobs", type=int, default=default_jobs())
    p.add_argument("--out", type=Path, required=True)
    add_force_arg(p)
    args = p.parse_args(argv)
    if bad := occupied(p.prog, args.out, [f"{n}.json" for n in args.scenes] + ["population.md"], args.force):
        return refuse(bad)
    args.out.mkdir(parents=True, exist_ok=True)
    rigs = list(range(args.rig_seed, args.rig_seed + args.rigs))
    if args.neighbour_distance is not None and not (args.neighbour and args.neighbour_distance > 0):
        p.error("--neighbour-distance needs --neighbour and a positive distance")
    extra = " --neighbour" if args.neighbour else ""
    if args.neighbour_distance is not None:
        extra += f" --neighbour-distance {args.neighbour_distance:g}"
    lines = [f"# {args.method} over {args.rigs} rigs (seeds {rigs[0]}-{rigs[-1]}), {args.trials} random starts each, "
             f"truth profile {args.profile}{extra}",
             "", f"Command: `python -m benchmarks.population --scenes {' '.join(args.scenes)} --method {args.method} "
             f"--rigs {args.rigs} --rig-seed {args.rig_seed} --trials {args.trials} --seed {args.seed} "
             f"--profile {args.profile}{extra}`; "
             f"{platform.machine()}, {args.jobs} workers, {time.strftime('%Y-%m-%d')}.", "",
             "| scene | axis | median rig mm | p90 rig mm | worst rig mm | 95 % coverage |",
             "|---|---|---|---|---|---|"]
    summary = []
    for name in args.scenes:
        t0 = time.time()
        scene = profiled(load_scene(name), args.profile, population=True)
        if args.neighbour:
            d = scene.profile.neighbour_distance if args.neighbour_distance is None else \
                (args.neighbour_distance * MM,) * 2
            scene = replace(scene, profile=replace(scene.profile, name="custom", neighbour=1.0, neighbour_distance=d))
        r = run_population(scene, MethodSpec(args.method), rig_seeds=rigs, trials=args.trials,
                           seed=args.seed, mode="random", jobs=args.jobs)
        wall = time.time() - t0
        (args.out / f"{name}.json").write_text(json.dumps(r, indent=1, default=float))
        lines += report_rows(name, r)
        summary.append(f"- {name}: success {100 * r['success_rate']:.2f} % of {r['trials']} trials, "
                       f"statuses {r['status_counts']}, ok and over 2 mm {over(r, 2.0)}, "
                       f"ok on another sticker (over 20 mm) {over(r, 20.0)}, refused as ambiguous "
                       f"{ambiguous(r)}, {wall:.0f} s")
        print("\n".join(lines[-len(r['axes']):]), flush=True)
    text = "\n".join(lines + [""] + summary) + "\n"
    (args.out / "population.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
