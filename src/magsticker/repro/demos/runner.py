"""The demo runner: trials, seeds and the demo JSON (the module docstring of
`magsticker.repro.demos` shows it), and the registry of the demo modules."""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

from ...errors import ConfigError
from ...executor import run_units
from .media import FRAMINGS, VideoRecorder, plot_trace, use_offscreen_gl
from .population import over_rigs, rig_summary
from .results import Metrics, Task, TrialResult
from .wiring import DEFAULT_RIG

if TYPE_CHECKING:
    from ...views.target import ViewTarget

#: the paper's four demonstrations, in its order; a task exists once its module does
TASK_NAMES = ("key", "drawer", "ketchup", "pipette")


def available() -> list[str]:
    """Names of the tasks whose demo modules exist, in the paper's order."""
    return [n for n in TASK_NAMES if importlib.util.find_spec(f"{__package__}.{n}") is not None]


def load(name: str) -> Task:
    """The `Task` of ``magsticker.repro.demos.<name>`` (``<name>-baseline``: of
    ``magsticker.repro.demos.baselines.<name>``); ConfigError naming what exists otherwise."""
    if name.endswith("-baseline") and name.removesuffix("-baseline") in available():
        task = importlib.import_module(f"{__package__}.baselines.{name.removesuffix('-baseline')}").TASK
        return cast(Task, task)
    if name not in TASK_NAMES:
        raise ConfigError(f"demo: unknown task {name!r}; allowed: {', '.join(TASK_NAMES)} or all")
    if name not in available():
        raise ConfigError(f"demo: task {name!r} is not implemented in this build; available: "
                          f"{', '.join(available()) or 'none'}")
    task = getattr(importlib.import_module(f"{__package__}.{name}"), "TASK", None)
    if not isinstance(task, Task):
        raise ConfigError(f"demo: {__package__}.{name} defines no TASK")
    return task


