"""magsticker: find and feel objects through soft magnetic stickers.

The public API, enough to localize a sticker in simulation or on hardware::

    import magsticker as ms

    scene = ms.load_scene("paper-disc")
    world = ms.FastWorld.at_start(scene, trial_seed=0)
    method = ms.make_method("model")
    result = method.localize(world.arm, world.magnetometer, ms.user_view(scene.sticker()))

Everything else lives in the subpackages (see docs/architecture.md). Names load on first
use, so ``import magsticker`` stays cheap.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__

if TYPE_CHECKING:
    from .errors import ConfigError, EstimateError, MagstickerError, SceneError, SensorError
    from .localize.base import Localization, Localizer
    from .localize.methods import make as make_method
    from .localize.methods import names as method_names
    from .robots.base import Arm, Gripper
    from .robots.pose import Pose
    from .sensors.base import Magnetometer, Sample
    from .sim.fast_world import FastWorld
    from .spec.scene import Scene, load_scene
    from .spec.sticker import StickerSpec, user_view

#: public name -> (module, attribute)
_PUBLIC = {
    "load_scene": ("spec.scene", "load_scene"),
    "Scene": ("spec.scene", "Scene"),
    "StickerSpec": ("spec.sticker", "StickerSpec"),
    "user_view": ("spec.sticker", "user_view"),
    "FastWorld": ("sim.fast_world", "FastWorld"),
    "make_method": ("localize.methods", "make"),
    "method_names": ("localize.methods", "names"),
    "Localization": ("localize.base", "Localization"),
    "Localizer": ("localize.base", "Localizer"),
    "Arm": ("robots.base", "Arm"),
    "Gripper": ("robots.base", "Gripper"),
    "Pose": ("robots.pose", "Pose"),
    "Magnetometer": ("sensors.base", "Magnetometer"),
    "Sample": ("sensors.base", "Sample"),
    "MagstickerError": ("errors", "MagstickerError"),
    "ConfigError": ("errors", "ConfigError"),
    "SceneError": ("errors", "SceneError"),
    "SensorError": ("errors", "SensorError"),
    "EstimateError": ("errors", "EstimateError"),
}

__all__ = [
    "__version__",
    "load_scene",
    "Scene",
    "StickerSpec",
    "user_view",
    "FastWorld",
    "make_method",
    "method_names",
    "Localization",
    "Localizer",
    "Arm",
    "Gripper",
    "Pose",
    "Magnetometer",
    "Sample",
    "MagstickerError",
    "ConfigError",
    "SceneError",
    "SensorError",
    "EstimateError",
]


def __getattr__(name: str) -> Any:
    try:
        module, attr = _PUBLIC[name]
    except KeyError:
        raise AttributeError(f"module 'magsticker' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f"{__name__}.{module}"), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
