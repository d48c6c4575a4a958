"""The executor: the same rows from 1 or 2 local workers and from Ray, a dead worker's
units run again and landing once, and an interrupted run resumed to the same rows."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from magsticker.errors import ConfigError
from magsticker.executor import run_units
from magsticker.rundata import RunStore
from magsticker.sim.population import UNIT_KEY, MethodSpec, run_population
from magsticker.spec.scene import load_scene

SCENE = load_scene("paper-disc")
RIGS = [1000, 1001, 1002]


def _rows(result):
    return [{k: v for k, v in d.items() if k not in ("compute_ms", "wall_s")} for d in result["trials_detail"]]


def square(x: int) -> int:
    return x * x


def die_once(args: tuple[int, str]) -> int:
    """Kills its worker the first time unit 3 runs (a marker file remembers), as an
    out-of-memory kill or a lost node would."""
    x, marker = args
    if x == 3 and not Path(marker).exists():
        Path(marker).write_text("died")
        os._exit(1)
    return x * x


def blas_threads(_: int) -> list[int]:
    from threadpoolctl import threadpool_info

    return [int(lib["num_threads"]) for lib in threadpool_info() if lib["user_api"] == "blas"]


def test_a_batch_runs_with_one_blas_thread_here_and_in_the_workers():
    for jobs in (1, 2):
        threads = run_units(blas_threads, list(range(4)), jobs=jobs)
        assert all(t and set(t) == {1} for t in threads), (jobs, threads)


def test_units_keep_their_order_and_land_once(tmp_path):
    seen = []
    out = run_units(square, list(range(20)), jobs=2, on_result=lambda i, r: seen.append(i))
    assert out == [x * x for x in range(20)] and sorted(seen) == list(range(20))


def test_a_worker_killed_mid_run_loses_and_duplicates_nothing(tmp_path):
    marker = str(tmp_path / "marker")
    seen = []
    units = [(x, marker) for x in range(12)]
    out = run_units(die_once, units, jobs=2, chunksize=2, on_result=lambda i, r: seen.append(i))
    assert Path(marker).exists()  # a worker did die
    assert out == [x * x for x in range(12)]
    assert sorted(seen) == list(range(12))  # each unit announced exactly once


def test_a_unit_that_always_kills_its_worker_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="failed after 1 retries"):
        run_units(os._exit, [1, 1], jobs=2, retries=1)


def test_the_same_rows_from_one_and_two_workers_a_local_ray_and_a_two_node_cluster():
    # one test, so that two Ray instances never run at once on the test machine
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    kw = dict(rig_seeds=RIGS, trials=2)
    one = run_population(SCENE, MethodSpec("gauss-2d"), jobs=1, **kw)
    two = run_population(SCENE, MethodSpec("gauss-2d"), jobs=2, **kw)
    try:
        on_ray = run_population(SCENE, MethodSpec("gauss-2d"), jobs=2, ray="auto", **kw)
    finally:
        ray.shutdown()
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    cluster.add_node(num_cpus=1)
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        on_cluster = run_population(SCENE, MethodSpec("gauss-2d"), jobs=2, ray=cluster.address, **kw)
    finally:
        ray.shutdown()
        cluster.shutdown()
    assert _rows(one) == _rows(two) == _rows(on_ray) == _rows(on_cluster)


def test_an_interrupted_run_resumed_gives_the_same_rows_and_runs_only_the_rest(tmp_path):
    pytest.importorskip("pyarrow")
    meta = {"scene": "paper-disc", "method": "gauss-2d"}
    full = run_population(SCENE, MethodSpec("gauss-2d"), rig_seeds=RIGS, trials=2,
                          store=RunStore(tmp_path / "full", UNIT_KEY, meta=meta))
    # an interrupted run: its first rig landed, then it stopped
    part = RunStore(tmp_path / "cut", UNIT_KEY, meta=meta, flush_every=1)
    run_population(SCENE, MethodSpec("gauss-2d"), rig_seeds=RIGS[:1], trials=2, store=part)
    ran = []
    resumed_store = RunStore(tmp_path / "cut", UNIT_KEY, resume=True, meta=meta)
    resumed = run_population(SCENE, MethodSpec("gauss-2d"), rig_seeds=RIGS, trials=2, store=resumed_store,
                             progress=lambda done, total: ran.append(total))
    assert _rows(resumed) == _rows(full)
    assert ran and ran[-1] == 4  # the first rig's 2 trials were not run again
    rows = resumed_store.rows()
    assert len(rows) == 6 and len({(r["rig_seed"], r["trial_index"]) for r in rows}) == 6
    with pytest.raises(ConfigError, match="holds a run already"):
        RunStore(tmp_path / "cut", UNIT_KEY, meta=meta)
    with pytest.raises(ConfigError, match="that run was"):
        RunStore(tmp_path / "cut", UNIT_KEY, resume=True, meta={**meta, "method": "model"})
