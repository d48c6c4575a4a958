"""Sweep specs (TOML): a base scene, a method, rigs and trials, and the axes to vary.

``[grid]`` maps axis keys to lists of values (every combination); ``[random]`` holds
``designs`` (draws) and ``seed`` and maps axis keys to ``[low, high]`` ranges (numbers,
integers inclusive) or lists of choices (strings). With both, each grid point is crossed
with its own ``designs`` draws. Every error names the file and the key (docs/sweeps.md).
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import ConfigError, SceneError
from ..sim.population import POPULATION_PROFILE
from ..spec.scene import Scene, parse_scene, resolve_scene_path
from ..spec.truth_profile import PROFILES
from ..spec.validation import TableReader, read_toml
from .axes import AXES, METHOD_NAMES, Axis, Value

#: rig seeds from here on are for reporting (the population module's convention)
REPORT_RIG_SEED = 1000


@dataclass(frozen=True)
class RandomPart:
    """Seeded random designs: ``designs`` draws of ``ranges`` ((key, (low, high) or choices), ...)."""

    designs: int
    seed: int
    ranges: tuple[tuple[str, tuple[Value, ...]], ...]


@dataclass(frozen=True)
class SweepSpec:
    """A parsed sweep spec.

    Attributes:
        source: the spec file.
        base: the base scene file (resolved path); base_name: as the spec names it.
        base_data: the base scene's parsed TOML (human units), which designs edit.
        method: the localization method (a ``plan.method`` axis overrides it).
        rigs, rig_seed: rigs ``rig_seed .. rig_seed + rigs - 1`` per design.
        trials: trials per rig; seed: trial seed (None: the base scene's); start: start mode.
        sticker: the sticker localized (None: the first).
        fingertip: "nominal" (the fingertip as designed) or "calibrated" (each rig's
            fingertip calibrated once on the base scene, as a user would).
        profile: the rigs' truth profile (none, typical, hostile); by default the base
            scene's own, or ``typical`` if it names none, as for every population.
        grid: ((key, values), ...); random: the random part, or None.
    """

    source: str
    base: str
    base_name: str
    base_data: dict[str, Any]
    method: str
    rigs: int
    rig_seed: int
    trials: int
    seed: int | None
    start: str | None
    sticker: str | None
    fingertip: str
    profile: str
    grid: tuple[tuple[str, tuple[Value, ...]], ...]
    random: RandomPart | None

    @property
    def keys(self) -> tuple[str, ...]:
        """Every axis the sweep varies, grid first."""
        return tuple(k for k, _ in self.grid) + tuple(k for k, _ in (self.random.ranges if self.random else ()))

    def base_scene(self) -> Scene:
        """The base scene, with the sweep's truth profile."""
        return parse_scene({**copy_tables(self.base_data), "profile": self.profile}, self.base)

    def as_record(self) -> dict[str, Any]:
        """The spec as JSON-able data (what a resumed run must match; the base scene by its
        name and a hash of its contents, so a changed base scene is a different run)."""
        text = json.dumps(self.base_data, sort_keys=True, default=str)
        scene = hashlib.sha256(text.encode()).hexdigest()[:12]
        return {"base": self.base_name, "base_scene": scene, "method": self.method, "rigs": self.rigs,
                "rig_seed": self.rig_seed, "trials": self.trials, "seed": self.seed, "start": self.start,
                "sticker": self.sticker, "fingertip": self.fingertip, "profile": self.profile,
                "grid": [[k, list(v)] for k, v in self.grid],
                "random": None if self.random is None else {
                    "designs": self.random.designs, "seed": self.random.seed,
                    "ranges": [[k, list(v)] for k, v in self.random.ranges]}}


def copy_tables(data: Any) -> Any:
    if isinstance(data, dict):
        return {k: copy_tables(v) for k, v in data.items()}
    if isinstance(data, list):
        return [copy_tables(v) for v in data]
    return data


def load_sweep(path: str | os.PathLike[str]) -> SweepSpec:
    """Read and check a sweep spec; :class:`~magsticker.errors.SceneError` naming file and key."""
    return parse_sweep(read_toml(path), str(path))


def parse_sweep(data: dict[str, Any], source: str = "<memory>") -> SweepSpec:
    """Build a :class:`SweepSpec` from parsed TOML (``source`` names it in errors)."""
    r = TableReader(source, "", data)
    base_name = r.string("base", "")
    if not base_name:
        raise r.err("base", "must name a scene file or a shipped scene (e.g. 'paper-disc')")
    base = _resolve_base(base_name, source)
    base_data = read_toml(base)
    parse_scene(copy_tables(base_data), str(base))  # a bad base scene is refused here, with its own file and key
    method = r.string("method", "model", METHOD_NAMES)
    rigs = r.number("rigs", 10, minimum=1, integer=True)
    rig_seed = r.number("rig_seed", REPORT_RIG_SEED, minimum=0, integer=True)
    trials = r.number("trials", 10, minimum=1, integer=True)
    seed = r.number("seed", 0, minimum=0, integer=True) if "seed" in r.table else None
    start = r.string("start", "random", ("constant", "random")) if "start" in r.table else None
    sticker = r.string("sticker", "") or None
    fingertip = r.string("fingertip", "nominal", ("nominal", "calibrated"))
    own = str(base_data.get("profile", "none"))
    profile = r.string("profile", POPULATION_PROFILE if own == "none" else own, tuple(PROFILES))
    grid = _grid(r.sub("grid")) if "grid" in r.table else ()
    random = _random(r.sub("random")) if "random" in r.table else None
    r.done()
    if not grid and random is None:
        raise r.err("grid", "a sweep needs a [grid] or a [random] table of axes to vary")
    both = {k for k, _ in grid} & {k for k, _ in (random.ranges if random else ())}
    if both:
        raise r.err("random", f"{', '.join(sorted(both))} also in [grid]; an axis is varied in one table")
    spec = SweepSpec(source, str(base), base_name, base_data, method, rigs, rig_seed, trials, seed, start, sticker,
                     fingertip, profile, grid, random)
    _check_plan(spec)
    return spec


def _resolve_base(name: str, source: str) -> Path:
    """A base scene: a file beside the spec, else a path or a shipped scene."""
    if source != "<memory>":
        beside = Path(source).parent / name
        if beside.is_file():
            return beside
    return resolve_scene_path(name)


def _axis(r: TableReader, key: str) -> Axis:
    if key not in AXES:
        raise r.err(key, f"is not an axis a sweep varies; allowed: {', '.join(AXES)}")
    return AXES[key]


def _value(r: TableReader, key: str, axis: Axis, v: object) -> Value:
    """One value of ``axis`` (a number, an integer or one of its choices)."""
    if axis.kind == "choice":
        if not isinstance(v, str) or v not in axis.choices:
            raise r.err(key, f"values must be one of {', '.join(map(repr, axis.choices))}; instead received {v!r}")
        return v
    if axis.kind == "integer":
        if isinstance(v, bool) or not isinstance(v, int):
            raise r.err(key, f"values must be whole numbers; instead received {v!r}")
        return int(v)
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise r.err(key, f"values must be numbers; instead received {v!r}")
    return float(v)


def _list(r: TableReader, key: str) -> list[object]:
    v = r.table.pop(key)
    if not isinstance(v, list) or not v:
        raise r.err(key, f"must be a non-empty list of values; instead received {v!r}")
    return v


def _grid(r: TableReader) -> tuple[tuple[str, tuple[Value, ...]], ...]:
    out = []
    for key in list(r.table):
        axis = _axis(r, key)
        values = tuple(_value(r, key, axis, v) for v in _list(r, key))
        if len(set(values)) != len(values):
            raise r.err(key, f"values must differ; instead received {list(values)}")
        out.append((key, values))
    if not out:
        raise SceneError(r.file, r.path, "names no axis")
    return tuple(out)


def _random(r: TableReader) -> RandomPart:
    designs = r.number("designs", 10, minimum=1, maximum=100_000, integer=True)
    seed = r.number("seed", 0, minimum=0, integer=True)
    ranges = []
    for key in list(r.table):
        axis = _axis(r, key)
        values = tuple(_value(r, key, axis, v) for v in _list(r, key))
        if axis.kind != "choice" and (len(values) != 2 or not float(values[0]) <= float(values[1])):
            raise r.err(key, f"must be a range [low, high] with low <= high; instead received {list(values)}")
        ranges.append((key, values))
    if not ranges:
        raise SceneError(r.file, r.path, "names no axis besides designs and seed")
    return RandomPart(designs, seed, tuple(ranges))


def _check_plan(spec: SweepSpec) -> None:
    """The model's plan axes need every design's method to be ``model``."""
    methods = {spec.method}
    for k, v in (*spec.grid, *(spec.random.ranges if spec.random else ())):
        if k == "plan.method":
            methods = set(map(str, v))
    plan = [k for k in spec.keys if AXES[k].model_field]
    if plan and methods != {"model"}:
        raise ConfigError(f"{spec.source}: [{plan[0]}] is a setting of method 'model'; this sweep also runs "
                          f"{', '.join(sorted(methods - {'model'}))}")
