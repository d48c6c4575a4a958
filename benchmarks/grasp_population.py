"""Grasp population: Figure 3's grasps over many rigs, scored against the truth.

``python -m benchmarks.grasp_population --rigs N [--rig-seed S] [--trials T] [--jobs J] --out DIR``

Per rig (seeds S to S + N - 1; report on S >= 1000, tune below) and per object, ``T`` trials
with the object off the grasp centre uniform in +- 1.75 mm: the magnetic grasp (Figure 3's
default closing) and the 20 N baseline in the same world, one unit each on the shared
executor (``magsticker.repro.fig3_population``). Scored on the truth: magnetic stop reached
and held (no fallback), crushed, the true grip at the lift (median / p90 / worst rig), first
contact declared against the true first touch, the magnetic-minus-baseline width on the
median rig, and the hand's closing time. Writes ``DIR/grasp_population.json`` at the end, and
each grasp's row to ``DIR/grasp_population.rows.jsonl`` as it lands (a run cut short keeps
them). The wall time and the CPU time of all processes are recorded.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import sys
import time
from pathlib import Path

from magsticker.repro import fig3
from magsticker.repro.fig3_population import GraspRow, markdown, population, run_rigs
from magsticker.sim.grasp_world import OBJECTS, PLACEMENT_HALF_WIDTH

from .runs import add_force_arg, occupied, refuse

GRIP_TARGET = 5.0  #: N, true grip on the key and the glass bottle on the 90th-percentile rig
HELD_TARGET = 0.98  #: magnetic stop reached and held, over all grasps


def _cpu_seconds() -> float:
    """User and system CPU time of this process and its finished workers, s."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", type=int, default=10)
    ap.add_argument("--rig-seed", type=int, default=1000)
    ap.add_argument("--trials", type=int, default=1)
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=list(OBJECTS))
    ap.add_argument("--grip-n", type=float, default=fig3.GRIP_FORCE,
                    help="the newton stop's grip, N (default %(default)g; 0: the fixed Bz rise)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="run on Ray ('auto': a local one)")
    ap.add_argument("--out", required=True, metavar="DIR")
    add_force_arg(ap)
    ap.add_argument("--rows", metavar="FILE", default=None,
                    help="summarise the rows of an earlier run (its rows.jsonl, a run cut short too) "
                         "instead of running; writes DIR/grasp_population.json")
    a = ap.parse_args(argv)
    if a.rigs < 1 or a.trials < 1 or a.jobs < 1:
        print("--rigs, --trials and --jobs must be >= 1", file=sys.stderr)
        return 2
    written = ["grasp_population.json"] + ([] if a.rows else ["grasp_population.rows.jsonl"])
    if bad := occupied("grasp_population", a.out, written, a.force):
        return refuse(bad)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    grip = a.grip_n if a.grip_n > 0 else None
    closing = fig3.default_closing("pinch", PLACEMENT_HALF_WIDTH, grip_force=grip)
    t0 = time.time()
    if a.rows:
        rows = [GraspRow.from_json(json.loads(line)) for line in Path(a.rows).read_text().splitlines() if line]
    else:
        with open(out / "grasp_population.rows.jsonl", "w") as landed:
            def keep(_i: int, row: GraspRow) -> None:
                landed.write(json.dumps(row.to_json(), default=float) + "\n")
                landed.flush()

            rows = run_rigs(range(a.rig_seed, a.rig_seed + a.rigs), closing, a.trials, a.objects, jobs=a.jobs,
                            ray=a.ray, on_result=keep)
    wall = time.time() - t0
    s = population(rows)
    s.update(rig_seed=min(r.rig for r in rows), trials=a.trials, grip_force_N=grip, jobs=a.jobs,
             wall_s=None if a.rows else wall, cpu_s=None if a.rows else _cpu_seconds(),
             machine=f"{platform.machine()} {platform.python_version()}")
    grips = [s["objects"][n]["grip_true_N"]["p90_rig"] for n in ("key", "glass_bottle") if n in s["objects"]]
    s["targets"] = {"magnetic_and_held": s["magnetic_and_held"] >= HELD_TARGET,
                    "never_crushed": all(o["crushed"] == 0 for o in s["objects"].values()),
                    "grip_p90_rig": all(g <= GRIP_TARGET for g in grips),
                    "difference_median_rig": all(o["difference_within_target"] for o in s["objects"].values())}
    (out / "grasp_population.json").write_text(json.dumps({"summary": s, "rows": [r.to_json() for r in rows]},
                                                          indent=1, default=float))
    print(markdown(s))
    met = ", ".join(f"{k} {'met' if v else 'NOT met'}" for k, v in s["targets"].items())
    ran = "from the rows given" if a.rows else f"in {wall:.0f} s ({a.jobs} workers, {s['cpu_s']:.0f} s of CPU)"
    print(f"{ran}; targets: {met}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
