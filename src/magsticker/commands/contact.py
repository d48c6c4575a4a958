"""``magsticker contact``: the paper's Figure 3 (minimum-contact grasps vs the 20 N grasp)."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("contact", help="the paper's Figure 3: minimum-contact grasps vs the 20 N grasp")
    p.add_argument("--out", default=None, help="directory for fig3.png")
    p.add_argument("--json", metavar="FILE")
    p.add_argument("--trials", type=int, default=3)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--detector", default="step", help="step (the paper's), threshold (the authors' code), slope (ours)")
    p.set_defaults(func=cmd_contact)


def cmd_contact(args) -> int:
    from ..bench import contact_fig3
    from ..cli import _progress, _write_json
    from ..errors import ConfigError

    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1; instead received {args.trials}")
    prog, cb = _progress("Figure 3 grasps")
    with prog:
        r = contact_fig3.run(trials=args.trials, seed=args.seed, detector=args.detector, out=args.out,
                             progress=cb)
    print(contact_fig3.markdown(r))
    if args.out:
        print(f"wrote {r['figure']}")
    if args.json:
        _write_json(args.json, r)
    return 0
