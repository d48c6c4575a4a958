"""Fingertip-calibrated `model` over a population of rigs, with each truth source's share.

For each rig: the rig's fingertip calibrated once in the fast world (as a sweep with
``fingertip = "calibrated"`` does), its offset and tilt error scored against the
simulation's truth, then ``--trials`` random starts localized with the calibrated geometry.
``--without SOURCE ...`` repeats the population with one truth source of the profile turned
off at a time (``sticker`` turns off every source of the sticker as built: mould, dome,
density, placement), to see which one the calibrated error comes from. Rig seeds below 1000
are for tuning, 1000 and up for reporting.

``--geometry true`` localizes with the simulation's true fingertip instead (the
calibration's share of the error is the difference); ``--centroids`` only prints how far
each rig's sticker's magnetic centre lies from its face centre (its density field's first
moment). Times are CPU seconds in the workers.

Run: ``python -m benchmarks.calibrated_population --scenes paper-disc --rigs 0-9 --trials 10
--without mould dome density placement --jobs 2 --out DIR`` (writes DIR/rows.json only).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from magsticker.calibrate.fingertip import FingertipCalibration, calibrate_fingertip
from magsticker.errors import CalibrationError
from magsticker.executor import run_units
from magsticker.physics.magnets import Dipole
from magsticker.sensors.geometry import FingertipGeometry
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.fingertip_truth import FingertipTruth, true_fingertip
from magsticker.sim.population import MethodSpec
from magsticker.sim.starts import start_offsets
from magsticker.sim.trials import run_trial
from magsticker.spec.scene import Scene, load_scene
from magsticker.spec.sticker import user_view
from magsticker.spec.truth_profile import TruthProfile, truth_profile
from magsticker.sweeps.fingertips import CALIBRATION_SEED
from magsticker.units import DEG, MM, MU0

from .fingertip import seed_range
from .runs import add_force_arg, occupied, refuse

STICKER_SOURCES = ("mould", "dome", "density", "placement")


@dataclass(frozen=True)
class Unit:
    """One rig under one profile variant: calibrate, then ``trials`` localizations."""

    scene: Scene
    variant: str
    rig_seed: int
    trials: int
    seed: int
    geometry: str = "calibrated"


def variant_profile(base: TruthProfile, variant: str) -> TruthProfile:
    """``base`` with the ``variant``'s source off ("all": nothing off; "sticker": every
    source of the sticker as built)."""
    if variant == "all":
        return base
    out = base
    for s in STICKER_SOURCES if variant == "sticker" else (variant,):
        out = out.without(s)
    return out


def true_geometry(scene: Scene, truth: FingertipTruth) -> FingertipGeometry:
    """The simulation's own fingertip as a geometry (sds of a perfect calibration's order,
    plus what a calibration adds for what it cannot see), to split the calibration's share
    of the error from the localization's."""
    ideal = FingertipCalibration(scene.sensor.depth, truth.offset, Rotation.from_rotvec(truth.tilt).as_matrix(),
                                 np.full(3, 0.01 * MM), np.full(3, 0.05 * DEG), 0.0)
    return ideal.geometry()


def rig_geometry(scene: Scene, geometry: str = "calibrated", sticker: str | None = None,
                 trial_seed: int = CALIBRATION_SEED) -> FingertipGeometry | str:
    """The rig's fingertip, calibrated over ``sticker`` (the scene's first if None) at
    ``trial_seed`` with the pad 10 mm above it (or the simulation's own, ``geometry="true"``);
    a refusal's reason instead."""
    spec = scene.sticker(sticker)
    w = FastWorld(scene, trial_seed=trial_seed)
    w.arm.move_to(spec.center + spec.normal * 0.01)
    if geometry == "true":
        return true_geometry(scene, true_fingertip(w))
    try:
        return calibrate_fingertip(w.arm, w.magnetometer, user_view(spec)).geometry()
    except CalibrationError as e:
        return f"calibration refused: {e}"


