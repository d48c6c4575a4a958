"""Reading TOML tables with one error template: the file, the key, what is allowed."""

from __future__ import annotations

import os
import tomllib
from collections.abc import Collection, Sequence
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from ..errors import ConfigError, SceneError


class TableReader:
    """Takes keys out of one TOML table, checking type and range, and refuses leftovers."""

    def __init__(self, file: str, path: str, table: object):
        """Read ``table`` (a parsed TOML table: SceneError if it is not one) found at ``path`` in ``file``."""
        if not isinstance(table, dict):
            raise SceneError(file, path, f"must be a table; instead received {type(table).__name__}")
        self.file, self.path = file, path
        self.table: dict[str, Any] = dict(table)

    def _key(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def err(self, key: str, msg: str) -> SceneError:
        """The error for ``key`` of this table, saying ``msg``."""
        return SceneError(self.file, self._key(key), msg)

    @overload
    def number(self, key: str, default: float, *, unit: str = "", minimum: float | None = None,
               maximum: float | None = None, strict_min: bool = False, integer: Literal[False] = False) -> float: ...

    @overload
    def number(self, key: str, default: int, *, unit: str = "", minimum: float | None = None,
               maximum: float | None = None, strict_min: bool = False, integer: Literal[True]) -> int: ...

    def number(self, key: str, default: float, *, unit: str = "", minimum: float | None = None,
               maximum: float | None = None, strict_min: bool = False, integer: bool = False) -> float:
        """Take number ``key`` (``default`` if absent) in ``unit``, within [``minimum``, ``maximum``]
        (``minimum`` excluded with ``strict_min``); an int with ``integer``."""
        v = self.table.pop(key, default)
        kind = "an integer" if integer else "a number"
        ok_type = isinstance(v, int) if integer else isinstance(v, (int, float))
        if isinstance(v, bool) or not ok_type:
            raise self.err(key, f"must be {kind}{' in ' + unit if unit else ''}; instead received {v!r}")
        v = int(v) if integer else float(v)
        if not np.isfinite(v):
            raise self.err(key, f"must be finite; instead received {v!r}")
        if minimum is not None and (v <= minimum if strict_min else v < minimum):
            rel = ">" if strict_min else ">="
            raise self.err(key, f"must be {rel} {minimum:g}{' ' + unit if unit else ''}; instead received {v:g}")
        if maximum is not None and v > maximum:
            raise self.err(key, f"must be <= {maximum:g}{' ' + unit if unit else ''}; instead received {v:g}")
        return v

    def vector(self, key: str, default: Sequence[float], *, unit: str = "", nonzero: bool = False) -> np.ndarray:
        """Take 3-vector ``key`` (``default`` if absent) in ``unit``; non-zero with ``nonzero``."""
        v = self.table.pop(key, default)
        if (not isinstance(v, (list, tuple)) or len(v) != 3
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)):
            raise self.err(key, f"must be a list of 3 numbers{' in ' + unit if unit else ''}; instead received {v!r}")
        a = np.array(v, dtype=float)
        if not np.all(np.isfinite(a)):
            raise self.err(key, f"must be finite; instead received {v!r}")
        if nonzero and np.linalg.norm(a) < 1e-12:
            raise self.err(key, "must be a non-zero vector")
        return a

    def string(self, key: str, default: str, choices: Collection[str] | None = None) -> str:
        """Take string ``key`` (``default`` if absent), one of ``choices`` if given."""
        v = self.table.pop(key, default)
        if not isinstance(v, str):
            raise self.err(key, f"must be a string; instead received {v!r}")
        if choices and v not in choices:
            raise self.err(key, f"must be one of {', '.join(map(repr, choices))}; instead received {v!r}")
        return v

    def sub(self, key: str) -> TableReader:
        """A reader of sub-table ``key`` (empty if absent)."""
        return TableReader(self.file, self._key(key), self.table.pop(key, {}))

    def done(self) -> None:
        """Refuse any key not taken."""
        if self.table:
            keys = ", ".join(sorted(self.table))
            raise SceneError(self.file, self.path or "scene", f"unknown key(s): {keys}")


def read_toml(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A TOML file's tables; SceneError if it cannot be read, ConfigError (with the line) if
    it is not valid TOML."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise SceneError(str(p), "file", f"cannot be read: {e.strerror}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: not valid TOML: {e}") from None
