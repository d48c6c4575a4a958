"""The paper's Figure 3: minimum-contact grasps against the hand's 20 N force grasp.

For each object of :data:`~magsticker.sim.grasp_world.OBJECTS`, each trial grasps once with
the magnetic stop (:func:`~magsticker.contact.minimum_contact.minimum_contact_grasp`) and
once with the 20 N baseline, in fresh worlds with the same truth and noise seed and the same
seeded placement off the grasp centre (:func:`~magsticker.sim.grasp_world.placement_offset`),
lifts, and records the final widths, whether the object was held and whether it was crushed
(:class:`GraspPair`). :func:`run` returns the contact JSON: means over trials per object, and
per-trial detail. The default closings (:func:`default_closing`) and the figures measured
with them: docs/notes/design-contact.md.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..contact.minimum_contact import (
    GripForce,
    MinimumContactConfig,
    MinimumContactResult,
    lead_start_margin,
    minimum_contact_grasp,
)
from ..errors import ConfigError
from ..executor import run_units
from ..sim.grasp_world import OBJECTS, PLACEMENT_HALF_WIDTH, SQUEEZE_BOTTLE, GraspWorld, LiftOutcome, placement_offset
from ..units import MM, UT

if TYPE_CHECKING:
    from ..views.target import ViewTarget

#: the paper's differences, magnetic minus baseline width, mm (Section V.B)
PAPER_DIFFERENCE_MM = {"key": 1.03, "glass_bottle": 1.31, "squeeze_bottle": 15.79}
#: the default magnetic stop's closing: speed m/s of width, chip rate Hz, margin m
PINCH_SPEED, PINCH_RATE_HZ, PINCH_MARGIN = 0.05e-3, 240.0, 3e-3
#: the grip past the pinch the newton stop aims at, N (the contact command's default): 1.6x
#: what the 300 g glass bottle needs (1.84 N with two pads at friction 0.8), under the 5 N
#: target for the key and the bottle
GRIP_FORCE = 3.0
#: the baseline: the hand's own force grasp, N, from this far above the object's width, m
BASELINE_FORCE, BASELINE_START = 20.0, 0.012


@dataclass(frozen=True)
class Closing:
    """How Figure 3 closes the magnetic grasp.

    Attributes:
        grasp: the grasp's configuration (its ``start_width`` is set per object when
            ``start_margin`` is given).
        rate_hz: the chip's sample rate, Hz.
        start_margin: the closing starts this far above the object's width, m, with the
            sticker's presence judged after 0.4 of it and a 5 uT rise (None: the grasp's own
            start width and presence test).
    """

    grasp: MinimumContactConfig
    rate_hz: float = 100.0
    start_margin: float | None = None

    def for_width(self, width: float) -> MinimumContactConfig:
        """The grasp's configuration for an object ``width`` m wide."""
        if self.start_margin is None:
            return self.grasp
        return replace(self.grasp, start_width=width + self.start_margin,
                       presence_margin=0.6 * self.start_margin, presence_rise=5e-6)


def default_closing(detector: str, placement: float, lead: bool = False,
                    grip_force: float | None = None) -> Closing:
    """Figure 3's closing for ``detector``: ``pinch`` slow and continuous at the chip's full
    rate, from far enough out for the placement spread ``placement`` m, stopping at
    ``grip_force`` N past the pinch (None: the fixed Bz rise); the others their defaults.
    ``lead``: led by the sensing finger, from ``lead_start_margin`` above the expected width."""
    margin = lead_start_margin(placement) if lead else None
    if detector == "pinch":
        grip = None if grip_force is None else GripForce(float(grip_force))
        grasp = MinimumContactConfig(detector, speed=PINCH_SPEED, detector_options={"stride": 8},
                                     placement_tolerance=placement, lead=lead, grip_force=grip)
        return Closing(grasp, PINCH_RATE_HZ, PINCH_MARGIN + 2 * placement if margin is None else margin)
    return Closing(MinimumContactConfig(detector, lead=lead), start_margin=margin)


@dataclass(frozen=True)
class GraspPair:
    """One magnetic and one baseline grasp of one object. Widths m, Bz T.

    Attributes:
        magnetic: the magnetic grasp; ``outcome_magnetic`` its lift.
        width_baseline, bz_baseline: the 20 N grasp's final width and the Bz there;
            ``outcome_baseline`` its lift.
        contact_width: the opening at the true first contact (either finger's; the sensing
            finger's when it leads); ``pinch_width``: the object's width, where both touch.
        offset: where the object stood off the grasp centre, m.
    """

    magnetic: MinimumContactResult
    outcome_magnetic: LiftOutcome
    width_baseline: float
    bz_baseline: float
    outcome_baseline: LiftOutcome
    contact_width: float
    pinch_width: float
    offset: float


