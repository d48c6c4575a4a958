"""``magsticker demo drawer``: close a drawer without pushing the toolbox (Fig. 7).

A light toolbox with three drawers of random, unknown loads and a rect sticker (25 x 8 x
3 mm) on the box above each. Each trial picks a drawer, gives the task the box's position
as the rig's camera fits it (`magsticker.sim.perception.see_box`: planes fitted to noisy
depth points on three of its faces), and runs
`magsticker.tasks.drawer.push` with the magnetic stop and as the full-push baseline on
the same world. Scored from the truth ``SETTLE`` s after the push: the drawer's gap and
how far the box moved on the table. Success: stopped on the signal, gap within
``CLOSED_TOL`` and the box moved less than ``BOX_TOL``.
"""

from __future__ import annotations

import numpy as np

from ...errors import ConfigError, MagstickerError
from ...robots.base import Gripper
from ...robots.safety import MotionLimits
from ...sensors.base import Magnetometer
from ...sim.mujoco.arm import MujocoArm
from ...sim.mujoco.hand import MujocoGripper
from ...sim.mujoco.magnetometer import MujocoMagnetometer
from ...sim.mujoco.world import MujocoWorld, build_world
from ...sim.perception import see_box
from ...spec.perception import Perception
from ...tasks import drawer
from ...tasks.drawer import PUSH, SPEED, PushLog
from ...units import MM, UT
from .media import Trace, VideoRecorder, observed
from .results import Metrics, Task, TrialResult
from .wiring import DEFAULT_RIG, rig, robot

SETTLE = 0.5  #: s after the push before scoring
CLOSED_TOL = 1 * MM  #: success: drawer gap within it ...
BOX_TOL = 1 * MM  #: ... and box displacement under it


#: the toolboxes a drawer trial may stand on the table: the world object of each
TOOLBOXES = {"standard": "toolbox", "light": "toolbox_light"}


def make_world(trial_seed: int, rig_seed: int = DEFAULT_RIG, toolbox: str = "standard"
               ) -> tuple[MujocoWorld, MujocoArm, MujocoGripper, MujocoMagnetometer]:
    """The toolbox world of one trial on rig ``rig_seed``, with arm, gripper and fingertip
    sensor; ``toolbox``: a name of ``TOOLBOXES`` (``light``: 0.6 to 0.9 kg of thin plastic)."""
    if toolbox not in TOOLBOXES:
        raise ConfigError(f"demo drawer: toolbox must be one of {', '.join(TOOLBOXES)}; instead received {toolbox!r}")
    w = build_world(objects=(TOOLBOXES[toolbox],), seed=trial_seed % (2**31))
    arm, gripper, mag = robot(w, rig(rig_seed), trial_seed, MotionLimits(max_step=PUSH + 0.01))
    return w, arm, gripper, mag


def push_from_vision(world: MujocoWorld, arm: MujocoArm, gripper: Gripper, mag: Magnetometer, drawer_index: int,
                     box_seen: np.ndarray, feedback: bool, recorder: VideoRecorder | None = None) -> PushLog:
    """Set the closed hand at the task's start for drawer ``drawer_index`` (1..3) of the box
    seen at ``box_seen`` (3,) m, let it settle, and push."""
    if recorder is not None:
        recorder.attach(world, lookat=box_seen + [-0.12, 0, 0.1], distance=0.55, azimuth=200, elevation=-20)
    gripper.move(0.0, 0.05)
    start = drawer.start_pose(box_seen, drawer_index)
    arm.place(start)
    world.step(100)
    return drawer.push(*observed(recorder, arm, mag), start, feedback)


def score(world: MujocoWorld, drawer_index: int, box0: np.ndarray) -> Metrics:
    """Drawer gap and box displacement (mm) from the simulation's truth, after ``SETTLE`` s."""
    world.step(int(SETTLE / world.timestep))
    gap = max(world.joint_value(f"toolbox_drawer{drawer_index}_slide"), 0.0)
    moved = float(np.linalg.norm((world.object_pose("toolbox").position - box0)[:2]))
    return {"drawer_gap_mm": gap / MM, "box_displacement_mm": moved / MM}


def run_trial(trial_seed: int, recorder: VideoRecorder | None = None, rig_seed: int = DEFAULT_RIG,
              perception: Perception | None = None, toolbox: str = "standard") -> TrialResult:
    """One trial on rig ``rig_seed``: the magnetic stop and the full-push baseline on the same
    random ``toolbox`` (`make_world`), seen by the camera ``perception`` (default the rig's)."""
    rng = np.random.default_rng([trial_seed, 0xD2A])
    drawer_index = int(rng.integers(1, 4))
    camera = perception or rig(rig_seed).perception
    runs = {}
    seen = None
    for feedback in (True, False):  # the same world and the same camera view for both
        w, arm, gripper, mag = make_world(trial_seed, rig_seed, toolbox)
        box0 = w.object_pose("toolbox").position.copy()  # scoring only (and what the camera looks at)
        opened = w.joint_value(f"toolbox_drawer{drawer_index}_slide")  # scoring only
        seen = see_box(camera, box0, rng) if seen is None else seen
        try:
            log = push_from_vision(w, arm, gripper, mag, drawer_index, seen, feedback,
                                   recorder if feedback else None)
        except MagstickerError as e:
            return TrialResult("failed", False, {"drawer": drawer_index}, reason=str(e))
        runs[feedback] = (log, score(w, drawer_index, box0), opened)
    assert seen is not None  # drawn in the first run
    (log, mag_score, opened), (base_log, base_score, _) = runs[True], runs[False]
    stopped = log.stop is not None
    metrics = {"drawer": drawer_index, "opened_mm": opened / MM, **mag_score, "pushed_mm": log.pushed / MM,
               "vision_error_mm": float(np.linalg.norm((seen - box0)[:2])) / MM,
               "height_error_mm": float(abs(seen[2] - box0[2])) / MM,
               "stopped_on_signal": stopped,
               "authors_rule_fired_mm": (float(log.x[log.authors]) / MM if log.authors is not None
                                         else float("nan"))}
    baseline = {**base_score, "pushed_mm": base_log.pushed / MM}
    success = (stopped and mag_score["drawer_gap_mm"] <= CLOSED_TOL / MM
               and mag_score["box_displacement_mm"] < BOX_TOL / MM)
    return TrialResult("ok", bool(success), metrics, baseline=baseline,
                       trace=_trace(log, drawer_index, "magnetic stop"),
                       baseline_trace=_trace(base_log, drawer_index, "baseline"),
                       reason="" if stopped else "the signal never settled: the full push ran")


def _trace(log: PushLog, drawer_index: int, what: str) -> Trace:
    events = [(float(log.x[i] / MM), label) for i, label in ((log.armed, "armed"), (log.stop, "stop"),
                                                              (log.authors, "authors' rule")) if i is not None]
    return Trace(log.x / MM, "push distance, mm", {"B along the sticker normal": log.b / UT}, {},
                 events, f"drawer {drawer_index}: {what} (push at {SPEED / MM:.0f} mm/s)")


TASK = Task("drawer", "close a drawer without pushing the toolbox (Fig. 7)", run_trial,
            f"stopped on the signal with the drawer gap <= {CLOSED_TOL / MM:.0f} mm and the box moved "
            f"< {BOX_TOL / MM:.0f} mm", headline=("box_displacement_mm", "drawer_gap_mm"), seconds_per_trial=8.0)
