"""The demo runner shared by the paper's four tasks (Section VI): trials, seeds, the demo
JSON of DESIGN.md, the figure of the signal through a task, and a headless video.

A task module ``magsticker.tasks.<name>`` defines ``TASK = Task(...)``: a name, a
``run_trial(trial_seed, recorder) -> TrialResult`` that builds its own world, runs the
task once *with* magnetic feedback and once as the baseline without it (same world,
same seed), and scores both from the simulation's truth (the task logic never reads
it). :func:`run_demo` runs the trials and assembles::

    {"demo": "drawer", "trials": 10, "seed": 1, "success_rate": 1.0,
     "metrics": {"box_displacement_mm": {"mean": .., "sd": .., "max": ..}, ...},
     "baseline": {... the same figures without magnetic feedback ...},
     "trials_detail": [{"status": "ok", "reason": "", "seed": .., "success": true, ...}]}

Metric keys carry their units (``_mm``, ``_g``, ``_mL``, ``_s``, ``_N``, ``_uT``) and
are in human units: this is an edge of the package.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError

# Videos render offscreen; MuJoCo picks its GL backend when it is first imported.
os.environ.setdefault("MUJOCO_GL", "egl")

#: the paper's four demonstrations, in its order; a task exists once its module does
TASK_NAMES = ("key", "drawer", "ketchup", "pipette")
VIDEO_FPS = 12.0  #: frames per second of simulated time in a demo video
VIDEO_SIZE = (240, 320)  #: height, width in pixels
VIDEO_MAX_FRAMES = 600  #: a video stops growing here (50 s of simulated time at 12 fps)


# -------------------------------------------------------------------------- results
@dataclass
class Trace:
    """The signal through one run, for the figure (human units: it is drawn).

    Attributes:
        x: (N,) abscissa, in ``x_label``'s unit (time s, push distance mm...).
        x_label: axis label with its unit.
        signals: label -> (N,) values, uT (the magnetometer's channels).
        aux: label -> (N,) values on a second axis (gap mm, force N...), label with unit.
        events: (x, label) marks: contact, stop, grasp, ...
        title: one line.
    """

    x: np.ndarray
    x_label: str
    signals: dict = field(default_factory=dict)
    aux: dict = field(default_factory=dict)
    events: list = field(default_factory=list)
    title: str = ""


@dataclass
class TrialResult:
    """One trial: the run with magnetic feedback and its baseline on the same world.

    Attributes:
        status: "ok" (the task ran to its end), "failed" (it refused or broke off: never a
            move on an untrusted estimate), as in the localization JSON.
        reason: why, in words, when not ok.
        success: the task's own success criterion (stated in its module).
        metrics: figures with units in their keys, human units.
        baseline: the same figures for the run without magnetic feedback, or None.
        trace: the signal through the magnetic run (figure), or None.
        baseline_trace: the same for the baseline, or None.
    """

    status: str
    success: bool
    metrics: dict
    reason: str = ""
    baseline: dict | None = None
    trace: Trace | None = None
    baseline_trace: Trace | None = None


@dataclass
class Task:
    """A demonstration.

    Attributes:
        name: the ``magsticker demo`` name.
        title: one line for tables and figures.
        run_trial: ``run_trial(trial_seed, recorder) -> TrialResult``; ``recorder`` is a
            :class:`VideoRecorder` to attach to the world, or None.
        success_rule: the success criterion in words (goes into the JSON).
        headline: metric keys shown in the ``demo all`` table.
    """

    name: str
    title: str
    run_trial: Callable
    success_rule: str
    headline: tuple = ()


# -------------------------------------------------------------------------- registry
def available() -> list[str]:
    """Names of the tasks whose modules exist, in the paper's order."""
    return [n for n in TASK_NAMES if importlib.util.find_spec(f"{__package__}.{n}") is not None]


def load(name: str) -> Task:
    """The `Task` of ``magsticker.tasks.<name>``; ConfigError naming what exists otherwise."""
    if name not in TASK_NAMES:
        raise ConfigError(f"demo: unknown task {name!r}; allowed: {', '.join(TASK_NAMES)} or all")
    if name not in available():
        raise ConfigError(f"demo: task {name!r} is not implemented in this build; available: "
                          f"{', '.join(available()) or 'none'}")
    task = getattr(importlib.import_module(f"{__package__}.{name}"), "TASK", None)
    if not isinstance(task, Task):
        raise ConfigError(f"demo: magsticker.tasks.{name} defines no TASK")
    return task


def trial_seed(seed: int, index: int) -> int:
    """The seed of trial ``index`` of a demo run with ``seed``: distinct, reproducible."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])


# -------------------------------------------------------------------------- runner
def run_demo(task: Task, trials: int = 10, seed: int = 1, progress=None, video: str | None = None,
             out: str | None = None) -> dict:
    """Run ``trials`` trials of ``task``; the demo JSON (see the module docstring).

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
    results, details = [], []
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
        if first is not None:
            result["figure"] = str(plot_trace(first.trace, Path(out) / f"{task.name}.png", first.baseline_trace))
    if video is not None:
        result["video"] = str(video)
    return result


def summarize(rows: list[dict]) -> dict:
    """Mean, sd, min and max of every numeric figure over ``rows``; rates of booleans."""
    out: dict = {}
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
        cells.append(f"{key}: {_stat(m)}" + (f" (baseline {_stat(b)})" if b else ""))
    return cells


def _stat(m: dict | None) -> str:
    if not m:
        return "-"
    if "rate" in m:
        return f"{100 * m['rate']:.0f} %"
    return f"{m['mean']:.3g} +- {m['sd']:.2g} (max {m['max']:.3g})"


# -------------------------------------------------------------------------- figure
def plot_trace(trace: Trace, path, baseline: Trace | None = None) -> Path:
    """A PNG of the signal through the task (like the paper's Figures 6 to 9)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 3.6))
    for label, y in trace.signals.items():
        ax.plot(trace.x, y, lw=1.2, label=label)
    if baseline is not None:
        for label, y in baseline.signals.items():
            ax.plot(baseline.x, y, lw=1.0, ls=":", color="k", label=f"{label}, baseline")
    ax.set_xlabel(trace.x_label)
    ax.set_ylabel("field, uT")
    for x, label in trace.events:
        ax.axvline(x, color="0.4", lw=0.8, ls="--")
        ax.text(x, ax.get_ylim()[1], label, rotation=90, va="top", ha="right", fontsize=7)
    if trace.aux:
        ax2 = ax.twinx()
        for i, (label, y) in enumerate(trace.aux.items()):
            ax2.plot(trace.x, y, lw=1.0, color=f"C{i + 3}", label=label)
        ax2.set_ylabel(", ".join(trace.aux))
        ax2.legend(loc="lower right", fontsize=7)
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(trace.title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# -------------------------------------------------------------------------- video
class VideoRecorder:
    """Headless frames of a `MujocoWorld` (``MUJOCO_GL=egl``) at ``VIDEO_FPS`` of simulated
    time, written as an animated GIF on :meth:`close`.

    Args:
        path: the ``.gif`` to write.
        fps: frames per simulated second.
    """

    def __init__(self, path, fps: float = VIDEO_FPS):
        self.path, self.fps = Path(path), float(fps)
        self.frames: list[np.ndarray] = []
        self._renderer = None
        self._camera = None
        self._next = 0.0

    def attach(self, world, lookat, distance: float = 0.6, azimuth: float = 150.0,
               elevation: float = -25.0) -> None:
        """Start recording ``world``, a free camera aimed at ``lookat`` (3,) m from ``distance`` m
        (azimuth and elevation in degrees)."""
        import mujoco

        h, w = VIDEO_SIZE
        self._world = world
        try:
            self._renderer = mujoco.Renderer(world.model, height=h, width=w)
        except Exception as e:  # mujoco.FatalError: no GL context
            raise ConfigError(f"demo --video: MuJoCo cannot render offscreen ({e}); set MUJOCO_GL=egl "
                              "before mujoco is first imported") from None
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = np.asarray(lookat, float)
        cam.distance, cam.azimuth, cam.elevation = float(distance), float(azimuth), float(elevation)
        self._camera = cam
        self._next = world.time
        world.add_post_step(self._on_step)

    def _on_step(self, t: float) -> None:
        if t + 1e-9 < self._next or len(self.frames) >= VIDEO_MAX_FRAMES:
            return
        self._next = t + 1.0 / self.fps
        self._renderer.update_scene(self._world.data, camera=self._camera)
        self.frames.append(self._renderer.render().copy())

    def close(self) -> Path | None:
        """Write the GIF (if any frame was taken) and free the renderer."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if not self.frames:
            return None
        from PIL import Image

        self.path.parent.mkdir(parents=True, exist_ok=True)
        imgs = [Image.fromarray(f) for f in self.frames]
        imgs[0].save(self.path, save_all=True, append_images=imgs[1:], duration=int(math.ceil(1000 / self.fps)),
                     loop=0, optimize=False)
        return self.path