def run_rig(u: Unit) -> dict:
    """The rig's calibration scored, and its trials' errors (signed, pad axes u, v, n; mm);
    times are CPU seconds of this process."""
    scene = replace(u.scene, seed=u.rig_seed)
    world = FastWorld(scene, trial_seed=CALIBRATION_SEED)
    spec = scene.sticker()
    world.arm.move_to(spec.center + spec.normal * 0.01)
    truth = true_fingertip(world)
    t0 = time.process_time()
    if u.geometry == "true":
        geometry, offset, tilt = true_geometry(scene, truth), truth.offset, truth.tilt
    else:
        try:
            cal = calibrate_fingertip(world.arm, world.magnetometer, user_view(spec))
        except CalibrationError as e:
            return {"scene": u.scene.name, "variant": u.variant, "rig_seed": u.rig_seed, "refused": str(e)}
        geometry, offset, tilt = cal.geometry(), cal.offset, cal.tilt
    t_cal = time.process_time() - t0
    return {"scene": u.scene.name, "variant": u.variant, "rig_seed": u.rig_seed,
            "offset_err_mm": ((offset - truth.offset) / MM).tolist(),
            "tilt_err_deg": ((tilt - truth.tilt) / DEG).tolist(), "calibration_s": t_cal,
            **localize_trials(scene, MethodSpec("model", {"geometry": geometry}), u.trials, u.seed)}


def localize_trials(scene: Scene, method: MethodSpec, trials: int, seed: int) -> dict:
    """``trials`` localizations of ``scene``'s rig from random starts of ``seed``: each ok
    trial's signed error and reported sd (sticker axes u, v, n; mm), every status, and the
    CPU seconds they took (``trials_s``)."""
    spec = scene.sticker()
    errs, sds, statuses = [], [], []
    t0 = time.process_time()
    for i, off in enumerate(start_offsets(scene, trials, seed, scene.start.mode)):
        d = run_trial(scene, method.make(), off, seed * 100_003 + i)
        statuses.append(d["status"])
        if d["status"] == "ok":
            errs.append(spec.frame.T @ (np.array(d["estimate_mm"]) - np.array(d["truth_mm"])))
            sds.append(d.get("sd_mm") or [np.nan] * 3)
    return {"errors_mm": np.asarray(errs).tolist(), "sd_mm": np.asarray(sds).tolist(), "statuses": statuses,
            "trials_s": time.process_time() - t0}


def centroid_offset(scene: Scene) -> np.ndarray:
    """(2,) m: the offset in u, v of the sticker's magnetic centre from its face centre, from
    the first moment of its truth's density dipoles (zero without a density field)."""
    truth = FastWorld(scene, trial_seed=CALIBRATION_SEED).stickers[scene.sticker().name]
    dipoles = [m for m in (truth.extra or []) if isinstance(m, Dipole)]
    n = truth.frame[:, 2]
    first = sum(((m.moment @ n) * (m.position - truth.face_center) for m in dipoles), np.zeros(3))
    s = truth.build.built if truth.build is not None else truth.spec
    area = {"disc": np.pi * s.radius**2, "ring": np.pi * (s.outer_radius**2 - s.inner_radius**2),
            "rect": s.length * s.width}[s.shape]
    moment = truth.remanence * area * s.thickness / MU0
    return (truth.frame.T @ first / moment)[:2]


def rig_figures(rows: list[dict], ok: list[dict]) -> dict:
    """Per axis over the rigs ``ok`` (of ``rows``): median / p90 / worst rig of the mean |error|
    (mm) and the coverage of the 95 % interval; with the abs errors (N, 3) for more figures."""
    means = np.array([np.mean(np.abs(r["errors_mm"]), axis=0) for r in ok]).reshape(-1, 3)
    e = np.concatenate([np.abs(r["errors_mm"]) for r in ok]).reshape(-1, 3)
    s = np.concatenate([r["sd_mm"] for r in ok]).reshape(-1, 3)
    return {"rigs": len(rows), "refused": len(rows) - len(ok), "median": np.median(means, axis=0),
            "p90": np.percentile(means, 90, axis=0), "worst": means.max(axis=0),
            "coverage": np.mean(e <= 1.96 * s, axis=0), "abs_errors": e}


