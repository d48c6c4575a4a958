"""The registered `model` over a population of rigs: fingertip calibrated, sticker registered.

For each rig: the fingertip calibrated once (as `benchmarks.calibrated_population` does),
the sticker registered once with that fingertip (as ``magsticker register`` does: a disc's
face touched), then ``--trials`` random starts localized with both. Scored per axis (u, v,
n): each rig's mean |error|, median / p90 / worst rig, coverage of the nominal 95 %
interval, success (ok and under 2 mm), and the registration's CPU and arm time. Each rig's
log line also compares where the registered model puts the sticker's magnetic centre
(its dipoles' first moment) with where the truth's density field puts it. Rig seeds below
1000 are for tuning, 1000 and up for reporting.

``--without SOURCE`` turns one truth source off (as in `benchmarks.calibrated_population`).
Run: ``python -m benchmarks.registered_population --scenes paper-disc --rigs 1000-1019
--trials 10 --jobs 2 --out DIR`` (writes DIR/rows.json only).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from magsticker.calibrate.fingertip import FingertipCalibration, calibrate_fingertip
from magsticker.calibrate.registered import RegisteredSticker
from magsticker.calibrate.sticker import register_sticker
from magsticker.errors import CalibrationError
from magsticker.executor import run_units
from magsticker.robots.pose import Pose, facing_rotation
from magsticker.sensors.geometry import FingertipGeometry
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.population import MethodSpec
from magsticker.spec.scene import Scene, load_scene
from magsticker.spec.sticker import user_view
from magsticker.spec.truth_profile import truth_profile
from magsticker.sweeps.fingertips import CALIBRATION_SEED
from magsticker.units import MM

from .calibrated_population import _f, centroid_offset, localize_trials, rig_figures, variant_profile
from .fingertip import seed_range
from .runs import add_force_arg, occupied, refuse

#: the trial seed of every rig's registration run (the calibration's is CALIBRATION_SEED)
REGISTRATION_SEED = 11
#: a trial succeeds when ok and within this distance of the truth, mm
SUCCESS_MM = 2.0


@dataclass(frozen=True)
class Unit:
    """One rig: calibrate, register, then ``trials`` localizations from seed ``seed``."""

    scene: Scene
    rig_seed: int
    trials: int
    seed: int
    touch: bool | None = None


def registered_centroid(reg: RegisteredSticker) -> np.ndarray:
    """(2,) m: the registered model's magnetic centre off the face centre in u, v (the first
    moment of its dipoles; its slices are centred)."""
    p, m = np.asarray(reg.dipole_positions).reshape(-1, 3), np.asarray(reg.dipole_moments)
    return (m @ p[:, :2]) if len(m) else np.zeros(2)


def calibrated(scene: Scene) -> FingertipCalibration:
    """The rig's fingertip calibrated once, from 10 mm over the face; raises CalibrationError."""
    world = FastWorld(scene, trial_seed=CALIBRATION_SEED)
    spec = scene.sticker()
    world.arm.move_to(spec.center + spec.normal * 0.01)
    return calibrate_fingertip(world.arm, world.magnetometer, user_view(spec))


def registration(scene: Scene, geometry: FingertipGeometry, touch: bool | None) -> RegisteredSticker:
    """The rig's sticker registered once with ``geometry``, started as ``magsticker register``
    starts (3, -2, 10 mm off the face centre); raises CalibrationError."""
    spec = scene.sticker()
    start = Pose(spec.center + spec.frame @ np.array([3.0, -2.0, 10.0]) * MM, facing_rotation(spec.normal))
    world = FastWorld(scene, trial_seed=REGISTRATION_SEED, start=start)
    return register_sticker(world.arm, world.magnetometer, spec.name, user_view(spec), geometry=geometry,
                            touch=touch)


