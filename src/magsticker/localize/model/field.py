"""The sticker's exact field as the model fit evaluates it, thousands of times a fit:
`StickerFieldModel`, a uniform magnet of the user's `StickerSpec` or a registered
sticker's own `FieldProfile` (slices and dipoles). A sticker is placed by its face centre
(3,) m, its frame (3, 3) (columns u, v, n) and its remanence (T). The physics kernels are
called directly, not through the object API.
"""

from __future__ import annotations

from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from ...errors import ConfigError
from ...physics import kernels
from ...physics.tube import tube_tiles
from ...spec.sticker import StickerSpec
from ...units import MU0

N_RADIAL_TILES = 18  #: coarser than the truth's 36: 2x faster, and a model mismatch of its own


@dataclass(frozen=True)
class FieldProfile:
    """A sticker's own magnetization as a registration measured it, relative to its mean
    remanence (so a profile of one layer of 1.0 and no dipoles is the uniform magnet).

    Attributes:
        layers: (K,) relative remanence of K equal slices through the thickness, from the
            approached face inward (mean 1).
        dipole_positions: (M, 3) point dipoles (clumps, in-plane non-uniformity) in the
            sticker frame relative to the face centre, m.
        dipole_moments: (M,) their moments along n as fractions of the whole sticker's moment.
        polarity: +1; -1 for the same sticker lying upside down (magnetized into its object).
    """

    layers: np.ndarray = dc_field(default_factory=lambda: np.ones(1))
    dipole_positions: np.ndarray = dc_field(default_factory=lambda: np.zeros((0, 3)))
    dipole_moments: np.ndarray = dc_field(default_factory=lambda: np.zeros(0))
    polarity: int = 1

    def flipped(self, thickness: float) -> FieldProfile:
        """The same sticker turned over about its u axis (``thickness`` m): the far face now
        faces the sensor, the magnetization points into the object."""
        p = np.array(self.dipole_positions, float).reshape(-1, 3).copy()
        p[:, 1] *= -1.0
        p[:, 2] = -thickness - p[:, 2]
        return FieldProfile(np.asarray(self.layers)[::-1].copy(), p, np.asarray(self.dipole_moments).copy(),
                            -self.polarity)


