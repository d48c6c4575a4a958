"""Fingertip calibration benchmark: the chip's offset and tilt recovered on many
trial seeds, scored against the simulation's truth.

Each run is what ``magsticker calibrate fingertip SCENE --seed N`` does: a `FastWorld` of
the scene with trial seed N (noise, the arm's repeatability, latency jitter; the fingertip
as built is the scene's, the same in every run), the pad 10 mm above the sticker, then
`calibrate_fingertip`; scoring reads `true_fingertip` (the estimator never does). Targets:
every offset axis within 0.05 mm, every tilt component within 0.3 deg, under 60 s of arm
motion.

Run: ``python -m benchmarks.fingertip --seeds 0-9 --scenes paper-disc ring-lock rect-drawer``
(``--hover-settings streamed`` keeps the scene's chip settings for the hover instead of the
quietest at its rate; ``--rig-plan full|swung`` the hover a rig runs, the wrist's swing
bounded and the tilt's direction round the full circle or swung on the base's side;
``--time S`` the arm time; ``--jobs 2`` runs two seeds at a time).
"""

from __future__ import annotations

import argparse
from functools import partial

import numpy as np

from magsticker.calibrate.fingertip import OFFSET_TARGET, TILT_TARGET, calibrate_fingertip
from magsticker.errors import CalibrationError
from magsticker.executor import run_units
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.fingertip_truth import true_fingertip
from magsticker.spec.scene import load_scene
from magsticker.spec.sticker import user_view
from magsticker.units import DEG, MM

MOTION_TARGET = 60.0


def seed_range(text: str) -> list[int]:
    """'0-9' or '3' or '1,4,7' -> list of seeds."""
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out.extend(range(int(a), int(b) + 1) if b else [int(a)])
    return out


def run_one(scene, seed: int, hover_settings="quiet", rig_plan: str | None = None,
            time_budget: float | None = None, azimuth_span: float | None = None) -> dict:
    """One calibration of ``scene`` with trial seed ``seed``, scored (``hover_settings``:
    see `calibrate_fingertip`; ``rig_plan``: None, or the rig's hover, "full" or "swung";
    ``time_budget``: s, None for the default; ``azimuth_span``: deg, the swung plan's span if
    not `RIG_AZIMUTH_SPAN`)."""
    from magsticker.calibrate.fingertip.plan import RIG_AZIMUTH_SPAN, RIG_YAW_SPAN

    world = FastWorld(scene, trial_seed=seed)
    spec = scene.sticker()
    world.arm.move_to(spec.center + spec.normal * 0.01)
    off, tilt = true_fingertip(world)
    try:
        kw: dict = {} if time_budget is None else {"time_budget": time_budget}
        if rig_plan is not None:
            span = (azimuth_span or RIG_AZIMUTH_SPAN) if rig_plan == "swung" else None
            kw.update(yaw_span_deg=RIG_YAW_SPAN, azimuth_span_deg=span)
        cal = calibrate_fingertip(world.arm, world.magnetometer, user_view(spec), hover_settings=hover_settings, **kw)
    except CalibrationError as e:
        return {"seed": seed, "refused": str(e)}
    return {"seed": seed, "offset_err": cal.offset - off, "tilt_err": cal.tilt - tilt, "offset_sd": cal.offset_sd,
            "tilt_sd": cal.tilt_sd, "motion": cal.motion_time}


def summary(rows: list[dict]) -> dict:
    ok = [r for r in rows if "refused" not in r]
    if not ok:
        return {"runs": len(rows), "refused": len(rows)}
    oe = np.array([r["offset_err"] for r in ok])
    te = np.array([r["tilt_err"] for r in ok])
    return {"runs": len(rows), "refused": len(rows) - len(ok),
            "offset_max": np.max(np.abs(oe), axis=0), "offset_rms": np.sqrt(np.mean(oe**2, axis=0)),
            "offset_within": int(np.sum(np.all(np.abs(oe) <= OFFSET_TARGET, axis=1))),
            "tilt_max": np.max(np.abs(te), axis=0), "tilt_rms": np.sqrt(np.mean(te**2, axis=0)),
            "tilt_within": int(np.sum(np.all(np.abs(te) <= TILT_TARGET, axis=1))),
            "offset_sd": np.mean([r["offset_sd"] for r in ok], axis=0),
            "tilt_sd": np.mean([r["tilt_sd"] for r in ok], axis=0),
            "motion_max": max(r["motion"] for r in ok)}


def _fmt(v, scale, digits):
    return " / ".join(f"{x / scale:.{digits}f}" for x in v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-9", help="trial seeds: '0-9', '10-19', '1,4'")
    ap.add_argument("--scenes", nargs="+", default=["paper-disc", "ring-lock", "rect-drawer"])
    ap.add_argument("--hover-settings", choices=("quiet", "streamed"), default="quiet",
                    help="the chip settings of the still hover: the quietest at the rate (default) or the scene's")
    ap.add_argument("--rig-plan", choices=("full", "swung"), default=None,
                    help="the hover a rig runs: tilt directions round the full circle, or swung on the base's side")
    ap.add_argument("--time", type=float, default=None, help="arm time of each calibration, s")
    ap.add_argument("--azimuth-span", type=float, default=None, help="with --rig-plan swung: the span, deg")
    ap.add_argument("--jobs", type=int, default=1, help="seeds run at a time (processes)")
    ap.add_argument("--ray", default=None, metavar="ADDRESS", help="run on Ray: 'auto' (a local Ray) or a cluster")
    args = ap.parse_args(argv)
    seeds = seed_range(args.seeds)
    hover = None if args.hover_settings == "streamed" else "quiet"
    print("| scene | max abs. offset error u / v / n (mm) | RMS | runs within 0.05 mm on every axis "
          "| max abs. tilt error x / y / z (deg) | runs within 0.3 deg | mean reported sd offset (mm) / tilt (deg) "
          "| arm motion (max) |")
    print("|---|---|---|---|---|---|---|---|")
    for name in args.scenes:
        scene = load_scene(name)
        rows = []
        one = partial(run_one, scene, hover_settings=hover, rig_plan=args.rig_plan, time_budget=args.time,
                      azimuth_span=args.azimuth_span)
        for seed, r in zip(seeds, run_units(one, seeds, jobs=args.jobs, chunksize=1, ray=args.ray), strict=True):
            rows.append(r)
            if "refused" in r:
                print(f"  {name} seed {seed}: refused: {r['refused']}", flush=True)
            else:
                print(f"  {name} seed {seed}: offset error {_fmt(r['offset_err'], MM, 3)} mm "
                      f"(sd {_fmt(r['offset_sd'], MM, 3)}), tilt error {_fmt(r['tilt_err'], DEG, 2)} deg "
                      f"(sd {_fmt(r['tilt_sd'], DEG, 2)}), {r['motion']:.1f} s", flush=True)
        s = summary(rows)
        if "offset_max" not in s:
            print(f"| {name} | all {s['runs']} refused | | | | | | |")
            continue
        n = s["runs"]
        print(f"| {name} | {_fmt(s['offset_max'], MM, 3)} | {_fmt(s['offset_rms'], MM, 3)} "
              f"| {s['offset_within']} of {n} | {_fmt(s['tilt_max'], DEG, 2)} | {s['tilt_within']} of {n} "
              f"| {_fmt(s['offset_sd'], MM, 3)} / {_fmt(s['tilt_sd'], DEG, 2)} | {s['motion_max']:.1f} s |"
              + (f" ({s['refused']} refused)" if s["refused"] else ""), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
