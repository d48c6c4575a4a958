"""``magsticker design``: which sticker for this object? A sweep of candidate discs, and the
recommended one written as a scene file ready for ``localize`` and ``register``."""

from __future__ import annotations

import argparse

from ..errors import ConfigError
from .console import COUNT, check_output_dir, number, progress
from .sweep import add_run_options

MM_ABOVE_0 = number(above=0.0)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("design", help="recommend a disc sticker for an object: its size, predicted accuracy "
                                      "and force range, written as a scene file")
    p.add_argument("--base", default="paper-disc",
                   help="the scene the sticker goes into: where it sits, the sensor, the arm (default: paper-disc)")
    size = p.add_mutually_exclusive_group(required=True)
    size.add_argument("--face-mm", type=MM_ABOVE_0, metavar="W", help="the object face's narrowest width, mm "
                                                                       "(the disc's diameter must fit)")
    size.add_argument("--max-radius-mm", type=MM_ABOVE_0, metavar="R", help="the largest disc radius, mm")
    p.add_argument("--max-thickness-mm", type=MM_ABOVE_0, default=4.0, metavar="T",
                   help="the thickest sticker the object and the grasp allow, mm (default 4)")
    p.add_argument("--force-n", type=number(0.0), default=20.0, metavar="F",
                   help="the largest pressing force to read, N (default 20)")
    p.add_argument("--standoff-mm", type=MM_ABOVE_0, default=10.0, metavar="D",
                   help="how far from the face localization starts (the gripper's clearance), mm (default 10)")
    p.add_argument("--time-s", type=MM_ABOVE_0, default=10.0, metavar="S",
                   help="arm motion allowed for one localization, s (default 10)")
    p.add_argument("--method", default="model", help="the localization method (default: model)")
    p.add_argument("--trials", type=COUNT, default=5, help="trials per rig (default 5)")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--out", metavar="DIR", help="write the sweep (results.parquet, summary.md, plots) and "
                                                    "the recommended scene, design.toml, here")
    where.add_argument("--resume", metavar="DIR", help="finish an interrupted design run in DIR")
    add_run_options(p)
    p.set_defaults(func=cmd_design)
    p.epilog = "Default: 20 rigs per candidate (rig seeds 1000-1019)."


def cmd_design(args: argparse.Namespace) -> int:
    from ..sweeps.design import DesignNeeds, candidate_spec, feasible, recommend, write_recommendation
    from ..sweeps.limits import describe_limits
    from ..sweeps.sweep import sweep
    from ..units import MM
    from .sweep import print_best

    folder = check_output_dir(args.out or args.resume, "--out" if args.out else "--resume")
    assert folder is not None
    scene_path = folder / "design.toml"
    if args.out and scene_path.exists():
        raise ConfigError(f"--out {folder}: holds a design.toml already; choose another folder")
    radius = args.max_radius_mm if args.max_radius_mm is not None else args.face_mm / 2
    needs = DesignNeeds(radius * MM, args.max_thickness_mm * MM, args.force_n, args.standoff_mm * MM, args.time_s)
    spec = candidate_spec(args.base, needs, method=args.method, rigs=args.rigs or 20,
                          rig_seed=1000 if args.rig_seed is None else args.rig_seed, trials=args.trials)
    built = feasible(spec, needs)
    if not built:
        raise ConfigError(f"no disc up to R {radius:g} mm reaches {args.force_n:g} N before half its thickness; "
                          "allow a larger face or a smaller force range")
    prog, cb = progress(f"{len(built)} candidate stickers x {spec.rigs} rigs x {spec.trials} trials")
    with prog:
        result = sweep(spec, folder, resume=bool(args.resume), jobs=args.jobs, ray=args.ray, progress=cb,
                       built=built)
    print_best(result.metrics, n=5)
    rec = recommend(result.metrics, built, needs)
    m = rec.metrics
    write_recommendation(rec, scene_path, f"{spec.base_scene().name}-design")
    print(f"recommended: disc {m.label} ({'meets every need' if rec.met else 'closest; not met: ' + rec.reason})")
    for which in ("median", "p90"):
        errs = ", ".join(f"{a} {m.error.at(which, a) or 0:.3f}" for a in ("u", "v", "n", "overall"))
        print(f"  predicted {which} rig error: {errs} mm")
    print(f"  success {m.success:.0%}, arm motion {m.arm_time:.1f} s; {describe_limits(m.limits)}")
    print(f"scene: {scene_path}")
    print(f"check it on rigs it has not seen: magsticker localize {scene_path} --method {args.method} "
          f"--trials {spec.trials} --rigs 20 --rig-seed 2000")
    return 0 if rec.met else 1
