"""``magsticker rig check RIG [--connect]``: a rig file validated, and (connected) the
doctor's checks of its sensor and arm."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    rig = sub.add_parser("rig", help="rig files: a real setup described once")
    rsub = rig.add_subparsers(dest="rig_command", required=True)
    chk = rsub.add_parser("check", help="print the parsed rig file or what is wrong with it; --connect runs "
                          "the doctor's checks on it")
    chk.add_argument("rig", help="a rig file (TOML; docs/rigs.md)")
    chk.add_argument("--connect", action="store_true", help="connect to the sensor and the robot and check them")
    chk.add_argument("--move", action="store_true",
                     help="with --connect: let the doctor move the pad 20 mm and back to measure the latency")
    chk.set_defaults(func=cmd_rig_check)


def cmd_rig_check(args: argparse.Namespace) -> int:
    from ..spec.rig import describe_rig, load_rig

    rig = load_rig(args.rig)
    print(describe_rig(rig))
    if not args.connect:
        return 0
    from ..rig.doctor import run_doctor
    from .live import connected_rig

    with connected_rig(rig) as (arm, mag):
        report = run_doctor(mag, arm, rig.limits, duration=2.0, move=args.move)
    print("\n".join(report.lines()))
    return 0 if report.ok else 1
