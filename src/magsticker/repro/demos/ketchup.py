"""``magsticker demo ketchup``: squeeze 1, 2 and 3 times over three cups at 20 N (Fig. 6).

:func:`simulate_ketchup` builds the MuJoCo world with the ketchup bottle (grip friction of
`wiring.grip_friction`, the world's flow model attached), sets the open hand around the
bottle where the rig's camera fits it (`magsticker.sim.perception.see_cylinder`: its
axis from noisy depth points on its side; the sticker's height from the camera's depth of
the table plus the bottle's catalogue), on the rig's arm, runs
`magsticker.tasks.ketchup.run_ketchup` once and scores the grams dispensed from the flow
model. The paper has no baseline without magnetic feedback for this task, so none is run.
Success: all six squeezes, no dropped bottle, grams per squeeze within ``SPREAD_TARGET``
of each other ((max - min) / mean).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...sim.fluids import GRAM, KetchupBottle, attach_ketchup, draw_ketchup
from ...sim.mujoco.arm import MujocoArm
from ...sim.mujoco.hand import MujocoGripper
from ...sim.mujoco.magnetometer import MujocoMagnetometer
from ...sim.mujoco.world import MujocoWorld, build_world
from ...sim.perception import depth_error, see_cylinder
from ...spec.perception import Perception
from ...tasks.ketchup import KetchupConfig, KetchupResult, run_ketchup
from .media import VideoRecorder, observed, signal_figure
from .results import Task, TrialResult
from .wiring import DEFAULT_RIG, grip_friction, open_hand_around, rig, robot

TOWARD_CAMERA = np.array([0.0, -1.0])  #: the camera looks at the object from the robot's side
BOTTLE_RADIUS = 0.030  #: m, the bottle's catalogue radius
STICKER_HEIGHT = 0.149  #: m, the sticker's centre above the bottle's base (its catalogue)
CUP_OFFSETS = np.array([[0.0, -0.12], [0.10, -0.12], [0.10, 0.0]])  #: m, the cups' centres from the bottle's axis
SPREAD_TARGET = 0.15  #: (max - min) / mean of the grams per squeeze of a trial


@dataclass
class KetchupTrial:
    """One run, scored from the world (human units).

    Attributes:
        status, reason: the task's, or "failed" with "dropped the bottle".
        dispensed_g: grams per squeeze, in order. cup_g: grams per cup.
        grams_per_squeeze_mean_g, grams_per_squeeze_range_pct, grams_per_squeeze_cv_pct:
            their mean, (max - min) / mean and sd / mean (NaN when undefined).
        spilled_before_first_squeeze_g: grams out before the first squeeze.
        outside_squeezes_g: grams out outside the squeezes (e.g. while regrasping).
        regrasps: how many. dropped: the bottle is back on the table or below.
        contents_g: ketchup in the bottle at the start (the trial's draw, as its ketchup's
            yield stress and plastic viscosity).
        bottle_to_pad_z_mm: the bottle's origin below the pad at the end.
        last_cup_offset_mm: the bottle's axis from the last cup's centre at the end.
        result: what the task did (for figures).
    """

    status: str
    reason: str
    dispensed_g: list[float]
    cup_g: list[float]
    grams_per_squeeze_mean_g: float
    grams_per_squeeze_range_pct: float
    grams_per_squeeze_cv_pct: float
    spilled_before_first_squeeze_g: float
    outside_squeezes_g: float
    regrasps: int
    dropped: bool
    bottle_to_pad_z_mm: float
    last_cup_offset_mm: float
    result: KetchupResult
    contents_g: float = float("nan")


class _FlowLog:
    """The bottle's dispensed mass (kg) after every physics step, against time (s)."""

    def __init__(self, bottle: KetchupBottle):
        self.bottle = bottle
        self.t: list[float] = []
        self.mass: list[float] = []

    def __call__(self, t: float) -> None:
        self.t.append(t)
        self.mass.append(self.bottle.dispensed)

    def grams(self, t0: float, t1: float) -> float:
        """Grams dispensed between ``t0`` and ``t1`` s."""
        t, m = np.array(self.t), np.array(self.mass)
        return float(np.interp(t1, t, m) - np.interp(t0, t, m)) / GRAM


