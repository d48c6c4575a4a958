"""``magsticker characterize``: the paper's Figure 2 on the simulated force stand."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    ch = sub.add_parser("characterize", help="the paper's Figure 2 on the simulated force stand")
    ch.add_argument("--scene", default="paper-disc", help="scene whose sticker and fingertip are used")
    ch.add_argument("--trials", type=int, default=5)
    ch.add_argument("--out", default="out/characterize", help="directory for fig2.png and fig2.json")
    ch.add_argument("--json", metavar="FILE", help="also write the data here")
    ch.set_defaults(func=cmd_characterize)


def cmd_characterize(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..repro import fig2 as characterize
    from .console import progress, write_json

    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1; got {args.trials}")
    prog, cb = progress("force stand")
    with prog:
        data = characterize.run(args.scene, trials=args.trials, progress=cb)
    print(characterize.summary(data))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    characterize.plot(data, out / "fig2.png")
    print(f"wrote {out / 'fig2.png'}")
    write_json(out / "fig2.json", data)
    if args.json:
        write_json(args.json, data)
    return 0
