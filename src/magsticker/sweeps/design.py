"""Which sticker for this object? A disc design from what the object allows and the task needs.

Candidates: disc radii from half the largest radius up to it, thicknesses up to the
largest, the base scene's material. Those whose force range (physics, no simulation)
falls short of the need, or whose press the chip cannot feel, are dropped; the rest are
swept over rigs from the gripper's standoff, and the design with the best
90th-percentile rig that succeeds and keeps to the time budget is recommended, as a
scene file ready for ``localize`` and ``register``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..units import MM
from .build import BuiltDesign
from .limits import describe_limits, sticker_limits
from .metrics import DesignMetrics
from .run import build_all
from .scene_file import scene_toml
from .spec import SweepSpec, copy_tables, parse_sweep

THICKNESSES_MM = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0)  #: candidate thicknesses below the largest allowed


@dataclass(frozen=True)
class DesignNeeds:
    """What the object allows and the task needs.

    Attributes:
        max_radius: largest disc radius that fits the object's face, m.
        max_thickness: largest thickness the object and the grasp allow, m.
        force_range: the largest pressing force to be read, N.
        standoff: how far from the face localization starts (the gripper's clearance), m.
        time_budget: arm motion allowed for one localization, s.
        min_success: the fraction of trials that must localize within 2 mm.
    """

    max_radius: float
    max_thickness: float
    force_range: float
    standoff: float
    time_budget: float
    min_success: float = 0.95

    def __post_init__(self) -> None:
        for name in ("max_radius", "max_thickness", "standoff", "time_budget"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive; instead received {getattr(self, name)!r}")
        if self.force_range < 0 or not 0 <= self.min_success <= 1:
            raise ConfigError("force_range must be >= 0 N and min_success in [0, 1]")


@dataclass(frozen=True)
class Recommendation:
    """The recommended design, whether it meets every need (``met``; else ``reason``)."""

    metrics: DesignMetrics
    built: BuiltDesign
    met: bool
    reason: str


def candidate_spec(base: str, needs: DesignNeeds, method: str = "model", rigs: int = 10, rig_seed: int = 1000,
                   trials: int = 5, radii: int = 4) -> SweepSpec:
    """The sweep of candidate discs for ``needs`` on scene ``base`` (a path or shipped name)."""
    r_max = needs.max_radius / MM
    radius = sorted({round(float(r), 2) for r in np.linspace(max(r_max / 2, min(3.0, r_max)), r_max, radii)})
    t_max = needs.max_thickness / MM
    thickness = [t for t in THICKNESSES_MM if t < t_max - 1e-9] + [round(t_max, 3)]
    grid: dict[str, Any] = {"sticker.radius_mm": radius, "sticker.thickness_mm": thickness,
                            "start.standoff_mm": [round(needs.standoff / MM, 3)]}
    data = {"base": base, "method": method, "rigs": rigs, "rig_seed": rig_seed, "trials": trials, "grid": grid}
    spec = parse_sweep(data)
    if spec.base_scene().sticker().shape != "disc":
        spec = parse_sweep({**data, "grid": {"sticker.shape": ["disc"], **grid}})
    return spec


def feasible(spec: SweepSpec, needs: DesignNeeds) -> list[BuiltDesign]:
    """The candidates whose force range reaches the need and whose press is felt at all (its
    signal change reaches the contact threshold): physics only, no simulation."""
    out = []
    for b in build_all(spec):
        lim = sticker_limits(b.scene, spec.sticker)
        if (lim.force_range or 0.0) >= needs.force_range and lim.contact_resolution is not None:
            out.append(b)
    return out


def recommend(metrics: list[DesignMetrics], built: list[BuiltDesign], needs: DesignNeeds) -> Recommendation:
    """The best 90th-percentile rig among the designs that succeed and keep to the time budget
    (ties: the thinner, then the smaller); else the best overall, marked not met."""
    by_index = {b.design.index: b for b in built}
    if not metrics:
        raise ConfigError("no candidate sticker reaches the force range needed; allow a larger radius or a "
                          "stiffer elastomer")

    def size(m: DesignMetrics) -> tuple[float, float, float]:
        return (round(m.p90(), 3), _value(m, "sticker.thickness_mm"), _value(m, "sticker.radius_mm"))

    good = [m for m in metrics if m.success >= needs.min_success and m.arm_time <= needs.time_budget]
    if good:
        best = min(good, key=size)
        return Recommendation(best, by_index[best.design], True, "")
    best = min(metrics, key=size)
    why = []
    if best.success < needs.min_success:
        why.append(f"success {best.success:.0%} < {needs.min_success:.0%}")
    if best.arm_time > needs.time_budget:
        why.append(f"arm time {best.arm_time:.1f} s > {needs.time_budget:g} s")
    return Recommendation(best, by_index[best.design], False, "; ".join(why))


def _value(m: DesignMetrics, key: str) -> float:
    v = dict(m.values).get(key, 0.0)
    return float(v) if isinstance(v, (int, float)) else 0.0


def recommended_scene(rec: Recommendation, name: str) -> str:
    """The recommended design as a scene file's text (the base scene with its values)."""
    data = copy_tables(rec.built.data)
    data["name"] = name
    m = rec.metrics
    p90 = " / ".join(f"{m.error.at('p90', a) or 0:.2f}" for a in ("u", "v", "n"))
    comment = [f"Recommended by magsticker design: {m.label}.",
               f"Predicted over {m.rigs} rigs: 90th-percentile rig error u / v / n {p90} mm, success "
               f"{m.success:.0%}, arm motion {m.arm_time:.1f} s.",
               describe_limits(m.limits) + "."]
    return scene_toml(data, comment)


def write_recommendation(rec: Recommendation, path: Path, name: str) -> Path:
    path.write_text(recommended_scene(rec, name))
    return path
