"""The ideal sticker's exact field, as an estimator evaluates it thousands of times a fit.

Calls the numba kernels directly (not the object API). A sticker is described by its
face centre (3,) m, its frame (3, 3) (columns u, v, n) and its remanence (T); shape and
sizes come from the user's `StickerSpec`.
"""

from __future__ import annotations

import numpy as np

from ..physics import kernels
from ..world.scene import StickerSpec

N_RADIAL_TILES = 18  #: coarser than the truth's 36: 2x faster, and a model mismatch of its own


class StickerFieldModel:
    """B of a uniform sticker of ``spec``'s shape at any pose."""

    def __init__(self, spec: StickerSpec):
        self.spec = spec
        if spec.shape == "ring" and spec.magnetization == "radial":
            self._tiles = self._radial_tiles(spec)

    def field(self, points: np.ndarray, face_center: np.ndarray, frame: np.ndarray,
              remanence: float) -> np.ndarray:
        """B (N, 3) T in the base frame at ``points`` (N, 3) m."""
        s = self.spec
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

    @staticmethod
    def _radial_tiles(s: StickerSpec):
        """Tiles of a ring around a tube, in sticker-frame coordinates (u = tube axis)."""
        ro, ri = s.outer_radius, s.inner_radius
        rm = 0.5 * (ro + ri)
        w = 2 * np.pi * rm / N_RADIAL_TILES
        u, v, n = np.eye(3)
        centers, rots = [], []
        for k in range(N_RADIAL_TILES):
            phi = 2 * np.pi * k / N_RADIAL_TILES
            radial = np.cos(phi) * n + np.sin(phi) * np.cross(u, n)
            tangent = np.cross(u, radial)
            rots.append(np.column_stack([tangent, u, radial]))
            centers.append(-n * ro + radial * rm)
        sides = np.tile([w, s.thickness, ro - ri], (N_RADIAL_TILES, 1))
        return np.array(centers), np.array(rots), sides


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