@dataclass
class KetchupSetUp:
    """One trial's ketchup world before the task (the magnetic demo's and its baseline's):
    the rig's devices, the bottle's flow log, the bottle's true axis (3,) m (scoring only),
    where the camera sees it (2,) m and the pad's height from the camera's depth, m."""

    world: MujocoWorld
    arm: MujocoArm
    gripper: MujocoGripper
    mag: MujocoMagnetometer
    flow: _FlowLog
    axis: np.ndarray
    seen: np.ndarray
    pad_z: float


def set_up(seed: int, rig_seed: int = DEFAULT_RIG, perception: Perception | None = None) -> KetchupSetUp:
    """The world of trial ``seed`` on rig ``rig_seed`` with its bottle and flow model, and what
    the camera (``perception``, default the rig's) sees of it."""
    rng = np.random.default_rng([seed, 0xCA7])
    world = build_world(objects=("ketchup",), seed=seed)
    grip_friction(world)
    r = rig(rig_seed)
    arm, gripper, mag = robot(world, r, seed)
    bottle = draw_ketchup(np.random.default_rng([seed, 0xCA75]))  # the trial's fill and ketchup
    flow = _FlowLog(attach_ketchup(world, bottle))
    world.add_post_step(flow)
    axis = world.object_pose("ketchup").position
    camera = perception or r.perception
    seen = see_cylinder(camera, axis[:2], BOTTLE_RADIUS, TOWARD_CAMERA, rng)
    pad_z = axis[2] + depth_error(camera, rng) + STICKER_HEIGHT  # the table seen by depth, plus the catalogue
    return KetchupSetUp(world, arm, gripper, mag, flow, axis, seen, pad_z)


def simulate_ketchup(seed: int, config: KetchupConfig | None = None, recorder: VideoRecorder | None = None,
                     rig_seed: int = DEFAULT_RIG, perception: Perception | None = None) -> KetchupTrial:
    """Build the world with the ketchup bottle, run the task once on rig ``rig_seed``, score it.

    Args:
        seed: the trial's seed (world, camera view, sensor noise).
        config: task settings.
        recorder: a `VideoRecorder` to attach, or None.
        rig_seed: the rig (arm errors, sensor, camera).
        perception: the camera (default the rig's).
    """
    cfg = config or KetchupConfig()
    w = set_up(seed, rig_seed, perception)
    if recorder is not None:
        recorder.attach(w.world, lookat=w.axis + [0.05, -0.06, 0.08], distance=0.6, azimuth=120, elevation=-20)
    open_hand_around(w.world, w.arm, w.gripper, w.mag, w.seen, w.pad_z)
    cups = w.axis[:2] + CUP_OFFSETS[: len(cfg.squeezes)]  # scoring only
    # the camera sees the cups with the same error as the bottle: the carries are right
    task_arm, task_mag = observed(recorder, w.arm, w.mag)
    result = run_ketchup(task_arm, w.gripper, task_mag, w.seen + CUP_OFFSETS[: len(cfg.squeezes)], w.seen, cfg)
    return _score(w.world, w.arm, cfg, w.flow, cups, result)


