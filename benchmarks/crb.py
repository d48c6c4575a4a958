"""The physical limit: `model`'s error beside the Cramer-Rao bound.

In a scene with no imperfections (ideal sticker, ideal chip, no arm error, uniform
ambient field, no latency), the only error left is the sensor's noise. For each trial
the bound is computed at the true parameters from the samples the method actually took
(its own scan design), with the noise of the chip's settings; the estimator's RMS
error over the trials is then compared with the RMS of the bound.

Run: ``python -m benchmarks.crb [--trials N]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from magsticker.localize.model import ModelLocalizer
from magsticker.localize.model.bound import chip_noise, cramer_rao_bound
from magsticker.robots.pose import Pose, facing_rotation
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.starts import start_offsets
from magsticker.spec.scene import Scene, parse_scene
from magsticker.spec.sticker import user_view


def ideal_scene(base: str | None = None) -> Scene:
    """The paper's disc setup with every imperfection switched off."""
    return parse_scene({
        "name": "paper-disc-ideal",
        "sticker": [{"shape": "disc", "radius_mm": 10.0, "thickness_mm": 2.0, "center_mm": [500, 0, 20],
                     "imperfection": {"settling": 0, "remanence_spread": 0, "clumps": 0, "tilt_deg": 0}}],
        "sensor": {"imperfection": {"mount_offset_mm": 0, "tilt_deg": 0, "gain_error": 0, "cross_axis": 0,
                                    "latency_ms": 0, "latency_jitter_ms": 0}},
        "ambient": {"gradient_uT_per_m": 0, "drift_uT_per_min": 0},
        "arm": {"repeatability_mm": 0, "accuracy_mm": 0}})


def run(trials: int = 30, seed: int = 1) -> dict:
    sc = ideal_scene()
    spec = sc.sticker()
    F = spec.frame
    settings = sc.sensor.settings
    sigma = chip_noise(settings)
    errs, bounds = [], []
    for i, off in enumerate(start_offsets(sc, trials, seed, "random")):
        world = FastWorld(sc, trial_seed=i, start=Pose(spec.center + F @ off, facing_rotation(spec.normal)))
        world.ambient.hand_field[:] = 0.0
        loc = ModelLocalizer().localize(world.arm, world.magnetometer, user_view(spec))
        if not loc.ok:
            continue
        truth_c, _ = world.sticker_truth_in_arm_frame(spec.name)
        errs.append(F.T @ (loc.center - truth_c))
        bounds.append(cramer_rao_bound(loc.scans, user_view(spec), truth_c, world.stickers[spec.name].remanence,
                            world.ambient.field, settings.conversion_time, sigma))
    errs, bounds = np.array(errs), np.array(bounds)
    rms = np.sqrt(np.mean(errs**2, axis=0))
    crb = np.sqrt(np.mean(bounds**2, axis=0))
    # Each trial has its own geometry (random start), hence its own bound: the efficiency is
    # the RMS of the error in units of that trial's bound (1 = efficient).
    normalized = np.sqrt(np.mean((errs / bounds) ** 2, axis=0))
    return {"trials_ok": len(errs), "trials": trials, "rms_mm": (rms * 1e3).tolist(),
            "crb_mm": (crb * 1e3).tolist(), "ratio": normalized.tolist(),
            "crb_median_mm": (np.median(bounds, axis=0) * 1e3).tolist()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=30)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    r = run(a.trials, a.seed)
    print(f"model on the ideal paper-disc scene, {r['trials_ok']} of {r['trials']} trials ok")
    print("axis   RMS error (mm)   RMS bound (mm)   median bound (mm)   RMS(error / bound) (target <= 1.5)")
    for k, ax in enumerate("uvn"):
        print(f"{ax:4s}   {r['rms_mm'][k]:14.4f}   {r['crb_mm'][k]:14.4f}   {r['crb_median_mm'][k]:17.4f}"
              f"   {r['ratio'][k]:6.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