def trial_seed(seed: int, index: int) -> int:
    """The seed of trial ``index`` of a demo run with ``seed``: distinct, reproducible."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


@dataclass(frozen=True)
class DemoUnit:
    """One trial of a demo run: the task's name, the rig's seed, the trial's seed, and the
    task's own options (keyword arguments of its ``run_trial``, e.g. the drawer's toolbox)."""

    task: str
    rig_seed: int
    trial_seed: int
    options: tuple[tuple[str, str], ...] = ()


def run_unit(u: DemoUnit) -> TrialResult:
    """Run one `DemoUnit` (module level, so a worker process can run it)."""
    return load(u.task).run_trial(u.trial_seed, None, rig_seed=u.rig_seed, **dict(u.options))


def demo_units(task: Task, trials: int, seed: int, rigs: int, first_rig: int,
               options: tuple[tuple[str, str], ...] = ()) -> list[DemoUnit]:
    """``trials`` trials on each of the rigs ``first_rig .. first_rig + rigs - 1``; trial
    ``k`` of the run (rig by rig) has the seed ``trial_seed(seed, k)``."""
    return [DemoUnit(task.name, first_rig + r, trial_seed(seed, r * trials + k), options)
            for r in range(rigs) for k in range(trials)]


def run_demo(task: Task, trials: int = 10, seed: int = 1, progress: Callable[[int, int], None] | None = None,
             video: str | None = None, out: str | None = None, rigs: int = 1, first_rig: int = DEFAULT_RIG,
             jobs: int | None = 1, view: ViewTarget | None = None,
             options: tuple[tuple[str, str], ...] = ()) -> dict:
    """Run ``trials`` trials of ``task`` on each of ``rigs`` rigs; the demo JSON (see the
    package docstring) with ``per_rig`` and ``population`` (`population.over_rigs`).

    Args:
        task: the task.
        trials: trials per rig (>= 1).
        seed: run seed (see `demo_units`).
        progress: ``progress(done, total)`` or None.
        video: a ``.gif`` path: the first trial is rendered headless into it (in this process).
        out: a folder for ``<name>.png`` (the first trial's signal), or None.
        rigs, first_rig: how many rigs, from which rig seed (>= 1000 for reported figures).
        jobs: worker processes (`magsticker.executor.run_units`); 1 runs here, None all cores.
        view: the first trial is drawn there (in this process; `trial_view.TrialView`).
        options: the task's own options, ((name, value), ...), passed to every trial.
    """
    if int(trials) < 1 or int(rigs) < 1:
        raise ConfigError(f"demo: --trials and --rigs must be >= 1; got {trials} and {rigs}")
    if video is not None and Path(video).suffix.lower() not in (".gif",):
        raise ConfigError(f"demo: --video must be a .gif file (an animated GIF needs no system "
                          f"binary); got {video!r}")
    units = demo_units(task, int(trials), int(seed), int(rigs), int(first_rig), options)
    first: list[TrialResult] = []
    if video is not None or view is not None:
        first.append(_first_trial(task, units[0], video, view))
        if progress:
            progress(1, len(units))
    rest = units[len(first):]
    done = len(first)
    results = first + run_units(run_unit, rest, jobs=jobs, chunksize=1,
                                progress=(lambda d, n: progress(done + d, len(units))) if progress else None)
    return _assemble(task, units, results, int(trials), int(seed), out, video)


def _first_trial(task: Task, unit: DemoUnit, video: str | None, view: ViewTarget | None) -> TrialResult:
    """Trial ``unit`` here, rendered into ``video`` and drawn on ``view`` (either may be None)."""
    if video is not None:
        use_offscreen_gl()
    rec = VideoRecorder(video, framing=FRAMINGS.get(task.name), title=f"demo {task.name}")
    drawn = None
    if view is not None:
        from .trial_view import TrialView

        drawn = TrialView(view)
        rec.on_attach.append(drawn.attach)
        rec.on_devices.append(drawn.observe)
    result = task.run_trial(unit.trial_seed, rec, rig_seed=unit.rig_seed, **dict(unit.options))
    rec.close()
    if drawn is not None:
        drawn.finish(result)
    return result


def _assemble(task: Task, units: list[DemoUnit], results: list[TrialResult], trials: int, seed: int,
              out: str | None, video: str | None) -> dict:
    """The demo JSON of ``results`` (one per unit, in order)."""
    details = [{"status": r.status, "reason": r.reason, "seed": u.trial_seed, "rig": u.rig_seed,
                "success": bool(r.success), **r.metrics, **({"baseline": r.baseline} if r.baseline is not None else {})}
               for u, r in zip(units, results, strict=True)]
    rig_seeds = sorted({u.rig_seed for u in units})
    per_rig = [rig_summary(s, [r for u, r in zip(units, results, strict=True) if u.rig_seed == s]) for s in rig_seeds]
    result = {
        "demo": task.name, "trials": len(units), "trials_per_rig": trials, "rigs": rig_seeds, "seed": seed,
        **({"options": dict(units[0].options)} if units and units[0].options else {}),
        "success_rate": float(np.mean([r.success for r in results])),
        "success_rule": task.success_rule,
        "metrics": summarize([r.metrics for r in results if r.status == "ok"]),
        "baseline": summarize([r.baseline for r in results if r.baseline is not None]),
        "per_rig": per_rig,
        "population": over_rigs(per_rig),
        "trials_detail": details,
    }
    if out is not None:
        first = next((r for r in results if r.trace is not None), None)
        if first is not None and first.trace is not None:
            result["figure"] = str(plot_trace(first.trace, Path(out) / f"{task.name}.png", first.baseline_trace))
    if video is not None:
        result["video"] = str(video)
    return result


def summarize(rows: list[Metrics]) -> dict[str, dict[str, float]]:
    """Mean, sd, min and max of every numeric figure over ``rows``; rates of booleans."""
    out: dict[str, dict[str, float]] = {}
    keys = [k for k in (rows[0] if rows else {}) if all(k in r for r in rows)]
    for k in keys:
        vals = [r[k] for r in rows]
        if all(isinstance(v, bool) for v in vals):
            out[k] = {"rate": float(np.mean(vals))}
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals):
            a = np.array(vals, float)
            a = a[np.isfinite(a)]
            if len(a):
                out[k] = {"mean": float(a.mean()), "sd": float(a.std(ddof=1)) if len(a) > 1 else 0.0,
                          "min": float(a.min()), "max": float(a.max())}
    return out


def headline_row(task: Task, result: dict) -> list[str]:
    """One row of the ``demo all`` table: name, trials, success, headline figures."""
    cells = [task.name, str(result["trials"]), f"{100 * result['success_rate']:.0f} %"]
    for key in task.headline:
        m, b = result["metrics"].get(key), result["baseline"].get(key)
        cells.append(f"{key}: {format_stat(m)}" + (f" (baseline {format_stat(b)})" if b else ""))
    return cells


def format_stat(m: dict[str, float] | None) -> str:
    """One `summarize` entry in words: a rate as a percentage, else mean +- sd (max)."""
    if not m:
        return "-"
    if "rate" in m:
        return f"{100 * m['rate']:.0f} %"
    mean, sd, top = (_clean(m[k]) for k in ("mean", "sd", "max"))
    return f"{mean:.3g} +- {sd:.2g} (max {top:.3g})"


def _clean(v: float) -> float:
    """Round-off (|v| < 1e-9 in the figure's unit) shows as 0, not 1.39e-16."""
    return 0.0 if abs(v) < 1e-9 else v
