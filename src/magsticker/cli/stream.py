"""``magsticker stream --port URL``: a live view of a sensor port: a table on a terminal,
one line per sample otherwise."""

from __future__ import annotations

import argparse
import sys

from .console import COUNT, SECONDS
from .port import add_settings_option, apply_settings


def register(sub: argparse._SubParsersAction) -> None:
    st = sub.add_parser("stream", help="live view of a sensor port (one line per sample when piped)")
    st.add_argument("--port", required=True, help="pyserial URL (/dev/ttyACM0, a 'sim sensor' port...)")
    st.add_argument("--baud", type=COUNT, default=115200)
    st.add_argument("--duration", type=SECONDS, default=None, help="seconds (default: until Ctrl-C)")
    add_settings_option(st)
    st.set_defaults(func=cmd_stream)


def cmd_stream(args: argparse.Namespace) -> int:
    from ..sensors.serial import SerialMagnetometer
    from .stream_view import run_stream

    plain = not sys.stdout.isatty()
    with SerialMagnetometer(args.port, baudrate=args.baud) as mag:
        apply_settings(mag, args.set)
        stats = run_stream(mag, duration=args.duration, plain=plain)
    print(f"{'# ' if plain else ''}received {stats.received}, dropped {stats.dropped}, corrupt {stats.corrupt}, "
          f"overflowed {stats.overflowed}, reconnects {stats.reconnects}", flush=True)
    return 0
