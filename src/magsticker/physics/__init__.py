"""Physics: exact magnet fields, the paper's equations and the soft sticker's mechanics. SI.

``kernels`` (compiled, no validation; for hot loops) under ``magnets`` (validated
objects); ``equations`` holds the paper's Eq. 2 to 4; ``mechanics`` the sticker's force,
hysteresis and deformed geometry; ``compression`` a disc pressed under the pad; ``tube``
a sticker rolled round a tube. Nothing here knows a simulated rig's truth.
"""

from .equations import (
    bz_on_axis,
    dipole_moment_disc,
    distance_from_bz,
    gaussian,
    gaussian_jacobian,
    remanence_from_surface,
)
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
