"""A sweep's summary: ``summary.md`` (a table of every design, best first) and Pareto plots.

Plots (matplotlib, no display): accuracy (90th-percentile rig, overall) against arm
time; force range against thickness; detection range against radius. Each marks the
designs no other design beats on both figures.
"""

from __future__ import annotations

import math
from pathlib import Path

from ..units import MM
from .metrics import DesignMetrics, pareto
from .spec import SweepSpec


def _f(v: float | None, fmt: str = ".3f") -> str:
    return "-" if v is None else format(v, fmt)


def summary_lines(spec: SweepSpec, metrics: list[DesignMetrics], run: str) -> list[str]:
    """``summary.md``: the run, the accuracy-time Pareto designs, and every design, best first."""
    units = sum(m.units for m in metrics)
    lines = [f"# Sweep {run}", "",
             f"Base scene `{Path(spec.base).name}`, method `{spec.method}`, {len(metrics)} designs x "
             f"{spec.rigs} rigs (seeds {spec.rig_seed}-{spec.rig_seed + spec.rigs - 1}) x {spec.trials} trials "
             f"= {units} units. Errors in mm: each rig's mean over its ok trials; the median and "
             "90th-percentile rig per axis.", ""]
    front = sorted(pareto([(m.arm_time, m.p90()) for m in metrics]), key=lambda i: metrics[i].arm_time)
    lines += ["## Accuracy against arm time (Pareto designs)", "",
              "| design | values | p90 rig overall (mm) | arm time (s) |", "|---|---|---|---|"]
    lines += [f"| {metrics[i].design} | {metrics[i].label} | {_f(metrics[i].p90())} | {metrics[i].arm_time:.2f} |"
              for i in front]
    head = ("| design | values | median u / v / n / overall | p90 u / v / n / overall | success | arm s | "
            "fit ms | sd u / v / n | bound u / v / n | force range N | force per sd N | contact N | found to mm |")
    lines += ["", "## Every design, best 90th-percentile rig first", "", head, "|" + "---|" * 13]
    for m in sorted(metrics, key=lambda m: m.p90()):
        med = " / ".join(_f(m.error.at("median", a), ".2f") for a in ("u", "v", "n", "overall"))
        p90 = " / ".join(_f(m.error.at("p90", a), ".2f") for a in ("u", "v", "n", "overall"))
        sd = " / ".join(_f(v, ".2f") for _, v in m.sd)
        crb = " / ".join(_f(v, ".3f") for _, v in m.crb)
        lim = m.limits
        lines.append(f"| {m.design} | {m.label} | {med} | {p90} | {m.success:.0%} | {m.arm_time:.2f} | "
                     f"{m.fit_time:.1f} | {sd} | {crb} | {_f(lim.force_range, '.1f')} | "
                     f"{_f(lim.force_resolution, '.1f')} | {_f(lim.contact_resolution, '.2f')} | "
                     f"{lim.detection_range / MM:.0f} |")
    return lines


def write_summary(folder: Path, spec: SweepSpec, metrics: list[DesignMetrics], run: str) -> Path:
    path = folder / "summary.md"
    path.write_text("\n".join(summary_lines(spec, metrics, run)) + "\n")
    return path


def _value(m: DesignMetrics, key: str, default: float) -> float:
    v = dict(m.values).get(key)
    return float(v) if isinstance(v, (int, float)) else default


def write_plots(folder: Path, metrics: list[DesignMetrics], base_sizes: tuple[float, float]) -> list[Path]:
    """The three Pareto plots as PNG files in ``folder``; ``base_sizes`` (radius, thickness) mm
    of the base sticker, for designs that do not vary them."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    radius = [_value(m, "sticker.radius_mm", base_sizes[0]) for m in metrics]
    thick = [_value(m, "sticker.thickness_mm", base_sizes[1]) for m in metrics]
    plots = [
        ("pareto_accuracy_time.png", [m.arm_time for m in metrics], [m.p90() for m in metrics],
         "arm motion per trial (s)", "90th-percentile rig, overall error (mm)", (1, 1), None, ""),
        ("pareto_force_thickness.png", thick, [m.limits.force_range or 0.0 for m in metrics],
         "thickness (mm)", "force range (N)", (1, -1), radius, "radius (mm)"),
        ("pareto_detection_radius.png", radius, [m.limits.detection_range / MM for m in metrics],
         "radius (mm)", "detection range, lateral (mm)", (1, -1), thick, "thickness (mm)"),
    ]
    out = []
    for name, x_all, y_all, xl, yl, sign, c_all, cl in plots:
        keep = [i for i, y in enumerate(y_all) if math.isfinite(y)]  # a design with no ok trial has no error
        xs, ys = [x_all[i] for i in keep], [y_all[i] for i in keep]
        fig, ax = plt.subplots(figsize=(5, 4))
        if c_all is None:
            ax.scatter(xs, ys, s=14, c="0.6", label="design")
        else:
            dots = ax.scatter(xs, ys, s=14, c=[c_all[i] for i in keep], cmap="viridis", label="design")
            fig.colorbar(dots, ax=ax, label=cl)
        front = sorted(pareto([(sign[0] * x, sign[1] * y) for x, y in zip(xs, ys, strict=True)]), key=lambda i: xs[i])
        ax.plot([xs[i] for i in front], [ys[i] for i in front], "o-", c="C3", ms=4, label="Pareto")
        ax.set_xlabel(xl)
        ax.set_ylabel(yl)
        ax.legend()
        fig.tight_layout()
        fig.savefig(folder / name, dpi=120)
        plt.close(fig)
        out.append(folder / name)
    return out