def grasp_pair(name: str, seed: int, trial: int, closing: Closing, digital_filter: int = 4,
               offset: float = 0.0, view: ViewTarget | None = None) -> GraspPair:
    """One magnetic grasp (``closing``) and one baseline grasp of object ``name`` standing
    ``offset`` m off the grasp centre, in worlds of truth seed ``seed`` and noise seed ``trial``;
    the magnetic grasp drawn on ``view`` if given (the same pair as without)."""
    w = GraspWorld(name, seed=seed, trial_seed=trial, digital_filter=digital_filter, rate_hz=closing.rate_hz,
                   offset=offset)
    if view is not None:
        from .grasp_view import viewed_grasp

        r, om = viewed_grasp(view, w, closing.for_width(w.object.width))
    else:
        r = minimum_contact_grasp(w.gripper, w.magnetometer, w.object.width, closing.for_width(w.object.width),
                                  arm=w.arm)
        om = w.outcome()
    b = GraspWorld(name, seed=seed, trial_seed=trial, digital_filter=digital_filter, rate_hz=closing.rate_hz,
                   offset=offset)
    b.gripper.move(w.object.width + BASELINE_START)
    b.gripper.grasp(b.object.width, speed=0.02, force=BASELINE_FORCE, epsilon_inner=0.05, epsilon_outer=0.05)
    width_b = b.gripper.width()
    b.magnetometer.clear()
    bz_b = float(np.mean([b.magnetometer.read().field[2] for _ in range(10)]))
    ob = b.lift()
    # the sensing finger leads: it touches first, at an opening the closing sets
    led = closing.grasp.lead and np.isfinite(w.load.touched_width)
    return GraspPair(r, om, width_b, bz_b, ob, w.load.touched_width if led else w.load.contact_width,
                     w.object.width, offset)


@dataclass(frozen=True)
class _Job:
    name: str
    seed: int
    trial: int
    closing: Closing
    digital_filter: int
    offset: float
    view: ViewTarget | None = None


def _pair_job(job: _Job) -> GraspPair:
    return grasp_pair(job.name, job.seed, job.trial, job.closing, job.digital_filter, job.offset, job.view)


def _summary(name: str, rows: list[GraspPair]) -> dict:
    """One object's entry of the contact JSON (mm, N; means over trials, then per trial)."""
    wm = np.array([p.magnetic.width for p in rows])
    wb = np.array([p.width_baseline for p in rows])
    return {
        "width_magnetic_mm": float(wm.mean() / MM), "width_baseline_mm": float(wb.mean() / MM),
        "difference_mm": float((wm - wb).mean() / MM),
        "held": all(p.outcome_magnetic.held for p in rows),
        "crushed": any(p.outcome_magnetic.crushed for p in rows),
        "paper_difference_mm": PAPER_DIFFERENCE_MM[name],
        "within_target": bool(0.5 <= (wm - wb).mean() / MM / PAPER_DIFFERENCE_MM[name] <= 2.0),
        "held_baseline": all(p.outcome_baseline.held for p in rows),
        "crushed_baseline": any(p.outcome_baseline.crushed for p in rows),
        "grip_force_magnetic_N": float(np.mean([p.outcome_magnetic.grip_force for p in rows])),
        "grip_force_baseline_N": float(np.mean([p.outcome_baseline.grip_force for p in rows])),
        "contact_width_mm": float(rows[0].contact_width / MM),
        "offsets_mm": [float(p.offset / MM) for p in rows],
        "first_contact_widths_mm": [float(p.contact_width / MM) for p in rows],
        "pinch_width_mm": float(rows[0].pinch_width / MM),
        "held_trials": [bool(p.outcome_magnetic.held) for p in rows],
        "grip_force_trials_N": [float(p.outcome_magnetic.grip_force) for p in rows],
        "grip_force_estimated_trials_N": [float(p.magnetic.grip_force) if np.isfinite(p.magnetic.grip_force)
                                          else None for p in rows],
        "width_magnetic_trials_mm": [float(p.magnetic.width / MM) for p in rows],
        "statuses": [p.magnetic.status for p in rows],
        "reasons": [p.magnetic.reason for p in rows],
    }


