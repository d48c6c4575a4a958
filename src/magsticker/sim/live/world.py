"""The simulated world in real time: the truth evaluated at the pad pose a pose source gives.

A :class:`LiveWorld` evaluates a scene's truth (the same draws as the fast world's, from the
scene's seed) at the fingertip pose a pose source gives for a time on the monotonic clock.
Pose sources give the pad pose as the arm reports it; the world maps it to the truth through
the arm's systematic error. Every evaluation is logged (time measured, pose used), so a
benchmark can compare the pose a host pairs with a sample against the pose it was taken at.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from ...errors import ConfigError, SensorError
from ...robots.pose import Pose
from ...robots.streamed import PoseRing
from ...sensors.mlx90393 import MLX90393Settings
from ...spec.scene import Scene
from ..fast_world import FastWorld
from ..starts import start_pose

#: field evaluations kept in :attr:`LiveWorld.log` (one hour at 100 Hz)
LOG_LENGTH = 360_000


class PoseSource(Protocol):
    def pad_pose(self, t: float) -> Pose:
        """The fingertip pad pose (base frame, m) at monotonic time ``t`` s."""


@dataclass(frozen=True)
class FixedPose:
    """A fingertip that does not move."""

    pose: Pose

    def pad_pose(self, t: float) -> Pose:
        return self.pose


class ScriptedPath:
    """A fingertip moving through waypoints at a constant speed, back and forth.

    Args:
        positions: (N, 3) pad positions, m, base frame (N >= 1).
        rotation: (3, 3) pad orientation held along the path.
        speed: speed along the path, m/s.
        t0: monotonic time, s, at which the pad is at the first waypoint.
    """

    def __init__(self, positions: ArrayLike, rotation: ArrayLike, speed: float, t0: float | None = None):
        p = np.atleast_2d(np.asarray(positions, float))
        if p.ndim != 2 or p.shape[1] != 3 or len(p) < 1 or not np.all(np.isfinite(p)):
            raise ConfigError(f"ScriptedPath positions must be (N, 3) finite metres; got shape {p.shape}")
        if not (math.isfinite(speed) and speed > 0):
            raise ConfigError(f"ScriptedPath speed must be > 0 m/s; instead received {speed!r}")
        self.positions, self.rotation, self.speed = p, np.asarray(rotation, float), float(speed)
        self.s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
        self.t0 = time.monotonic() if t0 is None else float(t0)

    def pad_pose(self, t: float) -> Pose:
        total = self.s[-1]
        if total <= 0:
            return Pose(self.positions[0], self.rotation)
        d = ((t - self.t0) * self.speed) % (2 * total)
        d = d if d <= total else 2 * total - d  # back and forth
        pos = [np.interp(d, self.s, self.positions[:, k]) for k in range(3)]
        return Pose(np.array(pos), self.rotation)


class PoseHistory:
    """Pad poses stamped on the monotonic clock as a simulator produces them.

    ``pad_pose(t)`` interpolates the positions linearly between the stamps around ``t``
    (the nearest orientation), holds the newest pose after it and the oldest before it.
    """

    def __init__(self, capacity: int = 2048):
        self.ring = PoseRing(capacity)

    def append(self, t: float, pose: Pose) -> None:
        self.ring.append(t, pose)

    def pad_pose(self, t: float) -> Pose:
        if len(self.ring) == 0:
            raise SensorError("no fingertip pose has been recorded yet")
        tr = self.ring.trace(t - 0.05, t + 0.05)
        return Pose(tr.position_at([t])[0], tr.rotation_at([t])[0])


@dataclass(frozen=True)
class Evaluation:
    """One field evaluation: what the chip measured, where (truth of the simulation).

    Attributes:
        t: monotonic time of the measurement, s (the middle of the conversion).
        pad_position: (3,) pad position as the arm reports it, m.
        chip_position: (3,) true chip position, base frame, m.
        field: (3,) noise-free field in the chip frame, T (gain and cross-axis applied).
    """

    t: float
    pad_position: np.ndarray
    chip_position: np.ndarray
    field: np.ndarray


class LiveWorld:
    """A scene's truth evaluated in real time at the pad pose of ``poses``.

    Args:
        scene: the parsed scene.
        poses: the pose source.
        arm_error: map reported pad poses to true ones through the scene's drawn
            systematic arm error (as :class:`FastWorld` does); False for a perfect arm.
        clock: monotonic clock, s; time 0 of the ambient drift is when the world starts.
    """

    def __init__(self, scene: Scene, poses: PoseSource, arm_error: bool = True,
                 clock: Callable[[], float] = time.monotonic):
        self.scene, self.poses = scene, poses
        self.truth = FastWorld(scene)  # the truth draws; its kinematic arm is never used
        self.arm_error = arm_error
        self.settings: MLX90393Settings = scene.sensor.settings
        self.temperature = float(self.truth.temperature0)
        self.t_start = clock()
        self.log: collections.deque[Evaluation] = collections.deque(maxlen=LOG_LENGTH)
        self.evaluations = 0  #: field evaluations so far (log index k + dropped ones)
        self._lock = threading.Lock()

    def true_chip_pose(self, pad: Pose) -> Pose:
        """True chip pose (base frame) for a reported pad pose."""
        tr = self.truth
        if self.arm_error:
            pad = Pose(tr.arm_error.to_true(pad.position), tr.arm_error.rotation @ pad.rotation)
        return pad @ tr.sensor_truth.chip_in_pad

    def field_at(self, pad: Pose, t: float) -> np.ndarray:
        """Noise-free chip-frame field (3,) T the chip reads at reported pad pose ``pad``
        and monotonic time ``t`` s (stickers + ambient + hand field, then gain)."""
        chip = self.true_chip_pose(pad)
        b = self.truth.field_base(chip.position[None], np.array([t - self.t_start]))[0]
        b_chip = chip.rotation.T @ b + self.truth.ambient.hand_field
        return self.truth.sensor_truth.gain_matrix @ b_chip

    def chip_field(self, t: float) -> np.ndarray:
        """The field source of a sensor: evaluate at the pose source's pose at ``t``, log it."""
        pad = self.poses.pad_pose(t)
        b = self.field_at(pad, t)
        ev = Evaluation(float(t), pad.position.copy(), self.true_chip_pose(pad).position, b)
        with self._lock:
            self.log.append(ev)
            self.evaluations += 1
        return b

    def warm_up(self) -> None:
        """Evaluate the field once without logging it (compiles the kernels), so the first
        conversion of a stream is not late."""
        self.field_at(self.poses.pad_pose(time.monotonic()), time.monotonic())

    def evaluation(self, k: int) -> Evaluation | None:
        """The k-th evaluation since the start (conversion k, frame seq k), if still logged."""
        with self._lock:
            i = k - (self.evaluations - len(self.log))
            return self.log[i] if 0 <= i < len(self.log) else None

    def start_pose(self, offset: np.ndarray | None = None, sticker: str | None = None) -> Pose:
        """Pad pose facing a sticker (the first by default) at ``offset`` (u, v, n) m from its
        nominal face centre; the scene's ``[start] offset_mm`` if None."""
        return start_pose(self.scene, offset, sticker)
