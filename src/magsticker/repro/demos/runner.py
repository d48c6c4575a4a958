"""The demo runner: trials, seeds and the demo JSON (the module docstring of
`magsticker.repro.demos` shows it), and the registry of the demo modules."""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ...errors import ConfigError
from .media import VideoRecorder, plot_trace, use_offscreen_gl
from .results import Metrics, Task, TrialResult

#: the paper's four demonstrations, in its order; a task exists once its module does
TASK_NAMES = ("key", "drawer", "ketchup", "pipette")


def available() -> list[str]:
    """Names of the tasks whose demo modules exist, in the paper's order."""
    return [n for n in TASK_NAMES if importlib.util.find_spec(f"{__package__}.{n}") is not None]


def load(name: str) -> Task:
    """The `Task` of ``magsticker.repro.demos.<name>``; ConfigError naming what exists otherwise."""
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


def run_demo(task: Task, trials: int = 10, seed: int = 1, progress: Callable[[int, int], None] | None = None,
             video: str | None = None, out: str | None = None) -> dict:
    """Run ``trials`` trials of ``task``; the demo JSON (see the package docstring).

    Args:
        task: the task.
        trials: number of trials (>= 1).
        seed: run seed; trial k runs with ``trial_seed(seed, k)``.
        progress: ``progress(done, total)`` or None.
        video: a ``.gif`` path: the first trial is rendered headless into it.
        out: a folder for ``<name>.png`` (the first trial's signal), or None.
    """
    if int(trials) < 1:
        raise ConfigError(f"demo: --trials must be >= 1; got {trials}")
    if video is not None and Path(video).suffix.lower() not in (".gif",):
        raise ConfigError(f"demo: --video must be a .gif file (an animated GIF needs no system "
                          f"binary); got {video!r}")
    if video is not None:
        use_offscreen_gl()
    results: list[TrialResult] = []
    details = []
    for k in range(int(trials)):
        s = trial_seed(seed, k)
        rec = VideoRecorder(video) if (video is not None and k == 0) else None
        r = task.run_trial(s, rec)
        if rec is not None:
            rec.close()
        results.append(r)
        details.append({"status": r.status, "reason": r.reason, "seed": s, "success": bool(r.success),
                        **r.metrics, **({"baseline": r.baseline} if r.baseline is not None else {})})
        if progress:
            progress(k + 1, int(trials))
    result = {
        "demo": task.name, "trials": int(trials), "seed": int(seed),
        "success_rate": float(np.mean([r.success for r in results])),
        "success_rule": task.success_rule,
        "metrics": summarize([r.metrics for r in results if r.status == "ok"]),
        "baseline": summarize([r.baseline for r in results if r.baseline is not None]),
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
