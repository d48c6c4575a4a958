"""``magsticker calibrate fingertip SCENE``: where the chip really sits (issue 8)."""

from __future__ import annotations

import numpy as np


def register(sub) -> None:
    cal = sub.add_parser("calibrate", help="calibrations a user does once (fingertip)")
    csub = cal.add_subparsers(dest="calibrate_command", required=True)
    ft = csub.add_parser("fingertip", help="measure the chip's offset and tilt in the fingertip")
    ft.add_argument("scene", help="scene file or shipped scene (simulated here)")
    ft.add_argument("--out", default="fingertip.json", help="calibration file to write")
    ft.add_argument("--force", action="store_true", help="replace a better existing calibration")
    ft.add_argument("--seed", type=int, default=0, help="trial seed of the simulated run")
    ft.add_argument("--time", type=float, default=None, metavar="S",
                    help="arm time the calibration may take, s (default 58: the 60 s target; over a ring, "
                         "110 lets the hover's 200 poses finish, about 79 s, and takes the approach "
                         "axis' sd from 0.024 to 0.017 mm)")
    ft.add_argument("--hover-settings", choices=("quiet", "streamed"), default="quiet",
                    help="chip settings of the still hover: the quietest its rate allows, switched "
                         "back afterwards (default), or as it streams")
    ft.set_defaults(func=cmd_fingertip)


def cmd_fingertip(args) -> int:
    from ..calibrate.fingertip import calibrate_fingertip
    from ..sim.fast_world import FastWorld
    from ..sim.fingertip_truth import true_fingertip
    from ..spec.scene import load_scene
    from ..spec.sticker import user_view
    from ..units import DEG, MM
    from .main import _progress

    scene = load_scene(args.scene)
    world = FastWorld(scene, trial_seed=args.seed)
    spec = scene.sticker()
    world.arm.move_to(spec.center + spec.normal * 0.01)
    prog, cb = _progress("fingertip calibration")
    with prog:
        budget = {} if args.time is None else {"time_budget": args.time}
        cal = calibrate_fingertip(world.arm, world.magnetometer, user_view(spec), progress=cb,
                                  hover_settings=None if args.hover_settings == "streamed" else "quiet", **budget)
    print(f"chip offset in the pad frame: {np.round(cal.offset / MM, 3).tolist()} mm "
          f"(sd {np.round(cal.offset_sd / MM, 3).tolist()})")
    print(f"chip tilt (rotation vector): {np.round(cal.tilt / DEG, 2).tolist()} deg "
          f"(sd {np.round(cal.tilt_sd / DEG, 2).tolist()})")
    print(f"residual {cal.residual_rms * 1e6:.2f} uT RMS; {cal.motion_time:.1f} s of arm motion; "
          f"hover at {cal.hover_settings}")
    off, tilt = true_fingertip(world)
    print(f"simulation truth: offset {np.round(off / MM, 3).tolist()} mm, tilt {np.round(tilt / DEG, 2).tolist()} deg")
    p = cal.save(args.out, force=args.force)
    print(f"wrote {p}")
    return 0
