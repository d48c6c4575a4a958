"""Rigid poses in SI: position in metres, orientation as a rotation matrix."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation


@dataclass(frozen=True, eq=False)
class Pose:
    """A frame in the robot base frame: ``x_base = rotation @ x_local + position``.

    Attributes:
        position: (3,) m.
        rotation: (3, 3) rotation matrix.
    """

    position: np.ndarray
    rotation: np.ndarray

    def __post_init__(self) -> None:
        p = np.asarray(self.position, dtype=float).reshape(3)
        r = np.asarray(self.rotation, dtype=float).reshape(3, 3)
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "rotation", r)

    @classmethod
    def identity(cls) -> Pose:
        """No translation, no rotation."""
        return cls(np.zeros(3), np.eye(3))

    @classmethod
    def from_xyz(cls, xyz: ArrayLike, rotation: ArrayLike | None = None) -> Pose:
        """At ``xyz`` (3,) m with ``rotation`` (3, 3); None keeps the base orientation."""
        return cls(np.asarray(xyz, float), np.eye(3) if rotation is None else np.asarray(rotation, float))

    @classmethod
    def from_quaternion(cls, xyz: ArrayLike, quat_xyzw: ArrayLike) -> Pose:
        """At ``xyz`` (3,) m, oriented by the quaternion (x, y, z, w)."""
        return cls(np.asarray(xyz, float), Rotation.from_quat(quat_xyzw).as_matrix())

    @classmethod
    def from_rotvec(cls, xyz: ArrayLike, rotvec: ArrayLike) -> Pose:
        """At ``xyz`` (3,) m, oriented by the rotation vector ``rotvec`` (3,) rad."""
        return cls(np.asarray(xyz, float), Rotation.from_rotvec(rotvec).as_matrix())

    @property
    def quaternion(self) -> np.ndarray:
        """(x, y, z, w)."""
        quat: np.ndarray = Rotation.from_matrix(self.rotation).as_quat()
        return quat

    def __matmul__(self, other: Pose) -> Pose:
        return Pose(self.rotation @ other.position + self.position, self.rotation @ other.rotation)

    def inverse(self) -> Pose:
        rt = self.rotation.T
        return Pose(-rt @ self.position, rt)

    def apply(self, points: ArrayLike) -> np.ndarray:
        """Local points (..., 3) to base coordinates."""
        out: np.ndarray = np.asarray(points, float) @ self.rotation.T + self.position
        return out

    def translated(self, delta: ArrayLike) -> Pose:
        """The same orientation, moved by ``delta`` (3,) m in the base frame."""
        return Pose(self.position + np.asarray(delta, float), self.rotation)

    def with_position(self, xyz: ArrayLike) -> Pose:
        """The same orientation at ``xyz`` (3,) m."""
        return Pose(np.asarray(xyz, float), self.rotation)

    def angle_to(self, other: Pose) -> float:
        """Rotation angle between the two orientations, rad."""
        return float(Rotation.from_matrix(self.rotation.T @ other.rotation).magnitude())

    def __repr__(self) -> str:
        p = self.position * 1e3
        rv = np.degrees(Rotation.from_matrix(self.rotation).as_rotvec())
        return f"Pose(mm=[{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}], rotvec_deg=[{rv[0]:.2f}, {rv[1]:.2f}, {rv[2]:.2f}])"


def facing_rotation(normal: ArrayLike) -> np.ndarray:
    """Orientation of a fingertip pad whose outward normal (its z axis) points along ``-normal``.

    That is the pad facing a sticker face whose outward normal is ``normal``. The pad's
    x axis is the base x axis projected onto the face (the base y axis where x is
    parallel to the normal), like the sticker frame's u axis (docs/scenes.md).
    """
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    u = face_u_axis(n)
    z = -n
    x = u
    y = np.cross(z, x)
    return np.column_stack([x, y, z])


def face_u_axis(n: ArrayLike) -> np.ndarray:
    """The u axis of a face with unit normal ``n``: base x projected on the face, or base y."""
    n = np.asarray(n, float)
    for ref in (np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])):
        u = ref - n * (ref @ n)
        if np.linalg.norm(u) > 1e-6:
            unit: np.ndarray = u / np.linalg.norm(u)
            return unit
    raise ValueError("normal is zero")