def run(trials: int = 3, seed: int = 1, detector: str = "pinch", out: str | None = None,
        digital_filter: int = 4, rate_hz: float | None = None,
        progress: Callable[[int, int], None] | None = None, placement: float = PLACEMENT_HALF_WIDTH,
        objects_only: list[str] | None = None, jobs: int = 1, lead: bool = False,
        closing: Closing | None = None, grip_force: float | None = GRIP_FORCE, view: ViewTarget | None = None,
        ray: str | None = None) -> dict:
    """Figure 3 for every object (or those named in ``objects_only``): the contact JSON.

    Args:
        trials, seed: trials per object; truth and placement seed.
        detector, lead: pick the default closing (:func:`default_closing`).
        out: directory for fig3.png (None: no figure).
        digital_filter, rate_hz: the chip's filter, and its rate in Hz (None: the closing's).
        progress: called with (pairs done, pairs in all).
        placement: half-width of the objects' placement spread, m (0: centred).
        jobs, ray: grasp pairs run in that many processes, or on Ray (``magsticker.executor``;
            each pair is its own seeded world, so the result does not depend on them).
        closing: overrides the default closing (its grasp's detector and lead are reported).
        grip_force: the pinch stop's grip, N (default the contact command's; None: the fixed Bz rise).
        view: draw the first magnetic grasp there (in the process that runs it).
    """
    if int(jobs) < 1:
        raise ConfigError(f"jobs must be >= 1; got {jobs}")
    plan = default_closing(detector, placement, lead, grip_force) if closing is None else closing
    if rate_hz is not None:
        plan = replace(plan, rate_hz=float(rate_hz))
    names = list(objects_only or OBJECTS)
    work = [_Job(name, seed, k, plan, digital_filter, placement_offset(seed, k, placement))
            for name in names for k in range(trials)]
    if view is not None and work:
        work[0] = replace(work[0], view=view)
    # the squeeze bottle's grasps take longest (its wall yields over millimetres of slow
    # closing): they start first, so that the workers finish together
    work.sort(key=lambda job: job.name != SQUEEZE_BOTTLE.name)
    results = run_units(_pair_job, work, jobs=int(jobs), progress=progress, chunksize=1, ray=ray)
    pairs = {name: [r for job, r in zip(work, results) if job.name == name] for name in names}
    cfg = plan.grasp
    result = {"objects": {name: _summary(name, rows) for name, rows in pairs.items()},
              "trials": int(trials), "seed": int(seed), "detector": cfg.detector,
              "sensor": {"digital_filter": digital_filter, "rate_hz": float(plan.rate_hz)},
              "placement_half_width_mm": placement / MM, "lead": bool(cfg.lead),
              "grip_force_N": None if cfg.grip_force is None else cfg.grip_force.force,
              "closing_speed_mm_s": cfg.speed / MM if cfg.detector != "step" else None}
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        result["figure"] = str(plot(pairs, Path(out) / "fig3.png"))
    return result


def figure(pairs: dict[str, list[GraspPair]]):
    """Bz against gripper width per object (solid: each trial's magnetic closing; dotted
    vertical line and dot: that trial's 20 N baseline grasp's final width and the signal
    there; dashed grey: the first contact), as a matplotlib Figure (Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    fig, axes = plt.subplots(1, len(pairs), figsize=(4.2 * len(pairs), 3.6))
    for ax, (name, rows) in zip(np.atleast_1d(axes), pairs.items()):
        for k, p in enumerate(rows):
            r = p.magnetic
            ax.plot(r.widths / MM, r.signals / UT, "-", lw=1.2, color=f"C{k}", label=f"trial {k + 1}")
            ax.axvline(p.width_baseline / MM, ls=":", color=f"C{k}")
            ax.plot(p.width_baseline / MM, p.bz_baseline / UT, "o", color=f"C{k}")
        ax.axvline(rows[0].contact_width / MM, ls="--", color="grey", lw=0.8, label="first contact")
        handles, _ = ax.get_legend_handles_labels()
        handles += [Line2D([], [], ls=":", color="0.3", label=f"{BASELINE_FORCE:g} N grasp: final width"),
                    Line2D([], [], ls="", marker="o", color="0.3", label=f"{BASELINE_FORCE:g} N grasp: Bz there")]
        ax.set_title(name.replace("_", " "))
        ax.set_xlabel("gripper width (mm)")
        ax.set_ylabel("Bz (uT)")
        ax.invert_xaxis()
        ax.legend(handles=handles, fontsize=7)
    fig.tight_layout()
    return fig


def plot(pairs: dict[str, list[GraspPair]], path: Path) -> Path:
    """:func:`figure` as a PNG at ``path``; returns the path."""
    import matplotlib.pyplot as plt

    fig = figure(pairs)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def markdown(result: dict) -> str:
    lines = ["| object | magnetic mm | baseline mm | difference mm | paper mm | held | crushed | "
             "force magnetic N | baseline held | baseline crushed |", "|---" * 10 + "|"]
    for name, o in result["objects"].items():
        lines.append(f"| {name} | {o['width_magnetic_mm']:.2f} | {o['width_baseline_mm']:.2f} | "
                     f"{o['difference_mm']:+.2f} | {o['paper_difference_mm']:+.2f} | {o['held']} | "
                     f"{o['crushed']} | {o['grip_force_magnetic_N']:.2f} | {o['held_baseline']} | "
                     f"{o['crushed_baseline']} |")
    return "\n".join(lines)
