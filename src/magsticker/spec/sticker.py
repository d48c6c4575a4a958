"""Stickers as their users know them: shape, size, nominal remanence, face and stiffness.

A ``StickerSpec`` holds nothing of a simulated rig's truth (that is the scene file's
``[sticker.imperfection]``, read only by ``magsticker.sim``). SI units: m, T, rad, Pa.
The sticker frame (u, v, n): n is the outward normal of the face the sensor approaches
(the magnetization direction), u and v span the face; for a rectangle u runs along its
length, for a ring around a tube u is the tube's axis, otherwise u is the base x axis
projected onto the face (y where x is parallel to n). See docs/scenes.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import ConfigError
from ..robots.pose import face_u_axis
from ..units import KPA, MM, UT

SHAPES = ("disc", "ring", "rect")


@dataclass(frozen=True)
class StickerSpec:
    """A sticker as its user knows it: shape, size, nominal strength, face and stiffness.

    Lengths in m, remanence in T, angles in rad, modulus in Pa. ``center`` is the centre
    of the approached face, ``normal`` its outward unit normal (magnetization direction).
    """

    name: str = "sticker"
    shape: str = "disc"
    radius: float = 10 * MM
    inner_radius: float = 8 * MM
    outer_radius: float = 13 * MM
    length: float = 25 * MM
    width: float = 8 * MM
    thickness: float = 2 * MM
    remanence: float = 4000 * UT
    center: np.ndarray = field(default_factory=lambda: np.array([0.5, 0.0, 0.0]))
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    yaw: float = 0.0
    magnetization: str = "axial"  # rings: "axial" or "radial" (wrapped around a tube)
    axis: np.ndarray | None = None  # radial rings: the tube's axis
    youngs_modulus: float = 100 * KPA

    @property
    def frame(self) -> np.ndarray:
        """(3, 3) columns u, v, n of the sticker frame in the base frame; :class:`ConfigError`
        for a radially magnetized ring without its tube ``axis``."""
        n = self.normal / np.linalg.norm(self.normal)
        if self.shape == "ring" and self.magnetization == "radial":
            if self.axis is None:
                raise ConfigError(f"sticker {self.name!r}: a radially magnetized ring needs axis, the (3,) "
                                  "direction of its tube; instead received None")
            u = np.asarray(self.axis, float) / np.linalg.norm(self.axis)
        else:
            u = face_u_axis(n)
            if self.shape == "rect" and self.yaw:
                v0 = np.cross(n, u)
                u = np.cos(self.yaw) * u + np.sin(self.yaw) * v0
        v = np.cross(n, u)
        return np.column_stack([u, v, n])

    @property
    def extent(self) -> float:
        """Largest lateral half-size of the face, m."""
        if self.shape == "disc":
            return self.radius
        if self.shape == "ring":
            return self.outer_radius
        return 0.5 * float(np.hypot(self.length, self.width))

    @property
    def volume(self) -> float:
        """Volume of the magnetized material, m^3 (disc, axial ring or rectangle)."""
        if self.shape == "disc":
            return float(np.pi * self.radius**2 * self.thickness)
        if self.shape == "ring":
            return float(np.pi * (self.outer_radius**2 - self.inner_radius**2) * self.thickness)
        return self.length * self.width * self.thickness


def user_view(spec: StickerSpec) -> StickerSpec:
    """The sticker as a method may know it before localizing: everything but where it is.

    The face centre is hidden (NaN): a method starts from where the arm is.
    """
    return replace(spec, center=np.full(3, np.nan))
