"""ROS 2 messages of the fingertip: typed mirrors of the standard types, and conversions.

The dataclasses carry the standard messages' own field names, so the MCAP writer encodes
them as CDR directly and the ROS 2 node copies them into ``rclpy`` messages field by
field (`copy_into`). Stamps are the host's wall clock; units are SI as ROS wants them
(T, m, quaternion x, y, z, w). ``MSGDEFS`` holds each top-level type's definition text
with its dependencies, as a ROS 2 MCAP schema needs it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, fields, is_dataclass
from typing import Any

import numpy as np

from ..robots.pose import Pose as ArmPose
from .base import Sample, SensorStats
from .mlx90393 import MLX90393Settings

#: topic names (ROS conventions: lowercase words, a namespace, the standard /diagnostics)
FIELD_TOPIC = "/magsticker/magnetic_field"
PAD_POSE_TOPIC = "/magsticker/pad_pose"
STICKER_TOPIC = "/magsticker/sticker_pose"
STATUS_TOPIC = "/diagnostics"
#: frame names: the chip of the fingertip, and the robot's base
CHIP_FRAME = "magsticker_chip"
BASE_FRAME = "base"
#: variance, rad^2, of an orientation nobody estimated (a pose message must carry one)
UNKNOWN_ROTATION_VARIANCE = 1e6


@dataclass(frozen=True)
class Time:
    sec: int
    nanosec: int

    @classmethod
    def of(cls, t: float) -> Time:
        """The stamp of ``t`` s since the epoch (negative times clip to 0)."""
        ns = max(0, int(round(t * 1e9)))
        return cls(ns // 1_000_000_000, ns % 1_000_000_000)

    @property
    def ns(self) -> int:
        return self.sec * 1_000_000_000 + self.nanosec


@dataclass(frozen=True)
class Header:
    stamp: Time
    frame_id: str


@dataclass(frozen=True)
class Vector3:
    x: float
    y: float
    z: float


@dataclass(frozen=True)
class Point:
    x: float
    y: float
    z: float


@dataclass(frozen=True)
class Quaternion:
    x: float
    y: float
    z: float
    w: float


@dataclass(frozen=True)
class Pose:
    position: Point
    orientation: Quaternion


@dataclass(frozen=True)
class MagneticField:
    """``sensor_msgs/msg/MagneticField``: T, row-major 3x3 covariance T^2 (zeros: unknown)."""

    header: Header
    magnetic_field: Vector3
    magnetic_field_covariance: tuple[float, ...]


@dataclass(frozen=True)
class PoseStamped:
    """``geometry_msgs/msg/PoseStamped``: m, unit quaternion."""

    header: Header
    pose: Pose


@dataclass(frozen=True)
class PoseWithCovariance:
    pose: Pose
    covariance: tuple[float, ...]  #: 6x6 row-major (x, y, z, rot x, rot y, rot z), m^2 / rad^2


@dataclass(frozen=True)
class PoseWithCovarianceStamped:
    """``geometry_msgs/msg/PoseWithCovarianceStamped``."""

    header: Header
    pose: PoseWithCovariance


@dataclass(frozen=True)
class KeyValue:
    key: str
    value: str


@dataclass(frozen=True)
class DiagnosticStatus:
    level: int  #: 0 OK, 1 WARN, 2 ERROR, 3 STALE
    name: str
    message: str
    hardware_id: str
    values: list[KeyValue] = field(default_factory=list)


@dataclass(frozen=True)
class DiagnosticArray:
    """``diagnostic_msgs/msg/DiagnosticArray``: the ROS convention for a device's health."""

    header: Header
    status: list[DiagnosticStatus]


_SEP = "\n" + "=" * 80 + "\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id"
_POSE = "MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation"
_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z"
_QUAT = "MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1"


def _msgdef(top: str, *deps: str) -> str:
    return _SEP.join((top, *deps)) + "\n"


#: ROS 2 type name -> its definition text with its dependencies
MSGDEFS: dict[str, str] = {
    "sensor_msgs/msg/MagneticField": _msgdef(
        "std_msgs/Header header\ngeometry_msgs/Vector3 magnetic_field\nfloat64[9] magnetic_field_covariance",
        _HEADER, _TIME, "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z"),
    "geometry_msgs/msg/PoseStamped": _msgdef("std_msgs/Header header\nPose pose", _HEADER, _TIME, _POSE, _POINT,
                                             _QUAT),
    "geometry_msgs/msg/PoseWithCovarianceStamped": _msgdef(
        "std_msgs/Header header\nPoseWithCovariance pose", _HEADER, _TIME,
        "MSG: geometry_msgs/PoseWithCovariance\nPose pose\nfloat64[36] covariance", _POSE, _POINT, _QUAT),
    "diagnostic_msgs/msg/DiagnosticArray": _msgdef(
        "std_msgs/Header header\nDiagnosticStatus[] status", _HEADER, _TIME,
        "MSG: diagnostic_msgs/DiagnosticStatus\nbyte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\n"
        "string name\nstring message\nstring hardware_id\nKeyValue[] values",
        "MSG: diagnostic_msgs/KeyValue\nstring key\nstring value"),
}
#: message class -> its ROS 2 type name (the top-level ones, and list elements)
TYPE_NAMES: dict[type, str] = {MagneticField: "sensor_msgs/msg/MagneticField",
                               PoseStamped: "geometry_msgs/msg/PoseStamped",
                               PoseWithCovarianceStamped: "geometry_msgs/msg/PoseWithCovarianceStamped",
                               DiagnosticArray: "diagnostic_msgs/msg/DiagnosticArray",
                               DiagnosticStatus: "diagnostic_msgs/msg/DiagnosticStatus",
                               KeyValue: "diagnostic_msgs/msg/KeyValue"}


