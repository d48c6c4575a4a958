"""``magsticker characterize``: the paper's Figure 2 on the simulated force stand."""

from __future__ import annotations

import argparse

from .console import COUNT, check_output_dir, check_output_file, progress, write_json


def register(sub: argparse._SubParsersAction) -> None:
    ch = sub.add_parser("characterize", help="the paper's Figure 2 on the simulated force stand")
    ch.add_argument("--scene", default="paper-disc",
                    help="scene whose sticker and fingertip are used (default paper-disc)")
    ch.add_argument("--trials", type=COUNT, default=5, metavar="N",
                    help="force-stand runs per curve (default 5)")
    ch.add_argument("--out", metavar="DIR", default=None,
                    help="write fig2.png and fig2.json here (default: print the summary only)")
    ch.add_argument("--json", metavar="FILE", help="write the data here (refused if it exists, unless --force)")
    ch.add_argument("--force", action="store_true", help="replace existing output files")
    ch.set_defaults(func=cmd_characterize)


def cmd_characterize(args: argparse.Namespace) -> int:
    from ..repro import fig2 as characterize

    out = check_output_dir(args.out, "--out")
    if out is not None:
        for name in ("fig2.png", "fig2.json"):
            check_output_file(out / name, "--out", args.force)
    check_output_file(args.json, "--json", args.force)
    prog, cb = progress("force stand")
    with prog:
        data = characterize.run(args.scene, trials=args.trials, progress=cb)
    print(characterize.summary(data))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        characterize.plot(data, out / "fig2.png")
        print(f"wrote {out / 'fig2.png'}")
        write_json(out / "fig2.json", data)
    if args.json:
        write_json(args.json, data)
    return 0
