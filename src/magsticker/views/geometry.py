"""Pure geometry for the views: uncertainty ellipsoids, rotations as quaternions, colours."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

#: the 95 % region of a 3-D normal: sqrt of chi-square's 95th percentile with 3 dof (2.80 sd)
SCALE_95 = float(np.sqrt(chi2.ppf(0.95, 3)))


@dataclass(frozen=True)
class Ellipsoid:
    """A confidence ellipsoid: ``half_sizes`` (3,) m along the columns of ``axes`` (3, 3)."""

    center: np.ndarray
    half_sizes: np.ndarray
    axes: np.ndarray

    @property
    def quaternion(self) -> np.ndarray:
        """(4,) x, y, z, w of ``axes``."""
        return quaternion(self.axes)


def ellipsoid_95(center: np.ndarray, covariance: np.ndarray) -> Ellipsoid:
    """The 95 % ellipsoid of a position ``center`` (3,) m with ``covariance`` (3, 3) m^2."""
    values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
    if np.linalg.det(vectors) < 0:
        vectors[:, 0] = -vectors[:, 0]
    return Ellipsoid(np.asarray(center, float), SCALE_95 * np.sqrt(np.clip(values, 0, None)), vectors)


def quaternion(rotation: np.ndarray) -> np.ndarray:
    """(4,) x, y, z, w of the rotation (3, 3) nearest ``rotation`` (a frame's columns)."""
    u, _, vt = np.linalg.svd(np.asarray(rotation, float))
    r = u @ vt
    if np.linalg.det(r) < 0:
        r = u @ np.diag([1, 1, -1]) @ vt
    return Rotation.from_matrix(r).as_quat()


def field_colors(norm_T: np.ndarray, full_scale_T: float) -> np.ndarray:
    """(N, 3) uint8 colours of |B| ``norm_T`` (N,) T, viridis from 0 to ``full_scale_T`` T."""
    from matplotlib import colormaps

    x = np.clip(np.asarray(norm_T, float) / full_scale_T, 0.0, 1.0)
    rgb: np.ndarray = (colormaps["viridis"](x)[:, :3] * 255).astype(np.uint8)
    return rgb


def frame_with_normal(frame: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """``frame`` turned so its third column is ``normal`` (the smallest turn)."""
    n = normal / np.linalg.norm(normal)
    u = frame[:, 0] - (frame[:, 0] @ n) * n
    u /= np.linalg.norm(u)
    return np.column_stack([u, np.cross(n, u), n])

