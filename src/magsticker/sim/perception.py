"""The scene's camera in simulation: estimates drawn from its `Perception` model.

A demo hands a task what this camera says, never the truth it drew from: an object's
position with a lateral error in its face plane and a depth error along its normal
(:func:`see_point`), a wall's plane fitted to noisy depth points (:func:`see_plane`), and
a box's centre from planes fitted to three of its faces (:func:`see_box`), and an upright
cylinder's axis fitted to noisy points on its side (:func:`see_cylinder`).
Every draw comes from the generator given, so a trial's estimate is reproducible.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..spec.perception import Perception


@dataclass(frozen=True)
class SeenPlane:
    """A plane the camera fitted: a point on it (3,) m and its unit normal (3,)."""

    point: np.ndarray
    normal: np.ndarray

    def project(self, p: np.ndarray) -> np.ndarray:
        """(3,) m: ``p`` moved along the plane's normal onto it."""
        p = np.asarray(p, float)
        return p - float((p - self.point) @ self.normal) * self.normal


def face_axes(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,) spanning the plane perpendicular to ``normal`` (3,)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    helper = np.array([0.0, 0.0, 1.0]) if abs(n[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    u = np.cross(helper, n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def lateral_error(p: Perception, normal: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(3,) m: a random direction in the plane perpendicular to ``normal``, its size uniform
    in [``lateral_min``, ``lateral_max``]."""
    u, v = face_axes(normal)
    a, r = rng.uniform(0.0, 2 * np.pi), rng.uniform(p.lateral_min, p.lateral_max)
    return r * (np.cos(a) * u + np.sin(a) * v)


def depth_error(p: Perception, rng: np.random.Generator) -> float:
    """A depth reading's error, m: normal with sd ``depth_sd``, clipped at two sds."""
    return float(np.clip(rng.normal(0.0, p.depth_sd), -2 * p.depth_sd, 2 * p.depth_sd))


def see_point(p: Perception, true_point: np.ndarray, normal: np.ndarray, rng: np.random.Generator,
              depth: bool = True) -> np.ndarray:
    """(3,) m: the camera's estimate of ``true_point`` on a face with unit ``normal``: a
    lateral error in the face plane, and a depth error along the normal unless ``depth`` is
    False (the depth then comes from elsewhere, e.g. :func:`see_plane`)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    out = np.asarray(true_point, float) + lateral_error(p, n, rng)
    return out + depth_error(p, rng) * n if depth else out


def see_plane(p: Perception, point: np.ndarray, normal: np.ndarray, rng: np.random.Generator) -> SeenPlane:
    """The plane through ``point`` (3,) m with unit ``normal`` (3,) as the camera fits it:
    least squares to ``plane_points`` depth points on a ``plane_patch`` square around
    ``point``, each off the plane by a normal error of sd ``depth_sd``."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    u, v = face_axes(n)
    ab = rng.uniform(-0.5, 0.5, (p.plane_points, 2)) * p.plane_patch
    pts = (np.asarray(point, float) + ab[:, :1] * u + ab[:, 1:] * v
           + rng.normal(0.0, p.depth_sd, (p.plane_points, 1)) * n)
    centre = pts.mean(axis=0)
    fitted = np.linalg.svd(pts - centre)[2][-1]
    return SeenPlane(centre, fitted if fitted @ n >= 0 else -fitted)


def see_cylinder(p: Perception, axis_xy: np.ndarray, radius: float, toward: np.ndarray,
                 rng: np.random.Generator) -> np.ndarray:
    """(2,) m: the axis of an upright cylinder of catalogue ``radius`` m at ``axis_xy`` (2,) m
    as the camera fits it: ``cylinder_points`` points on the half of its side facing the
    unit direction ``toward`` (2,) (the camera), each off the surface by a normal error of sd
    ``depth_sd``, and the circle of that radius through them (Gauss-Newton)."""
    t = np.asarray(toward, float) / np.linalg.norm(toward)
    a0 = np.arctan2(t[1], t[0])
    a = a0 + rng.uniform(-np.pi / 2, np.pi / 2, p.cylinder_points)
    r = radius + rng.normal(0.0, p.depth_sd, p.cylinder_points)
    pts = np.asarray(axis_xy, float) + r[:, None] * np.stack([np.cos(a), np.sin(a)], axis=1)
    c = pts.mean(axis=0) - t * radius * 2 / np.pi  # the mean of a half circle lies 2R/pi from its centre
    for _ in range(20):
        d = pts - c
        dist = np.linalg.norm(d, axis=1)
        jac = -d / dist[:, None]
        step = np.linalg.lstsq(jac, -(dist - radius), rcond=None)[0]
        c = c + step
        if np.linalg.norm(step) < 1e-9:
            break
    return c


def see_box(p: Perception, centre: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(3,) m: the centre of an axis-aligned box at ``centre`` (3,) m as the camera fits it:
    along each axis, where a plane fitted to one face normal to it (:func:`see_plane`) puts
    that face, less the box's catalogue half size (so only the fit's error remains)."""
    c = np.asarray(centre, float)
    out = c.copy()
    for i in range(3):
        out[i] = see_plane(p, c, np.eye(3)[i], rng).project(c)[i]
    return out
