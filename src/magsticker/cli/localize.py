"""``magsticker localize SCENE --method M``: localization trials in the fast simulated world."""

from __future__ import annotations

import argparse

from .console import COUNT, SEED, check_output_file, progress, write_json


def register(sub: argparse._SubParsersAction) -> None:
    loc = sub.add_parser("localize", help="localization trials in the fast simulated world")
    loc.add_argument("scene")
    loc.add_argument("--method", required=True,
                     help="scan-1d, scan-2d, gauss-1d, gauss-2d, gauss-3d, gauss-3d-code (the authors' scripts: "
                          "R = 7.5 mm on the approach axis), model")
    loc.add_argument("--trials", type=COUNT, default=10)
    loc.add_argument("--seed", type=SEED, default=None, help="trial seed (default: the scene's seed)")
    loc.add_argument("--start", choices=("constant", "random"), default=None)
    loc.add_argument("--json", metavar="FILE", help="write the results here (refused if it exists, unless --force)")
    loc.add_argument("--force", action="store_true", help="replace an existing --json file")
    loc.add_argument("--fingertip", metavar="FILE",
                     help="a fingertip calibration to apply (magsticker calibrate fingertip)")
    loc.add_argument("--sticker-model", metavar="FILE",
                     help="a registered sticker (magsticker register) for --method model")
    loc.set_defaults(func=cmd_localize)


def cmd_localize(args: argparse.Namespace) -> int:
    from ..localize import methods
    from ..localize.report import print_summary
    from ..sim.trials import run_trials
    from ..spec.scene import load_scene

    check_output_file(args.json, "--json", args.force)
    scene = load_scene(args.scene)
    kw = {}
    if args.fingertip:
        from ..calibrate.fingertip import FingertipCalibration

        kw["geometry"] = FingertipCalibration.load(args.fingertip).geometry()
    if args.sticker_model:
        from ..calibrate.sticker import RegisteredSticker

        kw["registered"] = RegisteredSticker.load(args.sticker_model)
    method = methods.make(args.method, **kw)
    prog, cb = progress(f"{args.method} on {scene.name}")
    with prog:
        result = run_trials(scene, method, trials=args.trials, seed=args.seed, mode=args.start, progress=cb)
    print_summary(result)
    if args.json:
        write_json(args.json, result)
    return 0
