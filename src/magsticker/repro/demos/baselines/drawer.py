"""``magsticker demo drawer --baseline``: the push stopped on the arm's external-force
estimate (`magsticker.tasks.baselines.drawer_force`).

The same world, rig, drawer and camera view (the same draws from the trial's seed) and the
same scoring as the magnetic demo (`magsticker.repro.demos.drawer`). Success: stopped on the
force, the drawer's gap within ``CLOSED_TOL`` and the box moved less than ``BOX_TOL``.
"""

from __future__ import annotations

import numpy as np

from ....errors import MagstickerError
from ....sim.mujoco.magnetometer import WorldClock
from ....sim.perception import see_box
from ....spec.perception import Perception
from ....tasks import drawer
from ....tasks.baselines.drawer_force import ForceStopConfig, push_until_force
from ....units import MM
from ..drawer import BOX_TOL, CLOSED_TOL, make_world, score
from ..media import VideoRecorder
from ..results import Task, TrialResult
from ..wiring import DEFAULT_RIG, rig


def run_trial(trial_seed: int, recorder: VideoRecorder | None = None, rig_seed: int = DEFAULT_RIG,
              perception: Perception | None = None, config: ForceStopConfig | None = None,
              toolbox: str = "standard") -> TrialResult:
    """One baseline trial on rig ``rig_seed`` (no video), the stop's ``config``, on ``toolbox``."""
    rng = np.random.default_rng([trial_seed, 0xD2A])
    drawer_index = int(rng.integers(1, 4))
    w, arm, gripper, _ = make_world(trial_seed, rig_seed, toolbox)
    box0 = w.object_pose("toolbox").position.copy()  # scoring only (and what the camera looks at)
    opened = w.joint_value(f"toolbox_drawer{drawer_index}_slide")  # scoring only
    seen = see_box(perception or rig(rig_seed).perception, box0, rng)
    gripper.move(0.0, 0.05)
    start = drawer.start_pose(seen, drawer_index)
    arm.place(start)
    w.step(100)
    try:
        log = push_until_force(arm, WorldClock(w), start, config)
    except MagstickerError as e:
        return TrialResult("failed", False, {"drawer": drawer_index}, reason=str(e))
    s = score(w, drawer_index, box0)
    stopped = log.stop is not None
    metrics = {"drawer": drawer_index, "opened_mm": opened / MM, **s, "pushed_mm": log.pushed / MM,
               "stopped_on_force": stopped,
               "stop_force_N": float(log.force[log.stop]) if log.stop is not None else float("nan")}
    success = stopped and s["drawer_gap_mm"] <= CLOSED_TOL / MM and s["box_displacement_mm"] < BOX_TOL / MM
    why = "" if stopped else "the force never rose: the full push ran"
    return TrialResult("ok", bool(success), metrics, reason=why)


TASK = Task("drawer-baseline", "close a drawer, stopping on the arm's external-force estimate", run_trial,
            f"stopped on the force with the drawer gap <= {CLOSED_TOL / MM:.0f} mm and the box moved "
            f"< {BOX_TOL / MM:.0f} mm", headline=("box_displacement_mm", "drawer_gap_mm"), seconds_per_trial=5.0,
            versus=("box_displacement_mm", "drawer_gap_mm"))
