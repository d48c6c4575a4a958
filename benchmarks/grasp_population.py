"""Grasp population: Figure 3's grasps over many rigs, scored against the truth.

``python -m benchmarks.grasp_population --rigs N [--rig-seed S] [--trials T] [--jobs J] --out DIR``

Per rig (seeds S to S + N - 1; report on S >= 1000, tune below) and per object, ``T`` trials
with the object off the grasp centre uniform in +- 1.75 mm: the magnetic grasp (Figure 3's
default closing) and the 20 N baseline in the same world. Scored on the truth, read only
here: magnetic stop reached and held (no fallback), crushed, the true grip at the lift,
first contact declared against the true first touch, the magnetic-minus-baseline width on
the median rig, and the hand's closing time. Writes ``DIR/grasp_population.json`` only.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from magsticker.repro import fig3
from magsticker.sim.grasp_world import OBJECTS, PLACEMENT_HALF_WIDTH, placement_offset
from magsticker.units import MM

TOUCH_TARGET = 0.3 * MM  #: first contact declared within this of the true touch
GRIP_TARGET = 5.0  #: N, true grip on the key and the glass bottle on the 90th-percentile rig


@dataclass(frozen=True)
class Row:
    """One trial of one object on one rig. Widths mm, forces N, times s."""

    rig: int
    object: str
    trial: int
    offset_mm: float
    status: str
    stop: str
    held: bool
    crushed: bool
    grip_true_N: float
    grip_estimated_N: float
    difference_mm: float
    touch_error_mm: float
    closing_s: float


def _row(job: tuple[int, str, int, float | None]) -> Row:
    rig, name, trial, grip = job
    offset = placement_offset(rig, trial, PLACEMENT_HALF_WIDTH)
    p = fig3.grasp_pair(name, rig, trial, fig3.default_closing("pinch", PLACEMENT_HALF_WIDTH, grip_force=grip),
                        offset=offset)
    r = p.magnetic
    touch = r.first_contact_width - p.contact_width if np.isfinite(r.first_contact_width) else np.nan
    closing = float(r.times[-1] - r.times[0]) if len(r.times) else np.nan
    return Row(rig, name, trial, offset / MM, r.status, r.stop.value, bool(p.outcome_magnetic.held),
               bool(p.outcome_magnetic.crushed), float(p.outcome_magnetic.grip_force), float(r.grip_force),
               float((r.width - p.width_baseline) / MM), float(touch / MM), closing)


def summary(rows: list[Row]) -> dict:
    """The targets' figures over the rows (per object: rates over grasps; grip per rig)."""
    out: dict = {"grasps": len(rows)}
    ok = [r.status == "contact" and r.held and not r.crushed for r in rows]
    out["magnetic_and_held"] = float(np.mean(ok))
    touch = np.array([abs(r.touch_error_mm) for r in rows])
    out["touch_within_0.3mm"] = float(np.mean(np.nan_to_num(touch, nan=np.inf) <= TOUCH_TARGET / MM))
    per_object = {}
    for name in OBJECTS:
        rs = [r for r in rows if r.object == name]
        if not rs:
            continue
        rigs = sorted({r.rig for r in rs})
        grip = [np.mean([r.grip_true_N for r in rs if r.rig == g]) for g in rigs]
        diff = [np.mean([r.difference_mm for r in rs if r.rig == g]) for g in rigs]
        per_object[name] = {
            "magnetic_and_held": float(np.mean([r.status == "contact" and r.held for r in rs])),
            "fell_back": int(sum(r.status != "contact" for r in rs)),
            "not_held": int(sum(not r.held for r in rs)),
            "crushed": int(sum(r.crushed for r in rs)),
            "grip_true_N": {"median_rig": float(np.median(grip)), "p90_rig": float(np.percentile(grip, 90)),
                            "worst_rig": float(np.max(grip))},
            "grip_estimate_rms_N": float(np.sqrt(np.nanmean([(r.grip_estimated_N - r.grip_true_N) ** 2
                                                             for r in rs]))) if any(
                np.isfinite(r.grip_estimated_N) for r in rs) else None,
            "difference_mm_median_rig": float(np.median(diff)),
            "paper_difference_mm": fig3.PAPER_DIFFERENCE_MM[name],
            "closing_s_p90": float(np.nanpercentile([r.closing_s for r in rs], 90)),
        }
    out["objects"] = per_object
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rigs", type=int, default=10)
    ap.add_argument("--rig-seed", type=int, default=1000)
    ap.add_argument("--trials", type=int, default=1)
    ap.add_argument("--objects", nargs="+", default=list(OBJECTS), choices=list(OBJECTS))
    ap.add_argument("--grip-n", type=float, default=fig3.GRIP_FORCE, help="grip force, N (0: the fixed Bz rise)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", required=True, metavar="DIR")
    a = ap.parse_args(argv)
    if a.rigs < 1 or a.trials < 1 or a.jobs < 1:
        print("--rigs, --trials and --jobs must be >= 1", file=sys.stderr)
        return 2
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    grip = a.grip_n if a.grip_n > 0 else None
    work = [(rig, name, k, grip) for rig in range(a.rig_seed, a.rig_seed + a.rigs) for name in a.objects
            for k in range(a.trials)]
    t0 = time.time()
    if a.jobs == 1:
        rows = [_row(j) for j in work]
    else:
        with ProcessPoolExecutor(max_workers=a.jobs) as pool:
            rows = list(pool.map(_row, work))
    wall = time.time() - t0
    s = summary(rows)
    s.update(rigs=a.rigs, rig_seed=a.rig_seed, trials=a.trials, grip_force_N=grip, jobs=a.jobs,
             wall_s=wall, machine=f"{platform.machine()} {platform.python_version()}")
    (out / "grasp_population.json").write_text(json.dumps({"summary": s, "rows": [asdict(r) for r in rows]},
                                                          indent=1, default=float))
    print(f"{len(rows)} grasps on {a.rigs} rigs in {wall:.0f} s: magnetic stop and held "
          f"{s['magnetic_and_held']:.1%}, first contact within 0.3 mm {s['touch_within_0.3mm']:.1%}")
    for name, o in s["objects"].items():
        g = o["grip_true_N"]
        print(f"  {name}: held {o['magnetic_and_held']:.0%}, fell back {o['fell_back']}, crushed {o['crushed']}, "
              f"grip N median/p90/worst rig {g['median_rig']:.2f}/{g['p90_rig']:.2f}/{g['worst_rig']:.2f}, "
              f"difference {o['difference_mm_median_rig']:+.2f} mm (paper {o['paper_difference_mm']:+.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
