"""``magsticker identify SCENE``: which registered sticker this is, or unknown, from
ordinary model localizations."""

from __future__ import annotations

import argparse

from ..calibrate.identify import LR_MAX, Identification
from .console import COUNT, SEED, fingertip_geometry
from .live import add_live_options, on_rig, plan_live, refuse_live_options_without_rig
from .view_options import add_view_options, check_view_options, viewed


def register(sub: argparse._SubParsersAction) -> None:
    idf = sub.add_parser("identify", help="which registered sticker is this, from ordinary model localizations")
    idf.add_argument("scene", help="scene file or shipped scene (simulated); with --rig, the sticker's "
                                    "description (shape, size, face direction)")
    idf.add_argument("--catalog", default="stickers", help="catalog folder")
    idf.add_argument("--sticker", default=None, help="which sticker of the scene (default: the first)")
    idf.add_argument("--fingertip", metavar="FILE", help="a fingertip calibration to apply")
    idf.add_argument("--trials", type=COUNT, default=5, help="localizations from random starts, each identified")
    idf.add_argument("--seed", type=SEED, default=None, help="trial seed (default: the scene's seed)")
    add_live_options(idf)
    add_view_options(idf, force=True)
    idf.set_defaults(func=cmd_identify)


def cmd_identify(args: argparse.Namespace) -> int:
    from ..calibrate.catalog import Catalog
    from ..calibrate.identify import identify_sticker
    from ..errors import CalibrationError
    from ..robots.pose import Pose, facing_rotation
    from ..sim.fast_world import FastWorld
    from ..sim.starts import start_offsets
    from ..spec.scene import load_scene
    from ..spec.sticker import user_view
    from .console import progress

    check_view_options(args)
    entries = Catalog(args.catalog).all()
    if not entries:
        raise CalibrationError(f"{args.catalog}: no registered stickers (magsticker register NAME SCENE "
                               f"--catalog {args.catalog})")
    if args.rig:
        plan = plan_live(args, ["then an ordinary model localization (twice, if the sticker may lie upside down)"])
        if plan is None:
            return 0
        geometry = plan.geometry(args.fingertip)
        sticker = user_view(plan.sticker)
        with on_rig(plan) as (arm, mag), viewed(args, "identify", arm, mag, sticker) as (arm, mag, view):
            answer = identify_sticker(arm, mag, sticker, entries, geometry=geometry).answer
            if view is not None:
                view.log_phase(f"identify: {describe_answer(answer)}")
        print(f"catalog {args.catalog}: {', '.join(e.name for e in entries)}")
        print(describe_answer(answer))
        return 0 if answer.known else 1
    refuse_live_options_without_rig(args)
    scene = load_scene(args.scene)
    spec = scene.sticker(args.sticker)
    geo = fingertip_geometry(args.fingertip)
    seed = scene.seed if args.seed is None else args.seed
    offsets = start_offsets(scene, args.trials, seed, "random")
    prog, cb = progress(f"identify on {scene.name}")
    answers = []
    with prog:
        for i, off in enumerate(offsets):
            start = Pose(spec.center + spec.frame @ off, facing_rotation(spec.normal))
            w = FastWorld(scene, trial_seed=seed * 100_003 + i, start=start)
            # with --view / --rrd the first trial is drawn (each trial is a new world, its clock from 0)
            shown = args if i == 0 else None
            with viewed(shown, "identify", w.arm, w.magnetometer, user_view(spec),
                        w.sticker_truth_in_arm_frame(spec.name)) as (arm, mag, view):
                answers.append(identify_sticker(arm, mag, user_view(spec), entries, geometry=geo).answer)
                if view is not None:
                    view.log_phase(f"identify: {describe_answer(answers[-1])}")
            cb(i + 1, len(offsets))
    print(f"catalog {args.catalog}: {', '.join(e.name for e in entries)}")
    for i, a in enumerate(answers):
        print(f"trial {i}: {describe_answer(a)}")
    print(f"confidence: the posterior probability among the {len(entries)} registered stickers, both ways up; "
          f"a sticker is named only if its fit also passes the goodness-of-fit test (likelihood ratio "
          f"<= {LR_MAX:g})")
    return 0


def describe_answer(a: Identification) -> str:
    """One line: the sticker and its confidence, or what 'unknown' rests on."""
    if a.known:
        return f"{a.label()}, confidence {a.confidence:.3f}, likelihood ratio {a.lr:.1f}"
    best = a.candidates[0] if a.candidates else None
    if best is None:
        return f"unknown ({a.reason})"
    way = " upside down" if best.flipped else ""
    return (f"unknown: {a.reason}; the best registered candidate, {best.name!r}{way}, had posterior "
            f"{best.probability:.3f} among the catalog, but its fit fails the goodness-of-fit test "
            f"(likelihood ratio {a.lr:.1f})")
