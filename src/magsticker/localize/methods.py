"""Method names (the command line's ``--method``) to localizers.

`make` builds the localizer of a name; an unknown name raises `ConfigError` listing
`names()`. Every estimator is imported here: one that fails to import fails this import.
"""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError
from .base import Localizer
from .model import ModelLocalizer
from .paper import Gauss1D, Gauss2D, Gauss3D, Gauss3DCode, Scan1D, Scan2D

_METHODS: dict[str, type[Localizer]] = {
    c.name: c for c in (Scan1D, Scan2D, Gauss1D, Gauss2D, Gauss3D, Gauss3DCode, ModelLocalizer)}


def names() -> list[str]:
    """The method names, in the order the command line lists them."""
    return list(_METHODS)


def make(name: str, **settings: Any) -> Localizer:
    """The localizer called ``name``, built with ``settings`` (its constructor's keywords)."""
    if name not in _METHODS:
        raise ConfigError(f"--method must be one of {', '.join(_METHODS)}; instead received {name!r}")
    return _METHODS[name](**settings)
