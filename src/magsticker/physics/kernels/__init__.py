"""Exact magnet field kernels: compiled (numba), SI, no validation.

Every function takes float64 arrays in SI units (points in m, polarization J = mu0 M in
T, dipole moments in A m^2) and returns the flux density B in T. Nothing is checked: the
object API in ``physics.magnets`` validates; the hot loops of estimators call these.

A "local" kernel (``cylinder``, ``cuboid``, ``dipole``) wants points in the magnet's own
frame (origin at the body centre, cylinder axis z, magnetization +z for discs and rings).
A ``*_pose`` kernel (``posed``) wants base-frame points, the body centre and the rotation
from magnet-local to base vectors, and returns base-frame B. Points exactly on an edge,
where the closed forms diverge, return (0, 0, 0), as magpylib does. Precision near edges
and far away: docs/notes/2026-12-14-field-kernels.md.
"""

from .cuboid import _cuboid_point, cuboid_B
from .cylinder import _cylinder_point, _ring_point, cylinder_axial_B, ring_axial_B
from .dipole import dipole_B
from .posed import cuboid_B_pose, cuboids_B_pose, dipoles_B, disc_B_pose, discs_B_pose, ring_B_pose, warmup
from .special import cel, cel_pair

__all__ = ["cel", "cel_pair", "cylinder_axial_B", "ring_axial_B", "cuboid_B", "dipole_B", "disc_B_pose",
           "ring_B_pose", "cuboid_B_pose", "discs_B_pose", "cuboids_B_pose", "dipoles_B", "warmup",
           "_cylinder_point", "_ring_point", "_cuboid_point"]
