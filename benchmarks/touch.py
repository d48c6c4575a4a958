"""Touch benchmark: how well pressing the pad onto a disc's face finds it.

Each trial seed: a `FastWorld` of the scene, the fingertip calibrated once (seed 0, as a
user does on day one), an ordinary `model` localization with that calibration, then
`calibrate.touch.touch_face` at the chip's quiet settings (as the registration touches);
the found face height is scored against the true face in the arm's frame (the estimator
never reads it). ``--perfect-arm`` removes the arm's repeatability, to show what the
rest (noise, the free field's model) leaves.

Run: ``python -m benchmarks.touch [--scene paper-disc] [--seeds 0-9] [--presses 4] [--perfect-arm]``.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

from benchmarks.fingertip import seed_range
from magsticker.calibrate.fingertip import calibrate_fingertip
from magsticker.calibrate.quiet import quiet_sensor
from magsticker.calibrate.touch import touch_face
from magsticker.localize.model import ModelLocalizer
from magsticker.sim.fast_world import FastWorld
from magsticker.spec.scene import load_scene
from magsticker.spec.sticker import user_view
from magsticker.units import MM


def run(scene_name: str = "paper-disc", seeds=range(10), presses: int = 4, perfect_arm: bool = False) -> list[dict]:
    """One row per seed: the touch's error (m), its reported sd (m), the localization's
    own error along the normal (m), and the arm time of the touch (s)."""
    scene = load_scene(scene_name)
    truth_spec = scene.sticker()
    spec = user_view(truth_spec)
    w = FastWorld(scene, trial_seed=0)
    w.arm.move_to(truth_spec.center + truth_spec.normal * 0.01)
    geometry = calibrate_fingertip(w.arm, w.magnetometer, spec).geometry()
    if perfect_arm:
        scene = replace(scene, arm=replace(scene.arm, repeatability=0.0))
    rows = []
    for seed in seeds:
        w = FastWorld(scene, trial_seed=seed)
        w.arm.move_to(truth_spec.center + truth_spec.normal * 0.01)
        loc = ModelLocalizer(geometry=geometry).localize(w.arm, w.magnetometer, spec)
        if not loc.ok:
            rows.append({"seed": seed, "refused": f"localization {loc.status}: {loc.reason}"})
            continue
        face = (w.sticker_truth_in_arm_frame(truth_spec.name)[0] - loc.center) @ spec.normal
        t0 = w.arm.now()
        with quiet_sensor(w.magnetometer):
            t = touch_face(w.arm, w.magnetometer, spec, loc.center, geometry, presses=presses)
        rows.append({"seed": seed, "error": t.height - face, "sd": t.sd, "localization_error": -face,
                     "time": w.arm.now() - t0, "missed": t.missed})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper-disc")
    ap.add_argument("--seeds", default="0-9")
    ap.add_argument("--presses", type=int, default=4)
    ap.add_argument("--perfect-arm", action="store_true", help="no repeatability error (a diagnosis)")
    args = ap.parse_args(argv)
    rows = run(args.scene, seed_range(args.seeds), args.presses, args.perfect_arm)
    for r in rows:
        if "refused" in r:
            print(f"seed {r['seed']}: {r['refused']}")
        else:
            print(f"seed {r['seed']}: face found {r['error'] / MM:+.3f} mm off (sd {r['sd'] / MM:.3f}); the "
                  f"localization alone {r['localization_error'] / MM:+.3f}; {r['time']:.1f} s of arm motion"
                  + (f"; {r['missed']} presses found no face" if r["missed"] else ""))
    e = np.array([r["error"] for r in rows if "error" in r])
    if len(e):
        sd = np.mean([r["sd"] for r in rows if "sd" in r])
        print(f"{args.scene}, {args.presses} presses{', perfect arm' if args.perfect_arm else ''}: error mean "
              f"{e.mean() / MM:+.3f} mm, RMS {np.sqrt(np.mean(e ** 2)) / MM:.3f} mm, max {np.abs(e).max() / MM:.3f} "
              f"(mean reported sd {sd / MM:.3f}) over {len(e)} seeds; "
              f"{sum(r.get('missed', 0) for r in rows)} presses found no face")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
