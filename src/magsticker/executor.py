"""Run many independent units of work, in order, on a local process pool.

A unit is one picklable argument to a module-level function; its randomness must come
from the unit itself (a rig seed and a trial seed), never from the worker or the order,
so the same units give the same results on 1 worker or many. Results come back in the
order of the units. ``jobs=1`` runs in this process (no pool, easiest to debug).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

from .errors import ConfigError

U = TypeVar("U")
R = TypeVar("R")


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_units(fn: Callable[[U], R], units: Sequence[U], jobs: int | None = None,
              progress: Callable[[int, int], Any] | None = None, chunksize: int | None = None) -> list[R]:
    """``[fn(u) for u in units]``, on ``jobs`` processes (default: all cores).

    ``chunksize`` units travel to a worker together (default: enough for about four
    batches per worker), so that small units do not pay the pool's overhead each.
    ``progress(done, total)`` is called as batches finish, in order.
    """
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"jobs must be >= 1; instead received {jobs}")
    n = len(units)
    if jobs == 1 or n <= 1:
        out = []
        for i, u in enumerate(units):
            out.append(fn(u))
            if progress is not None:
                progress(i + 1, n)
        return out
    chunk = chunksize or max(1, n // (4 * jobs))
    out = []
    with ProcessPoolExecutor(max_workers=min(jobs, n)) as pool:
        for i, r in enumerate(pool.map(fn, units, chunksize=chunk)):
            out.append(r)
            if progress is not None:
                progress(i + 1, n)
    return out
