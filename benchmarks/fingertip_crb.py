"""What limits the fingertip calibration's approach axis over a ring: the hover's
Cramer-Rao sd (`calibrate.fingertip.predicted_sd_legs`) for variants of its plan.

Each row changes one thing in the plan ring-lock gets (20 deg tilt at the pad corner's
standoff, points 0.7 and 1.2 of the outer radius, half the spiral each, 0.1 s dwell, the
spiral's tilt stepping 8 deg and the wrist 2 deg a pose), the pose count from the same
arm time (`poses_in`, as the planner counts). The sensor noise is what ring-lock's
localization measured (seed 1); the sticker is the nominal ring where the scene puts it
(a plan's view: no truth but the sticker's place, which a localization finds to 0.1 mm).
The bound covers the hover alone: the fit's tilt comes out better (the passes pin the
gains), its approach axis the same (0.026 mm reported, 0.025 here).

Run: ``python -m benchmarks.fingertip_crb [--scene ring-lock]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from magsticker.calibrate.fingertip import corner_standoff, hover_rotations, poses_in, predicted_sd_legs
from magsticker.localize.model.field import StickerFieldModel
from magsticker.spec.scene import load_scene
from magsticker.units import DEG, MM, UT

#: the noise ring-lock's localization measured (seed 1), T per axis
SIGMA = np.array([1.7, 1.5, 3.1]) * UT
#: arm time the plan had for the hover (ring-lock, seed 1), s
DURATION = 50.8
#: the plan ring-lock gets: tilt (deg), the points' laterals (outer radii), the first
#: point's share of the poses, dwell (s), the spiral's steps (deg)
BASE = {"tilt": 20.0, "laterals": (0.7, 1.2), "share": 0.5, "dwell": 0.1, "steps": (8.0, 2.0),
        "standoff": None, "noise": 1.0, "known": (), "arm": 0.1 * MM}

VARIANTS = [
    ("the plan (0.7 / 1.2, half each)", {}),
    ("  known gains (symmetric part)", {"known": ("gains",)}),
    ("  known hand field", {"known": ("hand",)}),
    ("  known gains and hand field", {"known": ("gains", "hand")}),
    ("  known field error at the points", {"known": ("local",)}),
    ("  arm repeatability halved", {"arm": 0.05 * MM}),
    ("  sensor noise x0.71 (OSR 1: 7.6 ms, fits 100 Hz)", {"noise": 0.71}),
    ("  sensor noise x0.5", {"noise": 0.5}),
    ("  sensor noise-free", {"noise": 0.03}),
    ("one point 0.7", {"laterals": (0.7,), "share": 1.0}),
    ("one point 1.2", {"laterals": (1.2,), "share": 1.0}),
    ("2/3 of the poses at 0.7", {"share": 2 / 3}),
    ("3/4 at 0.7", {"share": 0.75}),
    ("points 0.6 / 1.2", {"laterals": (0.6, 1.2)}),
    ("points 0.8 / 1.2", {"laterals": (0.8, 1.2)}),
    ("points 0.7 / 1.4", {"laterals": (0.7, 1.4)}),
    ("tilt 15 deg (standoff 3.6 mm)", {"tilt": 15.0}),
    ("tilt 25 deg (5.4 mm)", {"tilt": 25.0}),
    ("tilt 30 deg (6.2 mm)", {"tilt": 30.0}),
    ("dwell 0.05 s", {"dwell": 0.05}),
    ("dwell 0.07 s", {"dwell": 0.07}),
    ("dwell 0.15 s", {"dwell": 0.15}),
    ("dwell 0.2 s", {"dwell": 0.2}),
    ("spiral steps 4 / 1 deg (more, smaller turns)", {"steps": (4.0, 1.0)}),
    ("spiral steps 8 / 4 deg", {"steps": (8.0, 4.0)}),
    ("spiral steps 12 / 3 deg", {"steps": (12.0, 3.0)}),
    ("spiral steps 20 / 4 deg", {"steps": (20.0, 4.0)}),
    ("pad 2.5 mm above the face at 20 deg (corner would touch)", {"standoff": 2.5 * MM}),
    ("pad 2.5 mm above the face at 30 deg (corner would touch)", {"tilt": 30.0, "standoff": 2.5 * MM}),
    ("twice the arm time (about 100 s of hover)", {"duration": 2 * DURATION}),
]


def predict(scene_name: str = "ring-lock", depth: float = 2 * MM, duration: float = DURATION, **change) -> dict:
    """The hover's predicted offset and tilt sds for the base plan with ``change``."""
    o = {**BASE, **change}
    spec = load_scene(scene_name).sticker()
    u, _, n = spec.frame.T
    tilt = o["tilt"] * DEG
    standoff = corner_standoff(tilt, depth) if o["standoff"] is None else o["standoff"]
    rots = hover_rotations(spec, n_poses=600, tilt_deg=o["tilt"], azimuth_step_deg=o["steps"][0],
                           yaw_step_deg=o["steps"][1])
    rots = rots[:poses_in(rots, duration, o["dwell"])]
    cut = int(round(len(rots) * o["share"])) if len(o["laterals"]) > 1 else len(rots)
    parts = [rots[:cut], rots[cut:]][:len(o["laterals"])]
    points = [spec.center + n * (standoff + depth) + u * lat * spec.extent for lat in o["laterals"]]
    samples = max(1, int(round(o["dwell"] * 100)))
    sd, tilt_sd = predicted_sd_legs(StickerFieldModel(spec), spec, spec.center, list(zip(points, parts)),
                                    SIGMA * o["noise"], samples, arm_repeatability=o["arm"], known=o["known"])
    return {"poses": [len(p) for p in parts], "standoff": standoff, "offset_sd": sd, "tilt_sd": tilt_sd}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="ring-lock")
    args = ap.parse_args(argv)
    print("| variant | poses | predicted sd offset u / v / n (mm) | tilt x / y / z (deg) |")
    print("|---|---|---|---|")
    for name, change in VARIANTS:
        r = predict(args.scene, **change)
        off = " / ".join(f"{x / MM:.4f}" for x in r["offset_sd"])
        tilt = " / ".join(f"{x / DEG:.2f}" for x in r["tilt_sd"])
        print(f"| {name} | {' + '.join(map(str, r['poses']))} | {off} | {tilt} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
