"""A design made concrete: the base scene's TOML with the design's values, and its method.

The design's scene keys are written into the base scene's tables (the sweep's sticker,
``[sensor]``, ``[start]``, ``[arm]``) and parsed as any scene file is, so an impossible
design (a ring whose inner radius exceeds its outer one, sensor settings the chip
forbids) is refused with the spec, the design and the key.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError, SceneError
from ..localize.model import ModelConfig
from ..sim.population import MethodSpec
from ..spec.scene import Scene, parse_scene
from .axes import AXES, SHAPE_KEYS
from .designs import Design
from .spec import SweepSpec, copy_tables


@dataclass(frozen=True)
class BuiltDesign:
    """A design ready to run: its ``scene`` (its own values in), ``method`` and scene TOML ``data``."""

    design: Design
    scene: Scene
    method: MethodSpec
    data: dict[str, Any]


def _sticker_table(data: dict[str, Any], name: str | None, source: str) -> dict[str, Any]:
    raw = data.get("sticker", [])
    tables = [raw] if isinstance(raw, dict) else list(raw)
    if not tables:
        raise ConfigError(f"{source}: the base scene has no sticker to vary")
    if name is None:
        return tables[0]
    for t in tables:
        if t.get("name") == name:
            return t
    raise ConfigError(f"{source}: [sticker] the base scene has no sticker named {name!r}")


def scene_data(spec: SweepSpec, design: Design) -> dict[str, Any]:
    """The base scene's TOML (human units) with ``design``'s scene values written in."""
    data = copy_tables(spec.base_data)
    data["profile"] = spec.profile
    sticker = _sticker_table(data, spec.sticker, spec.source)
    for key, value in design.values:
        table, field = key.split(".", 1)
        if table == "plan":
            continue
        if table == "sticker":
            if field == "shape" and value != sticker.get("shape", "disc"):
                for k in (k for shape, keys in SHAPE_KEYS.items() if shape != value for k in keys):
                    sticker.pop(k, None)
            sticker[field] = value
        else:
            data.setdefault(table, {})[field] = value
    return data


def method_of(spec: SweepSpec, design: Design) -> MethodSpec:
    """The design's localization method, its plan values as the model's settings."""
    name = str(design.get("plan.method", spec.method))
    fields: dict[str, Any] = {AXES[k].model_field: (int(v) if AXES[k].kind == "integer" else float(v) * AXES[k].to_si)
              for k, v in design.values if AXES[k].model_field}
    if not fields:
        return MethodSpec(name)
    try:
        return MethodSpec(name, {"config": ModelConfig(**fields)})
    except ConfigError as e:
        raise ConfigError(f"{spec.source}: design {design.index} ({design.label()}): {e}") from None


def build(spec: SweepSpec, design: Design) -> BuiltDesign:
    """``design`` as a scene and a method; ConfigError (spec, design, key) if impossible."""
    data = scene_data(spec, design)
    try:
        scene = parse_scene(copy_tables(data), spec.base)
    except (ConfigError, SceneError) as e:
        raise ConfigError(f"{spec.source}: design {design.index} ({design.label()}): {e}") from None
    method = method_of(spec, design)
    method.make()  # a method that refuses its settings is refused before any work
    return BuiltDesign(design, scene, method, data)
