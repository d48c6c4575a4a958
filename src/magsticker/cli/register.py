"""``magsticker register NAME SCENE`` and ``magsticker identify SCENE`` (issue 8)."""

from __future__ import annotations

import numpy as np


def register(sub) -> None:
    reg = sub.add_parser("register", help="register a sticker: fit its personal model into a catalog")
    reg.add_argument("name", help="the sticker's catalog name")
    reg.add_argument("scene", help="scene file or shipped scene (simulated here); its first sticker, or --sticker")
    reg.add_argument("--catalog", default="stickers", help="catalog folder (one NAME.json per sticker)")
    reg.add_argument("--sticker", default=None, help="which sticker of the scene (default: the first)")
    reg.add_argument("--fingertip", metavar="FILE", help="a fingertip calibration to apply")
    reg.add_argument("--force", action="store_true", help="replace a better existing registration")
    reg.add_argument("--seed", type=int, default=0, help="trial seed of the simulated run")
    reg.add_argument("--no-touch", action="store_true",
                     help="do not press the pad onto a disc's face (its height then is the field's guess)")
    reg.set_defaults(func=cmd_register)

    idf = sub.add_parser("identify", help="which registered sticker is this, from ordinary model localizations")
    idf.add_argument("scene")
    idf.add_argument("--catalog", default="stickers", help="catalog folder")
    idf.add_argument("--sticker", default=None, help="which sticker of the scene (default: the first)")
    idf.add_argument("--fingertip", metavar="FILE", help="a fingertip calibration to apply")
    idf.add_argument("--trials", type=int, default=5, help="localizations from random starts, each identified")
    idf.add_argument("--seed", type=int, default=None, help="trial seed (default: the scene's seed)")
    idf.set_defaults(func=cmd_identify)


def _geometry(path):
    if not path:
        return None
    from ..calibrate.fingertip import FingertipCalibration

    return FingertipCalibration.load(path).geometry()


def cmd_register(args) -> int:
    from ..calibrate.catalog import Catalog, check_name
    from ..calibrate.sticker import register_sticker
    from ..robots.pose import Pose, facing_rotation
    from ..sim.fast_world import FastWorld
    from ..spec.scene import load_scene
    from ..spec.sticker import user_view
    from ..units import MM
    from .main import _progress

    check_name(args.name)
    scene = load_scene(args.scene)
    spec = scene.sticker(args.sticker)
    start = Pose(spec.center + spec.frame @ np.array([3.0, -2.0, 10.0]) * MM, facing_rotation(spec.normal))
    world = FastWorld(scene, trial_seed=args.seed, start=start)
    prog, cb = _progress(f"registering {args.name}")
    with prog:
        reg = register_sticker(world.arm, world.magnetometer, args.name, user_view(spec),
                               geometry=_geometry(args.fingertip), progress=cb,
                               touch=False if args.no_touch else None)
    print(f"sticker {reg.name!r}: {reg.describe()}, model {reg.model!r}")
    print(f"remanence {reg.remanence * 1e6:.0f} +- {reg.remanence_sd * 1e6:.1f} uT; slices from the face inward "
          f"{np.round(reg.layers, 3).tolist()} (sd {np.round(reg.layers_sd, 3).tolist()})")
    print("held-out residual RMS (uT): " + ", ".join(f"{k} {v * 1e6:.3f}" for k, v in reg.heldout_rms.items()))
    print(f"residual {reg.residual_rms * 1e6:.2f} uT RMS of {reg.signal_rms * 1e6:.1f} uT signal; "
          f"{reg.motion_time:.1f} s of arm motion")
    if reg.seen_remanence is not None:
        print(f"strength an ordinary localization sees: {reg.seen_remanence * 1e6:.0f} +- "
              f"{reg.seen_remanence_sd * 1e6:.0f} uT (identification's prior)")
    print("face: " + (f"touched, its height held within {reg.face_sd / MM:.3f} mm (sd)" if reg.face_sd is not None
                      else "not touched (the field's guess of it)"))
    truth = world.stickers[spec.name]
    slices = [m.polarization / truth.remanence for m in truth.magnets.magnets if hasattr(m, "polarization")]
    print(f"simulation truth: remanence {truth.remanence * 1e6:.0f} uT, slices from the face inward "
          f"{np.round(slices, 3).tolist()} and {len(truth.magnets.magnets) - len(slices)} clumps")
    print(f"wrote {Catalog(args.catalog).add(reg, force=args.force)}")
    return 0


def cmd_identify(args) -> int:
    from ..calibrate.catalog import Catalog
    from ..calibrate.identify import identify_sticker
    from ..errors import CalibrationError
    from ..robots.pose import Pose, facing_rotation
    from ..sim.fast_world import FastWorld
    from ..sim.trials import start_offsets
    from ..spec.scene import load_scene
    from ..spec.sticker import user_view
    from .main import _progress

    scene = load_scene(args.scene)
    spec = scene.sticker(args.sticker)
    entries = Catalog(args.catalog).all()
    if not entries:
        raise CalibrationError(f"{args.catalog}: no registered stickers (magsticker register NAME SCENE "
                               f"--catalog {args.catalog})")
    geo = _geometry(args.fingertip)
    seed = scene.seed if args.seed is None else args.seed
    offsets = start_offsets(scene, args.trials, seed, "random")
    prog, cb = _progress(f"identify on {scene.name}")
    answers = []
    with prog:
        for i, off in enumerate(offsets):
            start = Pose(spec.center + spec.frame @ off, facing_rotation(spec.normal))
            w = FastWorld(scene, trial_seed=seed * 100_003 + i, start=start)
            answers.append(identify_sticker(w.arm, w.magnetometer, user_view(spec), entries, geometry=geo).answer)
            cb(i + 1, len(offsets))
    for i, a in enumerate(answers):
        extra = f" ({a.reason})" if a.reason else ""
        print(f"trial {i}: {a.label()}, confidence {a.confidence:.3f}, goodness-of-fit likelihood ratio "
              f"{a.lr:.1f}{extra}")
    return 0