def summary(rows: list[dict]) -> dict:
    """`rig_figures`, the calibration's offset RMS error (mm) and mean CPU seconds."""
    ok = [r for r in rows if "refused" not in r and len(r["errors_mm"])]
    cal = np.array([np.abs(r["offset_err_mm"]) for r in ok])
    return {**rig_figures(rows, ok), "cal_rms": np.sqrt(np.mean(cal**2, axis=0)),
            "calibration_s": np.mean([r["calibration_s"] for r in ok]),
            "trials_s": np.mean([r["trials_s"] for r in ok])}


def _line(r: dict) -> str:
    """One rig's result as a line of the log."""
    head = f"  {r['variant']} rig {r['rig_seed']}:"
    if "refused" in r:
        return f"{head} refused: {r['refused']}"
    e = np.asarray(r["errors_mm"]).reshape(-1, 3)
    return (f"{head} mean |error| {_f(np.mean(np.abs(e), axis=0))} mm, mean error {_f(np.mean(e, axis=0))}, "
            f"calibration offset error {_f(r['offset_err_mm'])} mm, {r['calibration_s']:.0f} s")


def _f(v, digits=3) -> str:
    return " / ".join(f"{x:.{digits}f}" for x in v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", default=["paper-disc"])
    ap.add_argument("--profile", default="typical")
    ap.add_argument("--rigs", default="0-9", help="rig seeds: '0-9', '1000-1019'")
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--seed", type=int, default=None, help="the trials' seed (default the scene's)")
    ap.add_argument("--without", nargs="*", default=[], help="sources to turn off one at a time (or 'sticker')")
    ap.add_argument("--geometry", choices=("calibrated", "true"), default="calibrated",
                    help="calibrate each rig (default), or localize with the simulation's true fingertip")
    ap.add_argument("--centroids", action="store_true",
                    help="only print how far each sticker's magnetic centre lies from its face centre")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="run on Ray: 'auto' (a local Ray) or a cluster")
    ap.add_argument("--out", default=None, help="folder for rows.json")
    add_force_arg(ap)
    args = ap.parse_args(argv)
    if bad := occupied("calibrated_population", args.out, ["rows.json"], args.force):
        return refuse(bad)
    prof = truth_profile(args.profile)
    if args.centroids:
        for name in args.scenes:
            base = replace(load_scene(name), profile=prof)
            c = np.abs([centroid_offset(replace(base, seed=r)) for r in seed_range(args.rigs)]) / MM
            print(f"{name}: magnetic centre off the face centre, u / v mm: median {_f(np.median(c, axis=0))}, "
                  f"90th percentile {_f(np.percentile(c, 90, axis=0))}, largest {_f(c.max(axis=0))}")
        return 0
    variants = ["all", *args.without]
    units = []
    for name in args.scenes:
        base = load_scene(name)
        seed = base.seed if args.seed is None else args.seed
        units += [Unit(replace(base, profile=variant_profile(prof, v)), v, r, args.trials, seed, args.geometry)
                  for v in variants for r in seed_range(args.rigs)]
    t0 = time.perf_counter()
    rows = run_units(run_rig, units, jobs=args.jobs, chunksize=1, ray=args.ray,
                     on_result=lambda _i, r: print(_line(r), flush=True))
    print(f"profile {args.profile}, {args.geometry} fingertip, rigs {args.rigs} x {args.trials} trials, "
          f"{time.perf_counter() - t0:.0f} s wall on {args.jobs} jobs")
    print("| scene | sources | median rig u/v/n mm | p90 rig | worst rig | 95 % coverage % "
          "| calibration offset RMS error mm | CPU s per calibration / per rig's trials |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.scenes:
        for v in variants:
            s = summary([r for r in rows if r["variant"] == v and r["scene"] == name])
            print(f"| {name} | {'all' if v == 'all' else 'without ' + v} | {_f(s['median'])} | {_f(s['p90'])} "
                  f"| {_f(s['worst'])} | {_f(100 * s['coverage'], 1)} | {_f(s['cal_rms'])} "
                  f"| {s['calibration_s']:.1f} / {s['trials_s']:.1f} |"
                  + (f" ({s['refused']} refused)" if s["refused"] else ""))
    if args.out:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "rows.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
