"""What the rig's camera tells a task: a perception model stated in the scene.

The ``[perception]`` table describes an overhead depth camera's errors. A task that starts
from "vision" gets an estimate drawn from this model, never the object's true place: a
flat object's place has a lateral error (a random direction in its face plane, its size
uniform between ``lateral_min_mm`` and ``lateral_max_mm``) and a depth error along the
face's normal (normal, sd ``depth_sd_mm``, clipped at two sds). A wall such as a door is a
plane fitted to ``plane_points`` depth points (sd ``depth_sd_mm``) on a square of side
``plane_patch_mm``; an upright cylinder of catalogue radius (a bottle, a pipette) is a
circle fitted to ``cylinder_points`` points on its side facing the camera. Defaults: an
RGB-D camera about 1 m from the bench, lateral error 5 to 20 mm, depth 3 mm.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..units import MM
from .validation import TableReader


@dataclass(frozen=True)
class Perception:
    """The camera's error model (SI).

    Attributes:
        lateral_min, lateral_max: range of the lateral error's size, m (uniform).
        depth_sd: sd of a depth reading along the face's normal, m (clipped at 2 sd).
        plane_points: depth points a wall's plane is fitted to (>= 3).
        plane_patch: side of the square those points are spread over, m.
        cylinder_points: depth points an upright cylinder's axis is fitted to (>= 3).
    """

    lateral_min: float = 5 * MM
    lateral_max: float = 20 * MM
    depth_sd: float = 3 * MM
    plane_points: int = 50
    plane_patch: float = 40 * MM
    cylinder_points: int = 50


def parse_perception(r: TableReader) -> Perception:
    """The ``[perception]`` table (mm at the edge); SceneError naming the key on bad input."""
    lo = r.number("lateral_min_mm", 5.0, minimum=0.0, maximum=200.0, unit="mm")
    hi = r.number("lateral_max_mm", 20.0, minimum=0.0, maximum=200.0, unit="mm")
    if hi < lo:
        raise r.err("lateral_max_mm", f"must be >= lateral_min_mm ({lo:g}); instead received {hi:g}")
    p = Perception(
        lateral_min=lo * MM, lateral_max=hi * MM,
        depth_sd=r.number("depth_sd_mm", 3.0, minimum=0.0, maximum=50.0, unit="mm") * MM,
        plane_points=r.number("plane_points", 50, minimum=3, maximum=100000, integer=True),
        plane_patch=r.number("plane_patch_mm", 40.0, minimum=0.0, strict_min=True, maximum=2000.0, unit="mm") * MM,
        cylinder_points=r.number("cylinder_points", 50, minimum=3, maximum=100000, integer=True),
    )
    r.done()
    return p
