"""Method names (the command line's ``--method``) to localizers."""

from __future__ import annotations

from ..errors import ConfigError
from .paper import Gauss1D, Gauss2D, Gauss3D, Gauss3DCode, Scan1D, Scan2D

_METHODS = {c.name: c for c in (Scan1D, Scan2D, Gauss1D, Gauss2D, Gauss3D, Gauss3DCode)}


def register(cls) -> None:
    _METHODS[cls.name] = cls


def names() -> list[str]:
    _load_optional()
    return list(_METHODS)


def _load_optional() -> None:
    try:
        from .model import ModelLocalizer
    except ImportError:
        return
    _METHODS.setdefault(ModelLocalizer.name, ModelLocalizer)


def make(name: str, **kw):
    _load_optional()
    if name not in _METHODS:
        raise ConfigError(f"--method must be one of {', '.join(_METHODS)}; instead received {name!r}")
    return _METHODS[name](**kw)
