"""``magsticker contact``: the paper's Figure 3 (minimum-contact grasps vs the 20 N grasp), or
with ``--rig`` the same comparison on the object in a real rig's hand (`contact_live`)."""

from __future__ import annotations

import argparse

from .console import COUNT, SEED, check_output_dir, check_output_file, population_rigs, progress, write_json
from .contact_live import add_contact_rig_options, cmd_contact_live, refuse_rig_options_in_simulation
from .view_options import add_view_options, check_view_options, said_where, view_target


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("contact", help="the paper's Figure 3: minimum-contact grasps vs the 20 N grasp")
    p.add_argument("--out", metavar="DIR", default=None, help="directory for fig3.png")
    p.add_argument("--json", metavar="FILE", help="write the results here (refused if it exists, unless --force)")
    p.add_argument("--force", action="store_true", help="replace existing output files")
    p.add_argument("--trials", type=COUNT, default=3)
    p.add_argument("--seed", type=SEED, default=None,
                   help="the rig's truth and placement seed (default 1); with --rigs use --rig-seed")
    # Our pinch stop is the default: with objects off the grasp centre (they always are, by
    # millimetres) it holds all three objects on every trial, the paper's step rule none of
    # the rigid ones (it stops at the first finger's touch, before the pinch;
    # docs/notes/2026-12-16-grasp-fitted-kink-and-long-plan.md).
    p.add_argument("--detector", default="pinch", choices=("pinch", "step", "threshold", "kink", "slope"),
                   help="pinch (ours, default: first contact, then the pinch, then the grip of --grip-n "
                        "read from the sticker's own compression), step (the paper's), threshold (the "
                        "authors' code), kink, slope")
    p.add_argument("--grip-n", type=float, default=None,
                   help="pinch: stop at this grip past the pinch, N, calibrated by the grasp itself "
                        "(default 3; 0: a fixed 4 uT rise of Bz, a different force on every sticker)")
    p.add_argument("--placement-mm", type=float, default=None,
                   help="objects stand off the grasp centre uniform in +- this, mm, seeded per trial "
                        "(default 1.75 mm; 0: centred)")
    p.add_argument("--jobs", type=COUNT, default=1,
                   help="grasp pairs to run at once in separate processes (the result is the same; "
                        "each object and trial takes 10 to 30 s of one core)")
    p.add_argument("--rigs", type=COUNT, default=None, metavar="N",
                   help="run on N simulated rigs (truth seeds S..S+N-1, each its own sticker), --trials "
                        "per object on each, and report median, 90th-percentile and worst rig (default: "
                        "the one rig of --seed)")
    p.add_argument("--rig-seed", type=SEED, default=None, metavar="S",
                   help="first rig seed with --rigs (default 1000: seeds from 1000 on are for reporting, "
                        "below for tuning)")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="run the grasp pairs on Ray: 'auto' starts a local one, else a running cluster's "
                        "address (pip install 'magsticker[cluster]'); the same results as --jobs")
    p.add_argument("--lead", action="store_true",
                   help="lead with the sensing finger: the arm carries the hand at half the closing "
                        "speed so the bare finger stands still (pinch, kink, slope, threshold; "
                        "contact.minimum_contact)")
    add_contact_rig_options(p)
    add_view_options(p)
    p.set_defaults(func=cmd_contact)


def cmd_contact(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..repro import fig3 as contact_fig3

    check_output_file(args.json, "--json", args.force)
    if args.rig:
        return cmd_contact_live(args)
    refuse_rig_options_in_simulation(args)
    if args.lead and args.detector == "step":
        raise ConfigError("--lead needs a continuous detector (pinch, kink, slope, threshold), not step")

    from ..sim.grasp_world import PLACEMENT_HALF_WIDTH
    from ..units import MM
    from ..views.closing import PANELS

    out = check_output_dir(args.out, "--out")
    if out is not None:
        check_output_file(out / "fig3.png", "--out", args.force)
    check_output_file(args.json, "--json", args.force)
    check_view_options(args)
    placement = PLACEMENT_HALF_WIDTH if args.placement_mm is None else args.placement_mm * MM
    if not 0 <= placement < 0.02:
        raise ConfigError(f"--placement-mm must be in [0, 20); instead received {args.placement_mm}")
    grip = contact_fig3.GRIP_FORCE if args.grip_n is None else args.grip_n
    if not 0 <= grip <= 20:
        raise ConfigError(f"--grip-n must be in [0, 20] N (0: the fixed Bz rise); instead received {args.grip_n}")
    rigs = population_rigs(args)
    if rigs is not None:
        return _contact_population(args, rigs, placement, grip if grip > 0 else None)
    prog, cb = progress("Figure 3 grasps")
    with prog:
        r = contact_fig3.run(trials=args.trials, seed=1 if args.seed is None else args.seed,
                             detector=args.detector, out=args.out, progress=cb, placement=placement,
                             jobs=args.jobs, lead=args.lead, grip_force=grip if grip > 0 else None,
                             view=view_target(args, "contact", PANELS), ray=args.ray)
    print(contact_fig3.markdown(r))
    said_where(args, f"the first grasp ({next(iter(r['objects']))}, trial 1)")
    if args.out:
        print(f"wrote {r['figure']}")
    if args.json:
        write_json(args.json, r)
    return 0


def _contact_population(args: argparse.Namespace, rigs: list[int], placement: float, grip: float | None) -> int:
    """Figure 3's grasps on every rig of ``rigs``: the population's table, and with ``--json``
    its summary and every grasp's row."""
    from ..errors import ConfigError
    from ..repro import fig3, fig3_population
    from ..units import MM

    for flag, given in (("--seed", args.seed is not None), ("--out", args.out is not None),
                        ("--view/--rrd", args.view or args.rrd is not None)):
        if given:
            raise ConfigError(f"{flag} is for one rig; with --rigs the rigs are --rig-seed S..S+N-1 "
                              "and the results go to --json")
    closing = fig3.default_closing(args.detector, placement, args.lead, grip)
    prog, cb = progress(f"Figure 3 grasps, {len(rigs)} rigs")
    with prog:
        rows = fig3_population.run_rigs(rigs, closing, args.trials, placement=placement, jobs=args.jobs,
                                        ray=args.ray, progress=cb)
    summary = fig3_population.population(rows)
    print(fig3_population.markdown(summary))
    if args.json:
        write_json(args.json, {"summary": summary, "detector": args.detector, "lead": bool(args.lead),
                               "grip_force_N": grip, "placement_half_width_mm": placement / MM,
                               "trials": args.trials, "rows": [r.to_json() for r in rows]})
    return 0
