"""What the executor costs, and how it scales: the same model trials in this process, on
1 and 2 pool workers, and on a local Ray.

    python -m benchmarks.executor [--trials 40] [--rigs 4] [--no-ray]

Overhead is the pool with one worker against the same units run in this process; scaling
is 1 worker against 2; Ray is its local cluster (started before the clock runs) against the
pool with the same number of workers. Every backend's rows are checked to be the same.
"""

from __future__ import annotations

import argparse
import time

from magsticker.executor import run_units
from magsticker.sim.population import MethodSpec, run_population
from magsticker.spec.scene import load_scene


def _timed(**kw) -> tuple[float, list]:
    t0 = time.perf_counter()
    r = run_population(**kw)
    rows = [{k: v for k, v in d.items() if k not in ("compute_ms", "wall_s")} for d in r["trials_detail"]]
    return time.perf_counter() - t0, rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.executor", description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=20, help="trials per rig")
    p.add_argument("--rigs", type=int, default=4)
    p.add_argument("--no-ray", action="store_true")
    a = p.parse_args(argv)
    base = dict(scene=load_scene("paper-disc"), method=MethodSpec("model"),
                rig_seeds=list(range(1000, 1000 + a.rigs)), trials=a.trials)
    n = a.trials * a.rigs
    run_units(abs, [1, 2], jobs=2)  # warm the process pool machinery
    _timed(**{**base, "rig_seeds": [999], "trials": 2}, jobs=1)  # compiled kernels loaded here
    inproc, rows = _timed(**base, jobs=1)
    t_pool1, rows_pool1 = _pool(base, 1)
    t_pool2, rows_pool2 = _pool(base, 2)
    assert rows == rows_pool1 == rows_pool2, "the pool changed the rows"
    print(f"{n} model trials: in process {inproc:.1f} s; pool of 1 {t_pool1:.1f} s (overhead "
          f"{100 * (t_pool1 / inproc - 1):+.1f} %); pool of 2 {t_pool2:.1f} s (speed-up {t_pool1 / t_pool2:.2f}x)")
    if not a.no_ray:
        import ray

        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
        try:
            # the workers import magsticker and load the compiled kernels before the clock runs
            _timed(**{**base, "rig_seeds": [999], "trials": 4}, jobs=2, ray="auto")
            t_ray, rows_ray = _timed(**base, jobs=2, ray="auto")
        finally:
            ray.shutdown()
        assert rows_ray == rows, "Ray changed the rows"
        print(f"local Ray with 2 CPUs: {t_ray:.1f} s ({100 * (t_ray / t_pool2 - 1):+.1f} % against the pool of 2)")
    return 0


def _pool(base: dict, jobs: int) -> tuple[float, list]:
    """The units on a pool of ``jobs`` worker processes (jobs=1 forced onto a pool too)."""
    from magsticker import executor

    real = executor.run_units

    def on_pool(fn, units, jobs=None, progress=None, chunksize=None, ray=None, on_result=None, retries=2):
        j = jobs or 1
        n = len(units)
        batches = executor.plan_batches(n, j, chunksize)
        res = executor._Results(n, on_result, progress)
        executor._on_pool(fn, units, batches, res, j, retries)
        return list(res.values)

    import magsticker.sim.population as population

    population.run_units = on_pool
    try:
        return _timed(**base, jobs=jobs)
    finally:
        population.run_units = real


if __name__ == "__main__":
    raise SystemExit(main())
