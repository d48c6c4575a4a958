"""``magsticker doctor --port URL [--robot HOST]``: is the rig fit to use? Each check of the
sensor (and of the arm) passes or says what to fix; exit status 1 if any fails."""

from __future__ import annotations

import argparse

from .console import SECONDS, check_output_file, write_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("doctor", help="check a sensor (and an arm) before trusting them")
    p.add_argument("--port", required=True, help="the fingertip sensor's pyserial URL")
    p.add_argument("--baud", type=int, default=115200)
    p.add_argument("--robot", metavar="HOST", help="a Franka FR3 (or sim serve) to check and move: "
                   "a 20 mm out-and-back move along the pad's x axis at 10 mm/s measures the latency")
    p.add_argument("--no-move", action="store_true", help="with --robot: check the arm without moving it")
    p.add_argument("--duration", type=SECONDS, default=3.0, help="seconds of still samples (default 3)")
    p.add_argument("--json", metavar="FILE", help="write the report here (refused if it exists, unless --force)")
    p.add_argument("--force", action="store_true")
    p.set_defaults(func=cmd_doctor)


def cmd_doctor(args: argparse.Namespace) -> int:
    from contextlib import ExitStack

    from ..rig.doctor import run_doctor
    from ..sensors.serial import SerialMagnetometer

    check_output_file(args.json, "--json", args.force)
    with ExitStack() as stack:
        mag = stack.enter_context(SerialMagnetometer(args.port, baudrate=args.baud))
        arm = None
        if args.robot:
            from ..robots.franky_arm import FrankyArm

            arm = stack.enter_context(FrankyArm(args.robot))
        report = run_doctor(mag, arm, duration=args.duration, move=not args.no_move)
    print("\n".join(report.lines()))
    if args.json:
        write_json(args.json, report.as_dict())
    return 0 if report.ok else 1
