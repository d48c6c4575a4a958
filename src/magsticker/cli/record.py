"""``magsticker record --port URL --out FILE``: a sensor port recorded to MCAP."""

from __future__ import annotations

import argparse

from .port import add_settings_option, apply_settings


def register(sub: argparse._SubParsersAction) -> None:
    rec = sub.add_parser("record", help="record a sensor port to MCAP")
    rec.add_argument("--port", required=True, help="pyserial URL")
    rec.add_argument("--out", required=True, help="output .mcap file")
    rec.add_argument("--baud", type=int, default=115200)
    rec.add_argument("--duration", type=float, default=None, help="seconds (default: until Ctrl-C)")
    add_settings_option(rec)
    rec.set_defaults(func=cmd_record)


def cmd_record(args: argparse.Namespace) -> int:
    from ..sensors.recording import record
    from ..sensors.serial import SerialMagnetometer

    with SerialMagnetometer(args.port, baudrate=args.baud) as mag:
        apply_settings(mag, args.set)
        stats = record(mag, args.out, duration=args.duration, metadata={"port": args.port})
    print(f"wrote {args.out}: {stats.received} samples, dropped {stats.dropped}, "
          f"corrupt {stats.corrupt}")
    return 0
