"""``magsticker record --port URL --out FILE``: a sensor port recorded to MCAP."""

from __future__ import annotations

import argparse
import sys

from .console import COUNT, SECONDS, check_output_file
from .port import add_settings_option, apply_settings

#: exit status of a recording that was written but missed samples (the device went silent)
EXIT_GAPS = 3
#: exit status of a recording stopped by a failed write (disk full): the file holds what was saved
EXIT_WRITE_FAILED = 4


def register(sub: argparse._SubParsersAction) -> None:
    rec = sub.add_parser("record", help="record a sensor port to MCAP")
    rec.add_argument("--port", required=True, help="pyserial URL")
    rec.add_argument("--out", metavar="FILE", required=True, help="output .mcap file")
    rec.add_argument("--force", action="store_true", help="replace an existing --out file")
    rec.add_argument("--baud", type=COUNT, default=115200)
    rec.add_argument("--format", choices=("foxglove", "ros2"), default="foxglove",
                     help="foxglove: JSON channels with their schemas (default); ros2: ROS 2 messages (CDR) that "
                          "ros2 bag, rosbags and Foxglove read: sensor_msgs/MagneticField, geometry_msgs/PoseStamped, "
                          "diagnostic_msgs/DiagnosticArray")
    rec.add_argument("--duration", type=SECONDS, default=None, help="seconds (default: until Ctrl-C)")
    add_settings_option(rec)
    rec.set_defaults(func=cmd_record)


def cmd_record(args: argparse.Namespace) -> int:
    """Exit 0 on a complete recording, 3 when the device went silent (the gaps are named), 4
    when writing failed (disk full; the samples saved and lost are counted)."""
    from ..sensors.recording import RecordingError, record
    from ..sensors.serial import SerialMagnetometer

    check_output_file(args.out, "--out", args.force)
    with SerialMagnetometer(args.port, baudrate=args.baud) as mag:
        apply_settings(mag, args.set)
        t0 = mag.now()
        try:
            summary = record(mag, args.out, duration=args.duration, metadata={"port": args.port},
                             format=args.format)
        except RecordingError as e:
            print(f"magsticker: error: {e}", file=sys.stderr)
            return EXIT_WRITE_FAILED
    st = summary.stats
    print(f"wrote {args.out}: {summary.samples} samples, dropped {st.dropped}, corrupt {st.corrupt}, "
          f"reconnects {st.reconnects}")
    for start, end in summary.gaps:
        print(f"magsticker: error: no sample from {args.port} from {start - t0:.2f} s to {end - t0:.2f} s "
              f"into the recording ({end - start:.2f} s): the device went silent or was unplugged",
              file=sys.stderr)
    return EXIT_GAPS if summary.gaps else 0
