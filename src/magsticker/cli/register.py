"""``magsticker register NAME SCENE``: one denser scan fits a sticker's personal model
into a catalog (one versioned file per sticker)."""

from __future__ import annotations

import argparse

import numpy as np

from .console import SEED, check_output_file, fingertip_geometry
from .live import add_live_options, on_rig, plan_live, refuse_live_options_without_rig
from .view_options import add_view_options, check_view_options, viewed


def register(sub: argparse._SubParsersAction) -> None:
    reg = sub.add_parser("register", help="register a sticker: fit its personal model into a catalog")
    reg.add_argument("name", help="the sticker's catalog name")
    reg.add_argument("scene", help="scene file or shipped scene (simulated here); its first sticker, or --sticker")
    reg.add_argument("--catalog", default="stickers", help="catalog folder (one NAME.json per sticker)")
    reg.add_argument("--sticker", default=None, help="which sticker of the scene (default: the first)")
    reg.add_argument("--fingertip", metavar="FILE", help="a fingertip calibration to apply")
    reg.add_argument("--force", action="store_true", help="replace an existing registration of that name")
    reg.add_argument("--seed", type=SEED, default=0, help="trial seed of the simulated run")
    reg.add_argument("--no-touch", action="store_true",
                     help="do not press the pad onto a disc's face (its height then is the field's guess)")
    add_live_options(reg)
    add_view_options(reg)
    reg.set_defaults(func=cmd_register)


def cmd_register(args: argparse.Namespace) -> int:
    from ..calibrate.catalog import Catalog, check_name
    from ..calibrate.sticker import register_sticker
    from ..robots.pose import Pose, facing_rotation
    from ..sim.fast_world import FastWorld
    from ..spec.scene import load_scene
    from ..spec.sticker import user_view
    from ..units import MM
    from .console import progress

    check_name(args.name)
    check_output_file(Catalog(args.catalog).path(args.name), f"catalog entry {args.name!r}:", args.force)
    check_view_options(args)
    touch = False if args.no_touch else None
    if args.rig:
        plan = plan_live(args, ["then a localization and a denser raster over the sticker"
                                + ("" if args.no_touch else "; a disc's face is pressed four times, under 5 N")])
        if plan is None:
            return 0
        geometry = plan.geometry(args.fingertip)
        prog, cb = progress(f"registering {args.name}")
        sticker = user_view(plan.sticker)
        with on_rig(plan) as (arm, mag), viewed(args, "register", arm, mag, sticker) as (arm, mag, view), prog:
            reg = register_sticker(arm, mag, args.name, sticker, geometry=geometry, progress=cb, touch=touch)
            _view_registration(view, reg)
        _print_registration(reg)
        print(f"wrote {Catalog(args.catalog).add(reg, force=args.force)}")
        return 0
    refuse_live_options_without_rig(args)
    scene = load_scene(args.scene)
    spec = scene.sticker(args.sticker)
    start = Pose(spec.center + spec.frame @ np.array([3.0, -2.0, 10.0]) * MM, facing_rotation(spec.normal))
    world = FastWorld(scene, trial_seed=args.seed, start=start)
    prog, cb = progress(f"registering {args.name}")
    with viewed(args, "register", world.arm, world.magnetometer, user_view(spec),
                world.sticker_truth_in_arm_frame(spec.name)) as (arm, mag, view), prog:
        reg = register_sticker(arm, mag, args.name, user_view(spec), geometry=fingertip_geometry(args.fingertip),
                               progress=cb, touch=touch)
        _view_registration(view, reg)
    _print_registration(reg)
    truth = world.stickers[spec.name]
    slices = [m.polarization / truth.remanence for m in truth.magnets.magnets if hasattr(m, "polarization")]
    print(f"simulation truth: remanence {truth.remanence * 1e6:.0f} uT, slices from the face inward "
          f"{np.round(slices, 3).tolist()} and {len(truth.magnets.magnets) - len(slices)} clumps")
    print(f"wrote {Catalog(args.catalog).add(reg, force=args.force)}")
    return 0


def _view_registration(view, reg) -> None:
    if view is not None:
        view.log_phase(f"registered {reg.name!r}: remanence {reg.remanence * 1e6:.0f} uT, residual "
                       f"{reg.residual_rms * 1e6:.2f} uT RMS")


def _print_registration(reg) -> None:
    from ..units import MM

    print(f"sticker {reg.name!r}: {reg.describe()}, model {reg.model!r}")
    print(f"remanence {reg.remanence * 1e6:.0f} +- {reg.remanence_sd * 1e6:.1f} uT; slices from the face inward "
          f"{np.round(reg.layers, 3).tolist()} (sd {np.round(reg.layers_sd, 3).tolist()})")
    print("held-out residual RMS (uT): " + ", ".join(f"{k} {v * 1e6:.3f}" for k, v in reg.heldout_rms.items()))
    print(f"residual {reg.residual_rms * 1e6:.2f} uT RMS of {reg.signal_rms * 1e6:.1f} uT signal; "
          f"{reg.motion_time:.1f} s of arm motion")
    if reg.seen_remanence is not None:
        sd = "?" if reg.seen_remanence_sd is None else f"{reg.seen_remanence_sd * 1e6:.0f}"
        print(f"strength an ordinary localization sees: {reg.seen_remanence * 1e6:.0f} +- {sd} uT "
              "(identification's prior)")
    print("face: " + (f"touched, its height held within {reg.face_sd / MM:.3f} mm (sd)" if reg.face_sd is not None
                      else "not touched (the field's guess of it)"))