class StickerFieldModel:
    """B of a uniform sticker of ``spec``'s shape at any pose, or, given a registered
    ``profile`` (:class:`FieldProfile`), of that sticker's own layered magnetization."""

    def __init__(self, spec: StickerSpec, profile: FieldProfile | None = None):
        self.spec = spec
        self.profile = profile
        if spec.shape == "ring" and spec.magnetization == "radial":
            if profile is not None:
                raise ConfigError("a registered field profile is not supported for a ring around a tube "
                                  "(radial magnetization); allowed: disc, axial ring, rect")
            self._tiles = self._radial_tiles(spec)

    def field(self, points: np.ndarray, face_center: np.ndarray, frame: np.ndarray,
              remanence: float) -> np.ndarray:
        """B (N, 3) T in the base frame at ``points`` (N, 3) m; ``face_center`` (3,) m,
        ``frame`` (3, 3), ``remanence`` T."""
        s = self.spec
        if self.profile is not None:
            local = (np.asarray(points, float) - face_center) @ frame
            return (self.local_unit(local) * remanence) @ frame.T
        n = frame[:, 2]
        pts = np.ascontiguousarray(points, dtype=float)
        rot = np.ascontiguousarray(frame, dtype=float)
        if s.shape == "disc":
            return kernels.disc_B_pose(pts, face_center - n * s.thickness / 2, rot, s.radius, s.thickness, remanence)
        if s.shape == "rect":
            return kernels.cuboid_B_pose(pts, face_center - n * s.thickness / 2, rot, s.length, s.width,
                                         s.thickness, np.array([0.0, 0.0, remanence]))
        if s.magnetization == "axial":
            return kernels.ring_B_pose(pts, face_center - n * s.thickness / 2, rot, s.inner_radius,
                                       s.outer_radius, s.thickness, remanence)
        local_c, local_r, sides = self._tiles
        centers = face_center + local_c @ rot.T
        rots = np.einsum("ij,kjl->kil", rot, local_r)
        pols = np.zeros((len(sides), 3))
        pols[:, 2] = remanence
        return kernels.cuboids_B_pose(pts, np.ascontiguousarray(centers), np.ascontiguousarray(rots),
                                      sides, pols)

    def local_unit(self, points_local: np.ndarray) -> np.ndarray:
        """B (N, 3) in the sticker frame for remanence 1 T, at points (N, 3) m given in the
        sticker frame relative to the face centre (u, v, n axes)."""
        s = self.spec
        pts = np.ascontiguousarray(points_local, dtype=float)
        if self.profile is not None:
            return self._profile_unit(pts, self.profile)
        if not (s.shape == "ring" and s.magnetization == "radial"):
            pts = pts + np.array([0.0, 0.0, s.thickness / 2])  # to the body centre
        if s.shape == "disc":
            return kernels.cylinder_axial_B(pts, s.radius, s.thickness, 1.0)
        if s.shape == "rect":
            return kernels.cuboid_B(pts, s.length, s.width, s.thickness, np.array([0.0, 0.0, 1.0]))
        if s.magnetization == "axial":
            return kernels.ring_axial_B(pts, s.inner_radius, s.outer_radius, s.thickness, 1.0)
        local_c, local_r, sides = self._tiles
        pols = np.zeros((len(sides), 3))
        pols[:, 2] = 1.0
        return kernels.cuboids_B_pose(pts, np.ascontiguousarray(local_c), np.ascontiguousarray(local_r), sides, pols)

    def _profile_unit(self, pts: np.ndarray, pr: FieldProfile) -> np.ndarray:
        """Sum of the profile's slices and dipoles (sticker frame, mean remanence 1 T)."""
        s = self.spec
        out = np.zeros_like(pts)
        for k, w in enumerate(pr.layers):
            out += layer_unit(s, pts, k, len(pr.layers)) * w
        if len(pr.dipole_moments):
            out += dipole_unit(s, pts, pr.dipole_positions, pr.dipole_moments)
        return out * pr.polarity

    @staticmethod
    def _radial_tiles(s: StickerSpec):
        """Tiles of a ring around a tube, in sticker-frame coordinates (u = tube axis)."""
        ro, ri = s.outer_radius, s.inner_radius
        rm = 0.5 * (ro + ri)
        w = 2 * np.pi * rm / N_RADIAL_TILES
        radials, rots = tube_tiles(N_RADIAL_TILES)
        centers = np.array([0.0, 0.0, -ro]) + radials * rm
        sides = np.tile([w, s.thickness, ro - ri], (N_RADIAL_TILES, 1))
        return centers, np.ascontiguousarray(rots), sides


def tilted_frame(frame: np.ndarray, a: float, b: float) -> np.ndarray:
    """``frame`` rotated by a (rad) about its u axis and b (rad) about its v axis (Rodrigues)."""
    w = a * frame[:, 0] + b * frame[:, 1]
    th = np.hypot(a, b)
    if th < 1e-15:
        return frame
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    R = np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * (K @ K)
    return R @ frame


def layer_unit(s: StickerSpec, pts: np.ndarray, k: int, n_layers: int) -> np.ndarray:
    """B (N, 3) in the sticker frame of slice ``k`` of ``n_layers`` (from the approached face
    inward) magnetized at 1 T, at points (N, 3) m relative to the face centre."""
    t = s.thickness / n_layers
    p = np.ascontiguousarray(pts + np.array([0.0, 0.0, (k + 0.5) * t]))
    if s.shape == "disc":
        return kernels.cylinder_axial_B(p, s.radius, t, 1.0)
    if s.shape == "rect":
        return kernels.cuboid_B(p, s.length, s.width, t, np.array([0.0, 0.0, 1.0]))
    return kernels.ring_axial_B(p, s.inner_radius, s.outer_radius, t, 1.0)


def dipole_unit(s: StickerSpec, pts: np.ndarray, positions: np.ndarray, fractions: np.ndarray) -> np.ndarray:
    """B (N, 3) in the sticker frame of point dipoles along n at ``positions`` (M, 3) m, each
    of ``fractions`` (M,) of the moment of the whole sticker magnetized at 1 T."""
    m = np.zeros((len(fractions), 3))
    m[:, 2] = np.asarray(fractions, float) * s.volume / MU0
    return kernels.dipoles_B(np.ascontiguousarray(pts), np.ascontiguousarray(positions, dtype=float), m)
