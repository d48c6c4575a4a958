"""A sweep's designs: the grid's combinations, seeded random draws, or both crossed.

A design is a numbered set of axis values. The same spec always gives the same designs
in the same order (random draws come from the spec's ``[random] seed`` alone), so a
design's index names it across runs, workers and a resumed run.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from .axes import AXES, Value
from .spec import RandomPart, SweepSpec


@dataclass(frozen=True)
class Design:
    """One point of a sweep: ``index`` and its ``values`` ((axis key, value), ...)."""

    index: int
    values: tuple[tuple[str, Value], ...]

    def get(self, key: str, default: Value | None = None) -> Value | None:
        """The value of axis ``key`` in this design, or ``default``."""
        return dict(self.values).get(key, default)

    def label(self) -> str:
        """The values in one line, e.g. ``radius_mm=10 thickness_mm=2``."""
        return " ".join(f"{k.split('.', 1)[1]}={_fmt(v)}" for k, v in self.values)


def _fmt(v: Value) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def grid_points(grid: tuple[tuple[str, tuple[Value, ...]], ...]) -> list[tuple[tuple[str, Value], ...]]:
    """Every combination of the grid's values, the last axis varying fastest."""
    if not grid:
        return [()]
    keys = [k for k, _ in grid]
    return [tuple(zip(keys, combo, strict=True)) for combo in itertools.product(*(v for _, v in grid))]


def random_points(part: RandomPart, draws: int, stream: int = 0) -> list[tuple[tuple[str, Value], ...]]:
    """``draws`` seeded draws of the random ranges: numbers uniform in [low, high] (4 decimals),
    integers uniform in low..high, choices uniform. ``stream`` separates independent sets."""
    rng = np.random.default_rng([part.seed, stream, 0x5EED5])
    out = []
    for _ in range(draws):
        point: list[tuple[str, Value]] = []
        for key, values in part.ranges:
            kind = AXES[key].kind
            if kind == "choice":
                point.append((key, str(values[int(rng.integers(len(values)))])))
            elif kind == "integer":
                point.append((key, int(rng.integers(int(values[0]), int(values[1]) + 1))))
            else:
                point.append((key, round(float(rng.uniform(float(values[0]), float(values[1]))), 4)))
        out.append(tuple(point))
    return out


def designs(spec: SweepSpec) -> list[Design]:
    """The spec's designs, numbered from 0: each grid point with its own random draws."""
    out: list[Design] = []
    for g, point in enumerate(grid_points(spec.grid)):
        extra = random_points(spec.random, spec.random.designs, g) if spec.random else [()]
        for r in extra:
            out.append(Design(len(out), point + r))
    return out
