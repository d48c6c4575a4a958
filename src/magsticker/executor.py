"""Run many independent units of work on a local process pool or on Ray.

A unit is one picklable argument to a module-level function; its randomness must come
from the unit itself (a rig seed and a trial seed), never from the worker or the order,
so the same units give the same results on 1 worker, many, or a Ray cluster. Units travel
in batches (small units would pay the pool's overhead each). A batch whose worker dies is
run again (``retries`` times), and its results land exactly once: results are kept by the
unit's index, and ``on_result(index, result)`` is called once per unit, as batches finish.
``jobs=1`` without Ray runs in this process (no pool, easiest to debug). A batch runs with
one BLAS thread: the workers are the parallelism, and a threaded BLAS in each of them
oversubscribes the cores (a registration's solve took ten times longer so).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Generic, TypeVar

from threadpoolctl import threadpool_limits

from ._extras import require
from .errors import ConfigError

U = TypeVar("U")
R = TypeVar("R")


def default_jobs() -> int:
    """All the cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _run_batch(fn: Callable[[U], R], batch: list[U]) -> list[R]:
    with threadpool_limits(1, user_api="blas"):
        return [fn(u) for u in batch]


class _Results(Generic[R]):
    """Results by unit index; each lands once, and is announced once."""

    def __init__(self, n: int, on_result: Callable[[int, R], Any] | None,
                 progress: Callable[[int, int], Any] | None):
        self.values: list[Any] = [None] * n
        self.done = [False] * n
        self.count, self.n = 0, n
        self.on_result, self.progress = on_result, progress

    def land(self, indices: list[int], results: list[R]) -> None:
        for i, r in zip(indices, results, strict=True):
            if self.done[i]:
                continue
            self.values[i], self.done[i] = r, True
            self.count += 1
            if self.on_result is not None:
                self.on_result(i, r)
        if self.progress is not None:
            self.progress(self.count, self.n)


def plan_batches(n: int, jobs: int, chunksize: int | None = None) -> list[list[int]]:
    """The unit indices 0..n-1 in consecutive batches of ``chunksize`` (default: about four
    batches per worker)."""
    chunk = chunksize or max(1, n // (4 * jobs))
    return [list(range(i, min(i + chunk, n))) for i in range(0, n, chunk)]


def run_units(fn: Callable[[U], R], units: Sequence[U], jobs: int | None = None,
              progress: Callable[[int, int], Any] | None = None, chunksize: int | None = None,
              ray: str | None = None, on_result: Callable[[int, R], Any] | None = None,
              retries: int = 2) -> list[R]:
    """``[fn(u) for u in units]`` on ``jobs`` processes (default: all cores), or on Ray with
    ``ray="auto"`` (a local Ray) or ``ray="ADDRESS"`` (a running cluster).

    ``chunksize`` units travel together (default: about four batches per worker).
    ``progress(done, total)`` is called as batches finish; ``on_result(index, result)`` once
    per unit. A batch whose worker dies is run again up to ``retries`` times.
    """
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"jobs must be >= 1; instead received {jobs}")
    n = len(units)
    results: _Results[R] = _Results(n, on_result, progress)
    batches = plan_batches(n, jobs, chunksize)
    if ray is not None:
        _on_ray(fn, units, batches, results, jobs, ray, retries)
    elif jobs == 1 or n <= 1:
        for b in batches:
            results.land(b, _run_batch(fn, [units[i] for i in b]))
    else:
        _on_pool(fn, units, batches, results, jobs, retries)
    return list(results.values)


def _on_pool(fn: Callable[[U], R], units: Sequence[U], batches: list[list[int]], results: _Results[R],
             jobs: int, retries: int) -> None:
    """The batches on a local process pool; a pool broken by a dying worker is replaced and
    the batches it had not finished are run again."""
    todo = [b for b in batches]
    for _attempt in range(retries + 1):
        if not todo:
            return
        pending: dict[Future[list[R]], list[int]] = {}
        failed: list[list[int]] = []
        with ProcessPoolExecutor(max_workers=min(jobs, len(todo))) as pool:
            for b in todo:
                pending[pool.submit(_run_batch, fn, [units[i] for i in b])] = b
            while pending:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in finished:
                    b = pending.pop(f)
                    try:
                        results.land(b, f.result())
                    except BrokenProcessPool:
                        failed.append(b)
        todo = failed
    if todo:
        raise ConfigError(f"{sum(len(b) for b in todo)} units failed after {retries} retries: their "
                          "workers died each time (out of memory?)")


def _on_ray(fn: Callable[[U], R], units: Sequence[U], batches: list[list[int]], results: _Results[R],
            jobs: int, address: str, retries: int) -> None:
    """The batches as Ray tasks (Ray itself reruns a task whose worker died)."""
    ray = require("ray")
    if not ray.is_initialized():
        if address == "auto":  # "local": a new instance even where another left its address file
            ray.init(address="local", num_cpus=jobs, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    remote = ray.remote(max_retries=retries)(_run_batch)
    pending = {remote.remote(fn, [units[i] for i in b]): b for b in batches}
    while pending:
        ready, _ = ray.wait(list(pending), num_returns=1)
        for ref in ready:
            results.land(pending.pop(ref), ray.get(ref))
