"""Physics: exact magnet fields (kernels, objects) and the paper's equations.

Layers: ``kernels`` (compiled, SI, no validation; for hot loops) under
``magnets`` (validated objects). ``equations`` holds the paper's Eq. 2 to 4.
"""

from .equations import (bz_on_axis, dipole_moment_disc, distance_from_bz, gaussian, gaussian_jacobian,
    remanence_from_surface)
from .magnets import Dipole, Disc, MagnetGroup, Rect, Ring

__all__ = [
    "Dipole",
    "Disc",
    "MagnetGroup",
    "Rect",
    "Ring",
    "bz_on_axis",
    "dipole_moment_disc",
    "distance_from_bz",
    "gaussian",
    "gaussian_jacobian",
    "remanence_from_surface",
]
