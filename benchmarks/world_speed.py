"""How much faster than real time the fast simulated world runs (the target: at least 100x).

Scans of the paper's setup (30 mm at 10 mm/s, 100 Hz, the imperfect sticker's truth
field and every error source) through the `Arm` and `Magnetometer` interfaces; reports
simulated seconds per wall second. Run: ``python -m benchmarks.world_speed``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from magsticker.localize.scan import record_scan
from magsticker.sim.fast_world import FastWorld
from magsticker.spec.scene import load_scene
from magsticker.units import MM


def run(scans: int = 40, scene: str = "paper-disc") -> dict:
    sc = load_scene(scene)
    w = FastWorld(sc, trial_seed=0)
    c = sc.sticker().center
    a, b = c + np.array([-15, 0, 10]) * MM, c + np.array([15, 0, 10]) * MM
    w.arm.move_to(a)
    record_scan(w.arm, w.magnetometer, b)  # compile and warm up
    t_sim0, t0, n = w.clock.now(), time.perf_counter(), 0
    for k in range(scans):
        s = record_scan(w.arm, w.magnetometer, a if k % 2 == 0 else b)
        n += len(s)
    wall = time.perf_counter() - t0
    sim = w.clock.now() - t_sim0
    return {"scans": scans, "samples": n, "simulated_s": sim, "wall_s": wall, "real_time_factor": sim / wall}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scans", type=int, default=40)
    r = run(ap.parse_args(argv).scans)
    print(f"{r['scans']} scans, {r['samples']} samples: {r['simulated_s']:.1f} s simulated in "
          f"{r['wall_s']:.3f} s wall = {r['real_time_factor']:.0f}x real time (target >= 100x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
