"""A ROS 2 node that publishes the fingertip: its field, the pad's pose, the sticker's
estimate and the sensor's health, as the messages of `ros2_msgs` on the topics a ROS 2
recording uses. ``rclpy`` (a ROS 2 install, not pip) is imported only when a node is made.

`Ros2Publisher` also takes a view's calls: the devices wrapped by ``views.observe``
publish through it, so a localization's samples and poses go out as it runs; only a
trusted result is published as the sticker's pose.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import MagstickerError
from ..robots.base import PoseTrace
from ..robots.pose import Pose
from .base import Sample, SensorStats
from .ros2_msgs import (
    FIELD_TOPIC,
    PAD_POSE_TOPIC,
    STATUS_TOPIC,
    STICKER_TOPIC,
    TYPE_NAMES,
    copy_into,
    diagnostics,
    field_covariance,
    magnetic_field,
    pose_stamped,
    sticker_pose,
)


class Ros2Unavailable(MagstickerError, ImportError):
    """``rclpy`` cannot be imported: ROS 2 is not installed or not sourced."""

    def __init__(self) -> None:
        super().__init__("rclpy is not importable: source a ROS 2 install first (e.g. "
                         "'source /opt/ros/jazzy/setup.bash'); pip does not bring it")


def _ros_class(type_name: str) -> Any:
    """The ``rclpy`` message class of ``"pkg/msg/Name"``."""
    pkg, sub, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{sub}"), name)


class Ros2Publisher:
    """One ROS 2 node publishing the fingertip; use as a context manager.

    Args:
        node_name: the node's name.
        wall_offset: s to add to the devices' clock for the wall clock (the stamps); by
            default that of the host's monotonic clock, on which real devices stamp.
        mag: the magnetometer, for the noise covariance of its current settings.
        frame: (3, 3) the sticker frame its user described, for the estimate's orientation.
    """

    def __init__(self, node_name: str = "magsticker", wall_offset: float | None = None, mag: Any = None,
                 frame: np.ndarray | None = None):
        try:
            rclpy = importlib.import_module("rclpy")
        except ModuleNotFoundError as e:
            raise Ros2Unavailable() from e
        self._rclpy = rclpy
        if not rclpy.ok():
            rclpy.init()
        self.node = rclpy.create_node(node_name)
        self._qos_sensor = importlib.import_module("rclpy.qos").qos_profile_sensor_data
        self._pubs: dict[str, Any] = {}
        self.wall_offset = time.time() - time.monotonic() if wall_offset is None else float(wall_offset)
        self.mag = mag
        self.frame = np.eye(3) if frame is None else frame
        self.published: dict[str, int] = {}  #: messages published, by topic

    def publish(self, topic: str, msg: Any) -> None:
        """Publish the `ros2_msgs` message ``msg`` on ``topic``."""
        type_name = TYPE_NAMES[type(msg)]
        pub = self._pubs.get(topic)
        if pub is None:
            qos = self._qos_sensor if topic == FIELD_TOPIC else 10
            pub = self._pubs[topic] = self.node.create_publisher(_ros_class(type_name), topic, qos)
        pub.publish(copy_into(_ros_class(type_name)(), msg, lambda name: _ros_class(name)()))
        self.published[topic] = self.published.get(topic, 0) + 1

    # ------------------------------------------------------------------ as a view of the devices
    def log_samples(self, samples: Sequence[Sample], positions: np.ndarray | None = None) -> None:
        """Each sample as ``sensor_msgs/MagneticField`` (``positions`` are not published)."""
        cov = field_covariance(getattr(self.mag, "settings", None))
        for s in samples:
            self.publish(FIELD_TOPIC, magnetic_field(s, self.wall_offset, cov))

    def log_pad(self, t: float, pose: Pose, trace: PoseTrace | None = None) -> None:
        """The pad's reported ``pose`` at ``t`` s as ``geometry_msgs/PoseStamped``."""
        self.publish(PAD_POSE_TOPIC, pose_stamped(t, pose, self.wall_offset))

    def begin_pass(self) -> None:
        """Nothing: a ROS 2 topic has no passes."""

    def log_status(self, t: float, stats: SensorStats) -> None:
        """The sensor's counts at ``t`` s as ``diagnostic_msgs/DiagnosticArray``."""
        self.publish(STATUS_TOPIC, diagnostics(t, stats, self.wall_offset))

    def log_estimate(self, t: float, center: np.ndarray, covariance: np.ndarray | None) -> None:
        """A trusted localization: ``geometry_msgs/PoseWithCovarianceStamped`` at ``t`` s."""
        self.publish(STICKER_TOPIC, sticker_pose(t, center, self.frame, covariance, self.wall_offset))

    def close(self) -> None:
        self.node.destroy_node()
        if self._rclpy.ok():
            self._rclpy.shutdown()

    def __enter__(self) -> Ros2Publisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
