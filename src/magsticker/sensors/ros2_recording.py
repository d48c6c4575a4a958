"""Record to MCAP with ROS 2 messages (CDR), for ``ros2 bag``, rosbags and Foxglove alike.

Channels (the messages of `ros2_msgs`, log time = the host's wall clock, ns):
``/magsticker/magnetic_field`` ``sensor_msgs/msg/MagneticField`` per sample, with the chip's
noise covariance; ``/magsticker/pad_pose`` ``geometry_msgs/msg/PoseStamped``, the fingertip pad
in the robot base frame; ``/diagnostics`` ``diagnostic_msgs/msg/DiagnosticArray``, the
magnetometer's counts once a second of samples and at the end. Needs ``mcap-ros2-support``
(``pip install 'magsticker[record]'``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from .._extras import require
from .._version import __version__
from .base import Sample, SensorStats
from .ros2_msgs import (
    FIELD_TOPIC,
    MSGDEFS,
    PAD_POSE_TOPIC,
    STATUS_TOPIC,
    TYPE_NAMES,
    Time,
    diagnostics,
    field_covariance,
    magnetic_field,
    pose_stamped,
)

#: s of samples between two status messages
STATUS_PERIOD = 1.0
CHUNK_BYTES = 16 * 1024  #: uncompressed bytes a chunk holds before it goes to the file


class Ros2Recorder:
    """Writes a ROS 2 MCAP recording; the same calls as the JSON `recording.Recorder`.

    Args:
        path: output file.
        metadata: extra strings for the ``magsticker`` metadata record (port, scene...).
        wall_offset: s to add to the samples' clock to get the wall clock (default: that
            of the host's monotonic clock).
        mag: the magnetometer, for the noise covariance of its current settings and its
            counts (None, or settings not known: covariance unknown, all zeros).
    """

    def __init__(self, path: str | Path, metadata: dict[str, Any] | None = None,
                 wall_offset: float | None = None, mag: Any = None):
        writer_cls = require("mcap_ros2.writer").Writer
        self.path = Path(path)
        self._file = open(self.path, "wb")  # noqa: SIM115 - held open until close()
        # small chunks, so a killed recorder loses about a second (at 100 Hz), not a megabyte
        self._w = writer_cls(self._file, chunk_size=CHUNK_BYTES)
        meta = {"version": __version__, "library": f"magsticker {__version__}", "units": "SI: s, T, m",
                "sample_topic": FIELD_TOPIC, "pose_topic": PAD_POSE_TOPIC}
        meta.update({str(k): str(v) for k, v in (metadata or {}).items()})
        self._w.add_metadata("magsticker", meta)
        self._schemas = {name: self._w.register_msgdef(name, text) for name, text in MSGDEFS.items()}
        self.wall_offset = time.time() - time.monotonic() if wall_offset is None else float(wall_offset)
        self._mag = mag
        self._cov_of: Any = None  # the settings `_cov` was computed for
        self._cov = field_covariance(None)
        self.samples = self.poses = self.statuses = 0
        self._next_status: float | None = None
        self._closed = False

    def _write(self, topic: str, msg: Any, stamp: Time, sequence: int) -> None:
        self._w.write_message(topic, self._schemas[TYPE_NAMES[type(msg)]], msg, log_time=stamp.ns,
                              publish_time=stamp.ns, sequence=sequence)

    def _covariance(self) -> tuple[float, ...]:
        """The noise covariance of the chip's current settings (they may change mid-recording)."""
        settings = getattr(self._mag, "settings", None)
        if settings is not self._cov_of:
            self._cov, self._cov_of = field_covariance(settings), settings
        return self._cov

    def write_sample(self, s: Sample) -> None:
        msg = magnetic_field(s, self.wall_offset, self._covariance())
        self._write(FIELD_TOPIC, msg, msg.header.stamp, self.samples)
        self.samples += 1
        if self._mag is not None:
            if self._next_status is None:
                self._next_status = s.t + STATUS_PERIOD
            elif s.t >= self._next_status:
                self.write_status(s.t, self._mag.stats)
                self._next_status = s.t + STATUS_PERIOD

    def write_pose(self, t: float, pose: Any, frame_id: str = "base") -> None:
        """The fingertip pad pose (a :class:`~magsticker.robots.pose.Pose`) at ``t`` s."""
        msg = pose_stamped(t, pose, self.wall_offset, frame_id)
        self._write(PAD_POSE_TOPIC, msg, msg.header.stamp, self.poses)
        self.poses += 1

    def write_status(self, t: float, stats: SensorStats) -> None:
        """The magnetometer's counts at ``t`` s on the samples' clock."""
        msg = diagnostics(t, stats, self.wall_offset)
        self._write(STATUS_TOPIC, msg, msg.header.stamp, self.statuses)
        self.statuses += 1

    def close(self, stats: SensorStats | None = None) -> None:
        if self._closed:
            return
        if stats is not None:
            t = self._mag.now() if self._mag is not None else time.monotonic()
            self.write_status(t, stats)
            self._w.add_metadata("magsticker.stats", {k: str(v) for k, v in stats.as_dict().items()})
        self._w.finish()
        self._file.close()
        self._closed = True

    def __enter__(self) -> Ros2Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
