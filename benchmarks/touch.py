"""Touch benchmark: how well pressing the pad onto a disc's face finds it, over rigs.

Per rig (the scene with seed S to S + R - 1: its sticker, chip and arm as built; report on
S >= 1000): the fingertip calibrated once (trial seed 7, as a user does on day one and as
the calibrated sweeps do), then per trial seed a `FastWorld`, an ordinary `model`
localization with that calibration, and `calibrate.touch.touch_face` at the chip's quiet
settings (as the registration touches); the found face height is scored against the true
face in the arm's frame (the estimator never reads it). ``--perfect-arm`` removes the
arm's repeatability from the trials, to show what the rest (noise, the free field's model)
leaves; ``--geometry true`` skips the calibration and uses the simulation's own fingertip
(a diagnosis, and a quick run). Calibrations, then trials, run as units on the shared
executor; a unit's randomness comes from its rig and trial seed alone.

Run: ``python -m benchmarks.touch [--scene paper-disc] [--rigs 10 --rig-seed 1000] [--seeds 0-9]
[--presses 4] [--perfect-arm] [--jobs J | --ray ADDRESS] --out DIR`` (writes DIR/touch.json and
DIR/touch.rows.jsonl).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import numpy as np

from benchmarks.calibrated_population import rig_geometry
from benchmarks.fingertip import seed_range
from magsticker.calibrate.quiet import quiet_sensor
from magsticker.calibrate.touch import touch_face
from magsticker.errors import CalibrationError, ConfigError
from magsticker.executor import run_units
from magsticker.localize.model import ModelLocalizer
from magsticker.sensors.geometry import FingertipGeometry
from magsticker.sim.fast_world import FastWorld
from magsticker.spec.scene import Scene, load_scene
from magsticker.spec.sticker import user_view
from magsticker.units import MM

from . import runs


@dataclass(frozen=True)
class Trial:
    """One touch on one rig: its scene (seed = rig), trial seed and calibrated fingertip."""

    scene: Scene
    seed: int
    geometry: FingertipGeometry
    presses: int
    perfect_arm: bool


def run_trial(t: Trial) -> dict:
    """The touch's error (m), its reported sd (m), the localization's own error along the
    normal (m), the arm time of the touch (s) and the presses that found no face; or why the
    localization or the touch refused."""
    scene = replace(t.scene, arm=replace(t.scene.arm, repeatability=0.0)) if t.perfect_arm else t.scene
    truth_spec = scene.sticker()
    spec = user_view(truth_spec)
    w = FastWorld(scene, trial_seed=t.seed)
    w.arm.move_to(truth_spec.center + truth_spec.normal * 0.01)
    row: dict = {"rig": scene.seed, "seed": t.seed}
    loc = ModelLocalizer(geometry=t.geometry).localize(w.arm, w.magnetometer, spec)
    if not loc.ok:
        return {**row, "refused": f"localization {loc.status}: {loc.reason}"}
    face = (w.sticker_truth_in_arm_frame(truth_spec.name)[0] - loc.center) @ spec.normal
    t0 = w.arm.now()
    try:
        with quiet_sensor(w.magnetometer):
            touch = touch_face(w.arm, w.magnetometer, spec, loc.center, t.geometry, presses=t.presses)
    except CalibrationError as e:
        return {**row, "refused": f"touch: {e}", "localization_error": float(-face)}
    return {**row, "error": float(touch.height - face), "sd": float(touch.sd), "localization_error": float(-face),
            "time": w.arm.now() - t0, "missed": touch.missed}


def run(scene: Scene, rig_seeds: list[int], seeds: list[int], presses: int = 4, perfect_arm: bool = False,
        geometry: str = "calibrated", jobs: int | None = None, ray: str | None = None,
        on_result=None) -> list[dict]:
    """Every rig's fingertip, then every (rig, seed) trial, on the executor: the rows in
    (rig, seed) order; a rig whose calibration refused gives one refused row per seed."""
    scenes = [replace(scene, seed=r) for r in rig_seeds]
    geos = run_units(partial(rig_geometry, geometry=geometry), scenes, jobs=jobs, chunksize=1, ray=ray)
    trials = [Trial(sc, s, g, presses, perfect_arm) for sc, g in zip(scenes, geos, strict=True)
              if not isinstance(g, str) for s in seeds]
    land = None if on_result is None else lambda i, r: on_result(i, [r])
    rows = iter(run_units(run_trial, trials, jobs=jobs, ray=ray, on_result=land))
    out = []
    for sc, g in zip(scenes, geos, strict=True):
        out += [{"rig": sc.seed, "seed": s, "refused": g} if isinstance(g, str) else next(rows) for s in seeds]
    return out


def summary(rows: list[dict]) -> dict:
    """Over every trial: error mean, RMS and max |error| (m), mean reported sd; over the rigs:
    the median, 90th-percentile and worst rig of each rig's RMS and max |error| (m)."""
    ok = [r for r in rows if "error" in r]
    if not ok:
        return {"trials": len(rows), "refused": len(rows)}
    e = np.array([r["error"] for r in ok])
    rms = runs.by_rig(ok, lambda rs: float(np.sqrt(np.mean([r["error"] ** 2 for r in rs]))))
    worst = runs.by_rig(ok, lambda rs: float(np.max([abs(r["error"]) for r in rs])))
    return {"trials": len(rows), "refused": len(rows) - len(ok), "mean": float(e.mean()),
            "rms": float(np.sqrt(np.mean(e**2))), "max_abs": float(np.abs(e).max()),
            "sd_mean": float(np.mean([r["sd"] for r in ok])), "missed": int(sum(r["missed"] for r in ok)),
            "time_median": float(np.median([r["time"] for r in ok])),
            "rig_rms": runs.over_rigs(rms), "rig_max_abs": runs.over_rigs(worst)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.touch", description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper-disc")
    ap.add_argument("--seeds", default="0-9", help="trial seeds on each rig: '0-9', '1,4'")
    ap.add_argument("--presses", type=int, default=4)
    ap.add_argument("--perfect-arm", action="store_true", help="no repeatability error in the trials (a diagnosis)")
    ap.add_argument("--geometry", choices=("calibrated", "true"), default="calibrated",
                    help="calibrate each rig's fingertip (default), or use the simulation's own")
    runs.add_run_args(ap, rigs=10)
    a = ap.parse_args(argv)
    bad = runs.bad_args("touch", a, presses=a.presses)
    if bad is None:
        try:
            seeds = seed_range(a.seeds)
            scene = load_scene(a.scene)
        except (ValueError, ConfigError) as e:  # a bad range or an unknown scene, before any work
            bad = f"touch: {e}".splitlines()[0]
    if bad:
        return runs.refuse(bad)
    out, t0, n_jobs = Path(a.out), time.time(), runs.jobs(a)
    with runs.RowLog(out, "touch") as log:
        rows = run(scene, runs.rigs(a), seeds, a.presses, a.perfect_arm, a.geometry, n_jobs, a.ray, on_result=log)
    s = summary(rows)
    info = runs.run_info(t0, n_jobs, a.ray)
    runs.write_result(out, "touch", {"scene": a.scene, "rigs": [a.rig_seed, a.rig_seed + a.rigs - 1],
                                     "seeds": seeds, "presses": a.presses, "perfect_arm": a.perfect_arm,
                                     "geometry": a.geometry,
                                     "summary": s, **info, "rows": rows})
    for r in rows:
        if "refused" in r:
            print(f"rig {r['rig']} seed {r['seed']}: {r['refused']}")
        else:
            print(f"rig {r['rig']} seed {r['seed']}: face found {r['error'] / MM:+.3f} mm off (sd {r['sd'] / MM:.3f}); "
                  f"the localization alone {r['localization_error'] / MM:+.3f}; {r['time']:.1f} s of arm motion"
                  + (f"; {r['missed']} presses found no face" if r["missed"] else ""))
    if "rms" in s:
        print(f"{a.scene}, {a.presses} presses{', perfect arm' if a.perfect_arm else ''}, {a.geometry} fingertip: "
              f"error mean {s['mean'] / MM:+.3f} mm, RMS {s['rms'] / MM:.3f} mm, max {s['max_abs'] / MM:.3f} "
              f"(mean reported sd {s['sd_mean'] / MM:.3f}) over {s['trials'] - s['refused']} trials; "
              f"{s['missed']} presses found no face; {s['refused']} refused")
        print(f"over {s['rig_rms']['rigs']} rigs, median / p90 / worst: RMS {runs.fmt_rigs(s['rig_rms'], 1 / MM)} mm, "
              f"max |error| {runs.fmt_rigs(s['rig_max_abs'], 1 / MM)} mm")
    print(f"{a.rigs} rigs from {a.rig_seed} x {len(seeds)} trials {runs.cost_line(info)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
