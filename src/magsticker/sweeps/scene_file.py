"""Writing a scene's TOML tables back to a scene file (what ``load_scene`` reads).

Scene files hold strings, numbers, booleans, lists of numbers, tables and the
``[[sticker]]`` array of tables; that is all this writes (anything else is a TypeError).
"""

from __future__ import annotations

import json
import math
from typing import Any


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise TypeError(f"a scene value must be finite; instead received {v!r}")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string: JSON's escapes are TOML's
    if isinstance(v, list):
        return "[" + ", ".join(_scalar(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} {v!r} to a scene file")


def _table(name: str, table: dict[str, Any], header: str, out: list[str]) -> None:
    plain = {k: v for k, v in table.items() if not _is_table(v)}
    out += ["", header] if header else []
    out += [f"{_key(k)} = {_scalar(v)}" for k, v in plain.items()]
    for k, v in table.items():
        path = f"{name}.{_key(k)}" if name else _key(k)
        if isinstance(v, dict):
            _table(path, v, f"[{path}]", out)
        elif _is_table(v):
            for item in v:
                _table(path, item, f"[[{path}]]", out)


def _is_table(v: Any) -> bool:
    return isinstance(v, dict) or (isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v))


def _key(k: str) -> str:
    return k if k.replace("_", "").replace("-", "").isalnum() else json.dumps(k)


def scene_toml(data: dict[str, Any], comment: list[str] | None = None) -> str:
    """``data`` (parsed scene TOML) as TOML text, after ``comment`` lines (``# `` added)."""
    out = [f"# {line}" for line in comment or []]
    _table("", data, "", out)
    return "\n".join(out).lstrip("\n") + "\n"
