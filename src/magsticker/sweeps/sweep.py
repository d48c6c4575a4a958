"""One sweep from spec to report: run (or resume) its units, then its figures and files."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..units import MM
from .build import BuiltDesign
from .metrics import DesignMetrics, all_metrics
from .report import write_plots, write_summary
from .run import build_all, open_store, run_id, run_sweep
from .spec import SweepSpec


@dataclass(frozen=True)
class SweepResult:
    """A finished sweep: its rows, each design's figures, and the files written."""

    run_id: str
    rows: list[dict[str, Any]]
    metrics: list[DesignMetrics]
    results: Path
    summary: Path
    plots: list[Path]


def sweep(spec: SweepSpec, folder: str | Path, resume: bool = False, jobs: int | None = None,
          ray: str | None = None, progress: Callable[[int, int], Any] | None = None,
          built: list[BuiltDesign] | None = None) -> SweepResult:
    """Run ``spec`` (only ``built``'s designs if given) into ``folder``: ``results.parquet``
    (one row per unit), ``run.json``, ``summary.md`` and the Pareto plots. With ``resume``
    the units already in ``folder`` are not run again."""
    built = build_all(spec) if built is None else built
    store = open_store(spec, folder, resume)
    rows = run_sweep(spec, store, jobs=jobs, ray=ray, progress=progress, built=built)
    metrics = all_metrics(built, rows, spec.sticker)
    rid = run_id(spec)
    out = Path(folder)
    base = spec.base_scene().sticker(spec.sticker)
    plots = write_plots(out, metrics, (base.radius / MM, base.thickness / MM))
    return SweepResult(rid, rows, metrics, out / "results.parquet", write_summary(out, spec, metrics, rid), plots)