def run_rig(u: Unit) -> dict:
    """The rig's registration and its trials' errors (signed, pad axes u, v, n; mm); times are
    CPU seconds of this process."""
    scene = replace(u.scene, seed=u.rig_seed)
    head = {"scene": u.scene.name, "rig_seed": u.rig_seed,
            "truth_centroid_mm": (centroid_offset(scene) / MM).tolist()}
    t0 = time.process_time()
    try:
        cal = calibrated(scene)
        t1 = time.process_time()
        reg = registration(scene, cal.geometry(), u.touch)
    except CalibrationError as e:
        return {**head, "refused": str(e)}
    t_reg = time.process_time() - t1
    head.update({"calibration_s": t1 - t0, "registration_s": t_reg, "registration_arm_s": reg.motion_time,
                 "model": reg.model, "registered_centroid_mm": (registered_centroid(reg) / MM).tolist()})
    method = MethodSpec("model", {"geometry": cal.geometry(reg.unseen_sd()), "registered": reg})
    return {**head, **localize_trials(scene, method, u.trials, u.seed)}


def summary(rows: list[dict]) -> dict:
    """Per axis: median / p90 / worst rig of the mean |error| (mm), coverage of the 95 %
    interval, success fraction, mean CPU and arm seconds of a registration."""
    ok = [r for r in rows if "refused" not in r and len(r["errors_mm"])]
    if not ok:
        return {"rigs": len(rows), "refused": len(rows)}
    fig = rig_figures(rows, ok)
    trials = sum(len(r["statuses"]) for r in rows if "refused" not in r)
    good = int(np.sum(np.linalg.norm(fig["abs_errors"], axis=1) < SUCCESS_MM))
    return {**fig, "success": good / max(trials, 1),
            "registration_s": np.mean([r["registration_s"] for r in ok]),
            "registration_arm_s": np.mean([r["registration_arm_s"] for r in ok]),
            "trials_s": np.mean([r["trials_s"] for r in ok])}


def _line(r: dict) -> str:
    """One rig's result as a line of the log."""
    head = f"  {r['scene']} rig {r['rig_seed']}:"
    if "refused" in r:
        return f"{head} refused: {r['refused']}"
    e = np.asarray(r["errors_mm"]).reshape(-1, 3)
    return (f"{head} mean |error| {_f(np.mean(np.abs(e), axis=0))} mm, mean error {_f(np.mean(e, axis=0))}; "
            f"magnetic centre u / v: truth {_f(r['truth_centroid_mm'])}, registered "
            f"{_f(r['registered_centroid_mm'])} mm ({r['model']}); {r['registration_s']:.0f} s CPU")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["paper-disc"])
    ap.add_argument("--profile", default="typical")
    ap.add_argument("--rigs", default="0-9", help="rig seeds: '0-9', '1000-1019'")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=None, help="the trials' seed (default the scene's)")
    ap.add_argument("--no-touch", action="store_true", help="never touch the face (default: a disc's)")
    ap.add_argument("--without", default="all", help="one truth source to turn off ('mould', 'density', ...; "
                    "'sticker': all of the sticker as built)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default=None, help="folder for rows.json")
    add_force_arg(ap)
    args = ap.parse_args(argv)
    if bad := occupied("registered_population", args.out, ["rows.json"], args.force):
        return refuse(bad)
    prof = variant_profile(truth_profile(args.profile), args.without)
    units = []
    for name in args.scenes:
        base = replace(load_scene(name), profile=prof)
        seed = base.seed if args.seed is None else args.seed
        units += [Unit(base, r, args.trials, seed, False if args.no_touch else None) for r in seed_range(args.rigs)]
    t0 = time.perf_counter()
    rows = run_units(run_rig, units, jobs=args.jobs, chunksize=1,
                     on_result=lambda _i, r: print(_line(r), flush=True))
    print(f"profile {args.profile} (without {args.without}), rigs {args.rigs} x {args.trials} trials, "
          f"{time.perf_counter() - t0:.0f} s wall on {args.jobs} jobs")
    print("| scene | median rig u/v/n mm | p90 rig | worst rig | 95 % coverage % | success % "
          "| registration CPU s / arm s | CPU s per rig's trials |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.scenes:
        s = summary([r for r in rows if r["scene"] == name])
        if s["refused"] == s["rigs"]:
            print(f"| {name} | every rig refused or failed |")
            continue
        print(f"| {name} | {_f(s['median'])} | {_f(s['p90'])} | {_f(s['worst'])} | {_f(100 * s['coverage'], 1)} "
              f"| {100 * s['success']:.1f} | {s['registration_s']:.0f} / {s['registration_arm_s']:.0f} "
              f"| {s['trials_s']:.1f} |" + (f" ({s['refused']} refused)" if s["refused"] else ""))
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "rows.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
