"""Running a sweep: every (design, rig, trial) unit through the executor into a RunStore.

A unit's randomness comes from its rig seed and trial seed only; the trial seeds and
start offsets are the same for every design (common random numbers, so designs differ
by their values, not by luck). Each unit lands as one row: the run id, the design's
index and values, the rig and trial seeds, the method, every error and timing, the
Cramer-Rao bound of a `model` trial's scans, status and reason. The same spec gives
the same rows on 1 worker, many, or Ray.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..executor import run_units
from ..rundata import RunStore
from ..sensors.geometry import FingertipGeometry
from ..sim.population import MethodSpec, unit_row
from ..sim.starts import start_offsets
from ..sim.trials import run_trial
from ..spec.scene import Scene
from .axes import Value
from .build import BuiltDesign, build
from .designs import designs
from .fingertips import rig_geometries
from .spec import SweepSpec

#: the columns that name a unit in a sweep's rows
SWEEP_KEY = ("design", "rig_seed", "trial_index")


@dataclass(frozen=True)
class SweepUnit:
    """One trial of one design on one rig (picklable; built where it runs)."""

    run_id: str
    design: int
    values: tuple[tuple[str, Value], ...]
    scene: Scene
    method: MethodSpec
    rig_seed: int
    trial_index: int
    trial_seed: int
    offset: np.ndarray
    sticker: str | None
    fingertip: str = "nominal"


def run_unit(u: SweepUnit) -> dict[str, Any]:
    """The unit's row: the trial's figures (``unit_row``) with the run, design and method."""
    detail = run_trial(replace(u.scene, seed=u.rig_seed), u.method.make(), u.offset, u.trial_seed,
                       sticker_name=u.sticker, bound=True)
    detail["rig_seed"] = u.rig_seed
    row = {"run_id": u.run_id, "design": u.design, "method": u.method.name, "fingertip": u.fingertip}
    row.update(unit_row(detail, u.trial_index, u.trial_seed))
    for a in ("u", "v", "n"):  # every row has the bound's columns (None: no bound for this trial)
        row.setdefault(f"crb_{a}_mm", None)
    row.update(dict(u.values))
    return row


def run_id(spec: SweepSpec) -> str:
    """A short name of the run: a hash of what the spec asks (base scene, axes, rigs...)."""
    return hashlib.sha256(json.dumps(spec.as_record(), sort_keys=True).encode()).hexdigest()[:12]


def build_all(spec: SweepSpec) -> list[BuiltDesign]:
    """Every design built (so an impossible one is refused before any work)."""
    return [build(spec, d) for d in designs(spec)]


def rig_seeds(spec: SweepSpec) -> list[int]:
    return list(range(spec.rig_seed, spec.rig_seed + spec.rigs))


def plan_units(spec: SweepSpec, built: list[BuiltDesign],
               fingertips: dict[int, FingertipGeometry | str] | None = None) -> list[SweepUnit]:
    """Every unit of the sweep, design by design, rig by rig, trial by trial; with
    ``fingertips`` (each rig's calibrated geometry, or why its calibration failed) every
    unit localizes with its rig's geometry (the nominal one where it failed)."""
    rid = run_id(spec)
    seed = spec.base_scene().seed if spec.seed is None else spec.seed
    out = []
    for b in built:
        offsets = start_offsets(b.scene, spec.trials, seed, spec.start)
        for r in rig_seeds(spec):
            method, tip = b.method, "nominal"
            geometry = None if fingertips is None else fingertips[r]
            if isinstance(geometry, FingertipGeometry):
                method, tip = MethodSpec(method.name, {**method.kwargs, "geometry": geometry}), "calibrated"
            elif geometry is not None:
                tip = f"nominal (calibration failed: {geometry})"
            for i, off in enumerate(offsets):
                out.append(SweepUnit(rid, b.design.index, b.design.values, b.scene, method, r, i,
                                     seed * 100_003 + i, off, spec.sticker, tip))
    return out


def open_store(spec: SweepSpec, folder: str | Path, resume: bool = False) -> RunStore:
    """The run's store under ``folder`` (refused if it holds another run, unless resuming it)."""
    return RunStore(folder, SWEEP_KEY, resume=resume, meta={"sweep": spec.as_record(), "run_id": run_id(spec)})


def run_sweep(spec: SweepSpec, store: RunStore, jobs: int | None = None, ray: str | None = None,
              progress: Callable[[int, int], Any] | None = None,
              built: list[BuiltDesign] | None = None) -> list[dict[str, Any]]:
    """Run the units not yet in ``store`` (on ``jobs`` processes or on Ray), gather the rows
    into its ``results.parquet``, and return every row, sorted by design, rig and trial."""
    built = build_all(spec) if built is None else built
    tips = None
    if spec.fingertip == "calibrated":
        tips = rig_geometries(spec.base_scene(), rig_seeds(spec), store.folder, jobs=jobs, ray=ray, progress=progress)
    units = plan_units(spec, built, tips)
    done = store.done()
    todo = [u for u in units if (u.design, u.rig_seed, u.trial_index) not in done]
    run_units(run_unit, todo, jobs=jobs, ray=ray, progress=progress,
              on_result=lambda _i, row: store.append(row))
    store.finish()
    return sorted(store.rows(), key=lambda r: tuple(r[k] for k in SWEEP_KEY))