def field_covariance(settings: MLX90393Settings | None) -> tuple[float, ...]:
    """The chip's noise model as a 3x3 row-major covariance, T^2: the analog noise of its
    settings plus quantization (LSB^2 / 12) on the diagonal; all zeros (ROS: unknown) when
    the settings are not known."""
    if settings is None:
        return (0.0,) * 9
    var = settings.noise_sd ** 2 + settings.lsb ** 2 / 12.0
    return tuple(float(v) for v in np.diag(var).ravel())


def magnetic_field(s: Sample, wall_offset: float, covariance: tuple[float, ...],
                   frame_id: str = CHIP_FRAME) -> MagneticField:
    """The message of sample ``s``, stamped ``s.t + wall_offset`` s (the host's wall clock)."""
    return MagneticField(Header(Time.of(s.t + wall_offset), frame_id), Vector3(*map(float, s.field)),
                         covariance)


def _pose(pose: ArmPose) -> Pose:
    return Pose(Point(*map(float, pose.position)), Quaternion(*map(float, pose.quaternion)))


def pose_stamped(t: float, pose: ArmPose, wall_offset: float, frame_id: str = BASE_FRAME) -> PoseStamped:
    """The fingertip pad's ``pose`` (m) at ``t`` s on the arm's clock, stamped on the wall clock."""
    return PoseStamped(Header(Time.of(t + wall_offset), frame_id), _pose(pose))


def sticker_pose(t: float, center: np.ndarray, rotation: np.ndarray, covariance: np.ndarray | None,
                 wall_offset: float, frame_id: str = BASE_FRAME) -> PoseWithCovarianceStamped:
    """A localized sticker: its face centre ``center`` (3,) m, the frame ``rotation`` (3, 3)
    its user described, the centre's ``covariance`` (3, 3) m^2 (None: unknown, zeros), at
    ``t`` s. The orientation was not estimated: its variance is `UNKNOWN_ROTATION_VARIANCE`."""
    cov = np.zeros((6, 6))
    if covariance is not None:
        cov[:3, :3] = covariance
    cov[3:, 3:] = np.eye(3) * UNKNOWN_ROTATION_VARIANCE
    pose = _pose(ArmPose(np.asarray(center, float), np.asarray(rotation, float)))
    return PoseWithCovarianceStamped(Header(Time.of(t + wall_offset), frame_id),
                                     PoseWithCovariance(pose, tuple(float(v) for v in cov.ravel())))


def diagnostics(t: float, stats: SensorStats, wall_offset: float, hardware_id: str = "") -> DiagnosticArray:
    """The magnetometer's counts at ``t`` s: WARN when anything was lost or corrupt."""
    counts = stats.as_dict()
    lost = counts["dropped"] + counts["corrupt"] + counts["overflowed"]
    level = 1 if lost else 0
    message = f"{lost} samples lost or corrupt" if lost else "ok"
    status = DiagnosticStatus(level, "magsticker: magnetometer", message, hardware_id,
                              [KeyValue(k, str(v)) for k, v in counts.items()])
    return DiagnosticArray(Header(Time.of(t + wall_offset), ""), [status])


def copy_into(target: Any, msg: Any, new: Callable[[str], Any]) -> Any:
    """Copy the dataclass message ``msg`` into ``target`` (an ``rclpy`` message of the same
    type); ``new(type_name)`` makes an empty message of a ROS 2 type (``"pkg/msg/Name"``)
    for the elements of list fields. Returns ``target``."""
    for f in fields(msg):
        value = getattr(msg, f.name)
        if is_dataclass(value):
            copy_into(getattr(target, f.name), value, new)
        elif isinstance(value, list):
            setattr(target, f.name, [copy_into(new(TYPE_NAMES[type(v)]), v, new) for v in value])
        elif isinstance(value, tuple):
            setattr(target, f.name, list(value))
        else:
            setattr(target, f.name, value)
    return target
