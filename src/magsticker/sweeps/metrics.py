"""Each design's figures, from its rows: accuracy over rigs, success, time, and its limits.

A rig's error on an axis is its mean over the rig's trials that are ``ok``; the design's
figure is the median, 90th-percentile and worst rig. Success counts trials ``ok`` with
an overall error under 2 mm, over all trials. Arm time and fit time are medians over
trials; ``sd`` is the median of the method's own reported sd (its predicted error), and
``crb`` the median Cramer-Rao bound of the trials' scans (what the chip's noise alone allows).
Lengths in mm and times in s here: these are report figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .axes import Value
from .build import BuiltDesign
from .limits import StickerLimits, sticker_limits

AXES = ("u", "v", "n", "overall")
SUCCESS_MM = 2.0


@dataclass(frozen=True)
class RigStats:
    """Per axis ((axis, mm or None), ...) over rigs: the median, 90th-percentile and worst rig."""

    median: tuple[tuple[str, float | None], ...]
    p90: tuple[tuple[str, float | None], ...]
    worst: tuple[tuple[str, float | None], ...]

    def at(self, which: str, axis: str) -> float | None:
        """``which`` ("median", "p90" or "worst") rig's mean error on ``axis``, mm."""
        return dict(getattr(self, which)).get(axis)


@dataclass(frozen=True)
class DesignMetrics:
    """One design's figures.

    Attributes:
        design: its index; values: ((axis key, value), ...); label: the values in one line.
        units: its rows; rigs: rigs with rows.
        error: per-axis error over rigs (:class:`RigStats`), mm.
        sd: ((axis, mm), ...) the method's median reported sd.
        crb: ((axis, mm), ...) the median Cramer-Rao bound (None: no `model` trial ok).
        success: fraction of trials ok and under 2 mm.
        arm_time: median arm motion per trial, s; fit_time: median fit time per trial, ms.
        statuses: ((status, count), ...).
        limits: the design's physical limits (:class:`~magsticker.sweeps.limits.StickerLimits`).
    """

    design: int
    values: tuple[tuple[str, Value], ...]
    label: str
    units: int
    rigs: int
    error: RigStats
    sd: tuple[tuple[str, float | None], ...]
    crb: tuple[tuple[str, float | None], ...]
    success: float
    arm_time: float
    fit_time: float
    statuses: tuple[tuple[str, int], ...]
    limits: StickerLimits

    def p90(self, axis: str = "overall") -> float:
        """The 90th-percentile rig's error on ``axis``, mm (inf if no rig has an ok trial)."""
        v = self.error.at("p90", axis)
        return float("inf") if v is None else v


def _rig_stats(rows: list[dict[str, Any]]) -> RigStats:
    per_rig: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        per_rig.setdefault(int(r["rig_seed"]), []).append(r)
    out: dict[str, list[tuple[str, float | None]]] = {"median": [], "p90": [], "worst": []}
    for a in AXES:
        means = [np.mean(v) for v in ([r[f"error_{a}_mm"] for r in rs if r["status"] == "ok"
                                       and r[f"error_{a}_mm"] is not None] for rs in per_rig.values()) if v]
        m = np.array(means, float)
        for which, f in (("median", np.median), ("p90", lambda x: np.percentile(x, 90)), ("worst", np.max)):
            out[which].append((a, float(f(m)) if len(m) else None))
    return RigStats(tuple(out["median"]), tuple(out["p90"]), tuple(out["worst"]))


def _median(values: list[Any]) -> float | None:
    v = [float(x) for x in values if x is not None]
    return float(np.median(v)) if v else None


def design_metrics(built: BuiltDesign, rows: list[dict[str, Any]], sticker: str | None = None) -> DesignMetrics:
    """The figures of ``built`` from its ``rows`` (the sweep's rows of this design)."""
    ok = [r for r in rows if r["status"] == "ok"]
    hits = sum(1 for r in ok if r["error_overall_mm"] is not None and r["error_overall_mm"] < SUCCESS_MM)
    success = hits / max(len(rows), 1)
    statuses = tuple((s, sum(1 for r in rows if r["status"] == s)) for s in ("ok", "not_found", "failed"))
    return DesignMetrics(
        design=built.design.index, values=built.design.values, label=built.design.label(), units=len(rows),
        rigs=len({r["rig_seed"] for r in rows}), error=_rig_stats(rows),
        sd=tuple((a, _median([r[f"sd_{a}_mm"] for r in ok])) for a in ("u", "v", "n")),
        crb=tuple((a, _median([r.get(f"crb_{a}_mm") for r in ok])) for a in ("u", "v", "n")),
        success=success, arm_time=_median([r["motion_time_s"] for r in rows]) or 0.0,
        fit_time=_median([r["compute_ms"] for r in rows]) or 0.0, statuses=statuses,
        limits=sticker_limits(built.scene, sticker))


def all_metrics(built: list[BuiltDesign], rows: list[dict[str, Any]],
                sticker: str | None = None) -> list[DesignMetrics]:
    """Every design's figures, in design order."""
    by_design: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        by_design.setdefault(int(r["design"]), []).append(r)
    return [design_metrics(b, by_design.get(b.design.index, []), sticker) for b in built]


def pareto(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats on both coordinates (both lower-is-better)."""
    front = []
    for i, (x, y) in enumerate(points):
        if not any((x2 <= x and y2 <= y) and (x2 < x or y2 < y) for j, (x2, y2) in enumerate(points) if j != i):
            front.append(i)
    return front
