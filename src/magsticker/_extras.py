"""Optional dependencies: import one, or say which pip extra installs it."""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingExtraError

#: top-level module -> (distribution on PyPI, magsticker extra that brings it)
EXTRAS: dict[str, tuple[str, str]] = {
    "mujoco": ("mujoco", "sim"),
    "franky_sim": ("franky-sim", "sim"),
    "franky": ("franky-control", "franky"),
    "panda_py": ("panda-python", "panda"),
    "mcap": ("mcap", "record"),
    "mcap_ros2": ("mcap-ros2-support", "record"),
    "rerun": ("rerun-sdk", "view"),
    "magpylib": ("magpylib", "reference"),
    "adafruit_mlx90393": ("adafruit-circuitpython-mlx90393", "adafruit"),
    "adafruit_bus_device": ("adafruit-circuitpython-busdevice", "adafruit"),
    "ray": ("ray", "cluster"),
    "pyarrow": ("pyarrow", "cluster"),
}


def require(module: str) -> ModuleType:
    """Import ``module`` (dotted names too), or raise :class:`MissingExtraError` naming the
    extra that installs it. A module that is installed but fails to import raises as is."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        root = module.split(".")[0]
        if root not in EXTRAS or (e.name or "").split(".")[0] != root:
            raise
        dist, extra = EXTRAS[root]
        raise MissingExtraError(dist, extra) from e
