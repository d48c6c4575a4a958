"""The pipette baseline's displacements, calibrated as its user would: on a tuning rig,
close each of a range of fixed finger displacements past the hold (a fill before each, as
the baseline does), count the drops each one lets fall, and take for every wanted count the
middle of the displacements that gave exactly it every time.

    python -m benchmarks.pipette_baseline [--rig 1] [--seed 1] [--from-mm 0.2] [--to-mm 1.6]
        [--step-mm 0.1] [--repeats 2] [--counts 1 2 3] --out DIR

Counting uses the simulated bulb (a user counts the drops by eye on the tuning rig); the
reported rigs never see it. Writes DIR/pipette_baseline.json; prints the table and the
displacements to use.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from magsticker.repro.demos.pipette import set_up
from magsticker.repro.demos.wiring import open_hand_around
from magsticker.sim.mujoco.magnetometer import WorldClock
from magsticker.tasks.baselines.pipette_fixed import FixedDropConfig, run_fixed_drops

from .runs import REPORT_RIG_SEED, add_force_arg, occupied, refuse, write_result

MM = 1e-3


def sweep(rig: int, seed: int, displacements: list[float], repeats: int) -> list[dict]:
    """Drops per command at each displacement (m), ``repeats`` commands each, on one trial."""
    w = set_up(seed, rig)
    open_hand_around(w.world, w.arm, w.gripper, w.mag, w.seen, w.pad_z)
    done = run_fixed_drops(w.arm, w.gripper, WorldClock(w.world), w.beaker_xy + w.seen - w.axis[:2],
                           w.dish_xy + w.seen - w.axis[:2],
                           FixedDropConfig(displacements=tuple(displacements), drops=repeats))
    if done.status != "ok":
        raise SystemExit(f"pipette_baseline: the sweep failed on rig {rig}: {done.reason}")
    rows = []
    for d in done.drops:
        falls = [v for t, v in w.bulb.drops if d.t_start <= t < d.t_end]
        rows.append({"displacement_mm": displacements[d.size] / MM, "drops": len(falls),
                     "volume_mL": sum(falls) * 1e6, "width_mm": d.width / MM})
    return rows


def choose(rows: list[dict], counts: list[int]) -> dict[int, float | None]:
    """For each count, the middle (mm) of the displacements whose every command gave exactly it."""
    by: dict[float, list[int]] = {}
    for r in rows:
        by.setdefault(r["displacement_mm"], []).append(r["drops"])
    out: dict[int, float | None] = {}
    for n in counts:
        good = sorted(d for d, c in by.items() if all(x == n for x in c))
        out[n] = float(np.median(good)) if good else None
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.pipette_baseline", description=__doc__.splitlines()[0])
    ap.add_argument("--rig", type=int, default=1, help="the tuning rig (below 1000)")
    ap.add_argument("--seed", type=int, default=1, help="the trial's seed")
    ap.add_argument("--from-mm", type=float, default=0.2)
    ap.add_argument("--to-mm", type=float, default=1.6)
    ap.add_argument("--step-mm", type=float, default=0.1)
    ap.add_argument("--repeats", type=int, default=2, help="commands per displacement")
    ap.add_argument("--counts", type=int, nargs="+", default=[1, 2, 3], help="drop counts wanted, one per size")
    ap.add_argument("--out", required=True, metavar="DIR")
    add_force_arg(ap)
    a = ap.parse_args(argv)
    if a.rig >= REPORT_RIG_SEED:
        return refuse(f"pipette_baseline: --rig {a.rig} is a reported rig; calibrate on one below {REPORT_RIG_SEED}")
    if not (0 < a.from_mm < a.to_mm and a.step_mm > 0 and a.repeats >= 1 and min(a.counts) >= 1):
        return refuse("pipette_baseline: need 0 < --from-mm < --to-mm, --step-mm > 0, --repeats >= 1, --counts >= 1")
    if bad := occupied("pipette_baseline", a.out, ["pipette_baseline.json"], a.force):
        return refuse(bad)
    grid = [float(x) * MM for x in np.round(np.arange(a.from_mm, a.to_mm + 1e-9, a.step_mm), 4)]
    t0 = time.time()
    rows = sweep(a.rig, a.seed, grid, a.repeats)
    picked = choose(rows, a.counts)
    print("| displacement mm | drops per command | mL per command |\n|---|---|---|")
    for d in grid:
        mine = [r for r in rows if abs(r["displacement_mm"] - d / MM) < 1e-9]
        drops = ", ".join(str(r["drops"]) for r in mine)
        volumes = ", ".join(f"{r['volume_mL']:.3f}" for r in mine)
        print(f"| {d / MM:.2f} | {drops} | {volumes} |")
    print("displacements to use: " + ", ".join(
        f"{n} drop{'s' if n > 1 else ''}: {'none gave it every time' if v is None else f'{v:.2f} mm'}"
        for n, v in picked.items()) + f" ({time.time() - t0:.0f} s)")
    write_result(Path(a.out), "pipette_baseline", {"rig": a.rig, "seed": a.seed, "repeats": a.repeats, "rows": rows,
                                                   "chosen_mm": {str(n): v for n, v in picked.items()},
                                                   "wall_s": time.time() - t0})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