def _score(world: MujocoWorld, arm: MujocoArm, cfg: KetchupConfig, flow: _FlowLog, cups: np.ndarray,
           result: KetchupResult) -> KetchupTrial:
    """The grams of each squeeze and cup from the flow model, and where the bottle ended."""
    per = [flow.grams(s.t_start, s.t_end) for s in result.squeezes]
    pad_z = world.pad_pose().position[2]
    bottle_pos = world.object_pose("ketchup").position
    dropped = bool(bottle_pos[2] < 0.5 * cfg.lift)  # back on the table or below
    total = flow.bottle.dispensed / GRAM
    spilled = flow.grams(0.0, result.squeezes[0].t_start) if result.squeezes else total
    cup_g = [sum(g for g, s in zip(per, result.squeezes) if s.cup == i) for i in range(len(cfg.squeezes))]
    status, reason = result.status, result.reason
    if status == "ok" and dropped:
        status, reason = "failed", "dropped the bottle"
    mean = float(np.mean(per)) if per else float("nan")
    return KetchupTrial(
        status=status, reason=reason, dispensed_g=per, cup_g=cup_g, grams_per_squeeze_mean_g=mean,
        grams_per_squeeze_range_pct=float((max(per) - min(per)) / mean * 100) if per and mean > 0 else float("nan"),
        grams_per_squeeze_cv_pct=(float(np.std(per, ddof=1) / mean * 100) if len(per) > 1 and mean > 0
                                  else float("nan")),
        spilled_before_first_squeeze_g=spilled, outside_squeezes_g=float(total - sum(per)),
        regrasps=len(result.regrasps), dropped=dropped,
        bottle_to_pad_z_mm=float((bottle_pos[2] - pad_z) * 1e3),
        last_cup_offset_mm=float(np.linalg.norm(bottle_pos[:2] - cups[-1]) * 1e3), result=result,
        contents_g=(flow.bottle.contents + flow.bottle.dispensed) / GRAM)


def run_trial(trial_seed: int, recorder: VideoRecorder | None = None, rig_seed: int = DEFAULT_RIG,
              perception: Perception | None = None) -> TrialResult:
    """One demo trial on rig ``rig_seed``: :func:`simulate_ketchup` with the fingertip MLX90393."""
    r = simulate_ketchup(trial_seed % (2**31), recorder=recorder, rig_seed=rig_seed, perception=perception)
    per = r.dispensed_g
    metrics = {
        "dispensed_g": float(sum(per)),
        "grams_per_squeeze_g": r.grams_per_squeeze_mean_g,
        "grams_per_squeeze_range_pct": r.grams_per_squeeze_range_pct,
        "grams_per_squeeze_cv_pct": r.grams_per_squeeze_cv_pct,
        "squeezes": len(per),
        "cup1_g": r.cup_g[0] if r.cup_g else float("nan"),
        "cup2_g": r.cup_g[1] if len(r.cup_g) > 1 else float("nan"),
        "cup3_g": r.cup_g[2] if len(r.cup_g) > 2 else float("nan"),
        "spilled_before_first_squeeze_g": r.spilled_before_first_squeeze_g,
        "outside_squeezes_g": r.outside_squeezes_g,
        "regrasps": r.regrasps,
        "dropped": r.dropped,
        "bottle_contents_g": r.contents_g,
    }
    res = r.result
    success = (r.status == "ok" and not r.dropped and len(per) == sum(KetchupConfig().squeezes)
               and r.grams_per_squeeze_range_pct <= SPREAD_TARGET * 100)
    events = [(s.t_start, f"squeeze {i + 1}") for i, s in enumerate(res.squeezes)]
    events += [(t, "regrasp") for t, _ in res.regrasps]
    trace = signal_figure(res.trace, "ketchup: Bx, By, Bz at the fingertip; 1, 2, 3 squeezes at 20 N", events)
    return TrialResult(r.status, bool(success), metrics, reason=r.reason, trace=trace)


TASK = Task("ketchup", "squeeze 1, 2 and 3 times over three cups at 20 N from minimum contact (Fig. 6)",
            run_trial, f"all six squeezes, no dropped bottle, grams per squeeze within "
            f"{SPREAD_TARGET * 100:.0f} % of each other ((max - min) / mean)",
            headline=("grams_per_squeeze_g", "grams_per_squeeze_range_pct", "dispensed_g"), seconds_per_trial=10.0)
