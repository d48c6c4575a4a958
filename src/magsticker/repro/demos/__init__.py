"""The paper's four demonstrations (Section VI) in the MuJoCo world, scored from its truth.

Each module ``<name>`` here builds its world, wires the MuJoCo arm, gripper and fingertip
magnetometer, runs ``magsticker.tasks.<name>`` (which sees only those interfaces and what
a camera would give) with magnetic feedback and, where the paper has one, as the baseline
without it (same world, same seed), scores both from the truth and defines ``TASK``.
:func:`run_demo` runs the trials and assembles the demo JSON::

    {"demo": "drawer", "trials": 20, "trials_per_rig": 10, "rigs": [1000, 1001], "seed": 1,
     "success_rate": 1.0, "success_rule": "...",
     "metrics": {"box_displacement_mm": {"mean": .., "sd": .., "min": .., "max": ..}, ...},
     "baseline": {... the same figures without magnetic feedback ...},
     "per_rig": [{"rig": 1000, "trials": 10, "ok": 10, "success_rate": 1.0, "means": {...}}, ...],
     "population": {"rigs": 2, "success_rate": {"median": .., "p10": .., ...}, "metrics": {...}},
     "trials_detail": [{"status": "ok", "reason": "", "seed": .., "rig": 1000, "success": true, ...}]}

Metric keys carry their units (``_mm``, ``_g``, ``_mL``, ``_s``, ``_N``, ``_uT``) and are
in human units: this is an edge of the package. The why: docs/notes/design-tasks.md.
"""

from .media import Trace
from .results import Task, TrialResult
from .runner import TASK_NAMES, available, format_stat, headline_row, load, run_demo, summarize, trial_seed

__all__ = ["TASK_NAMES", "Task", "Trace", "TrialResult", "available", "format_stat", "headline_row", "load",
           "run_demo", "summarize", "trial_seed"]
