"""Picking up the key for the lock (the paper's Section VI.C, Figure 8) - first half.

The key lies across the table edge, its bow with the disc sticker (R 10, T 2 mm)
overhanging, so the lower finger passes under it. A vision stand-in gives the disc's
position with an error of 5 to 20 mm in the table plane (seeded). The fingertip, facing
down 10 mm above the disc's nominal height, localizes the disc in x and y (``gauss-2d``
as the paper did, or our ``model``), then the hand centres on the key's thickness and
grasps at 20 N, and lifts. The baseline grasps at the vision position.

Scored from the simulation's truth: ``grasp_error_mm``, the lateral offset of the chip
from the disc's true centre at the grasp (the error the key then carries into the lock:
the MuJoCo keyway has 0.5 mm clearance per side), and whether the key was held after
the lift.

Not done here, and why (measured, see docs/benchmarks/tasks.md): the lock phase. In the
MuJoCo world as built, a hand holding the key pad-down cannot bring the chip closer than
about 45 mm to the door's ring sticker (``MujocoArm.place`` finds the hand in the door
at 40 mm), where the ring gives about 1 uT; and the fingertips-forward pose that would
insert the blade is not reached by the arm's inverse kinematics at the lock's height.
"""

from __future__ import annotations

import numpy as np

from ..errors import EstimateError, MagstickerError
from ..localize.model import ModelLocalizer
from ..localize.paper import Gauss2D
from ..robots.base import LinearMotion
from ..robots.pose import Pose
from ..units import MM, UT
from ..world.scene import StickerSpec
from .common import Task, Trace, TrialResult

PAD_DOWN = np.diag([1.0, -1.0, -1.0])  #: pad facing down, hand horizontal pointing -y (off the table edge)
VISION_ERROR = (5 * MM, 20 * MM)  #: range of the vision stand-in's error magnitude in the table plane, m
DISC_FACE_Z = 0.005  #: m, nominal height of the disc's face (bow 3 mm + disc 2 mm on the table)
KEY_MID_Z = 0.0025  #: m, nominal middle of the key's thickness at the bow
SCAN_STANDOFF = 0.010  #: m, pad above the face while localizing
GRASP_FORCE = 20.0  #: N, the paper's grasp
LIFT = 0.03  #: m
SUCCESS_TOL = 0.5 * MM  #: the keyway's clearance per side in the MuJoCo lock
METHODS = {"gauss-2d": Gauss2D, "model": ModelLocalizer}


def user_disc(center) -> StickerSpec:
    """The key's disc as its user knows it, at the vision position ``center`` (3,) m."""
    return StickerSpec(name="key", shape="disc", radius=10 * MM, thickness=2 * MM, remanence=4000 * UT,
                       center=np.asarray(center, float), normal=np.array([0.0, 0.0, 1.0])).ideal()


def make_world(trial_seed: int):
    from ..robots.mujoco_arm import MujocoArm, MujocoGripper
    from ..robots.safety import MotionLimits
    from ..world.mujoco_sensor import MujocoMagnetometer
    from ..world.mujoco_world import build_world

    w = build_world(objects=("key",), seed=trial_seed % (2**31))
    arm = MujocoArm(w, MotionLimits(max_step=0.12))
    return w, arm, MujocoGripper(w), MujocoMagnetometer(w, trial_seed=trial_seed)


def vision_error(rng) -> np.ndarray:
    """(3,) m: a random direction in the table plane, magnitude uniform in ``VISION_ERROR``."""
    a, r = rng.uniform(0, 2 * np.pi), rng.uniform(*VISION_ERROR)
    return np.array([r * np.cos(a), r * np.sin(a), 0.0])


def pick(world, arm, gripper, mag, seen: np.ndarray, method: str | None, recorder=None) -> dict:
    """Localize (unless ``method`` is None), grasp at 20 N and lift. Returns the run's log."""
    if recorder is not None:
        recorder.attach(world, lookat=seen + [0, 0, 0.02], distance=0.45, azimuth=60, elevation=-25)
    gripper.move(0.08, 0.1)
    arm.place(Pose([seen[0], seen[1], DISC_FACE_Z + SCAN_STANDOFF], PAD_DOWN))
    world.step(100)
    log = {"t": [], "bz": []}
    t0 = world.time
    if method is not None:
        loc = METHODS[method]().localize(arm, _Logged(mag, log), user_disc([seen[0], seen[1], DISC_FACE_Z]))
        if not loc.ok:
            raise EstimateError(loc.status, loc.reason)
    here = arm.pose().position
    chip_xy = here[:2].copy()
    # centre the hand on the key's thickness, then close on it at 20 N
    arm.move(LinearMotion(Pose([here[0], here[1], KEY_MID_Z + gripper.width() / 2], PAD_DOWN), 0.02))
    held = gripper.grasp(0.005, 0.02, GRASP_FORCE)
    grasp_t = world.time
    arm.move(LinearMotion(arm.pose().translated([0, 0, LIFT]), 0.02))
    world.step(300)
    return {"chip_xy": chip_xy, "held_by_gripper": bool(held), "width": gripper.width(), "t0": t0,
            "grasp_t": grasp_t, "log": log}


class _Logged:
    """The magnetometer, recording each sample's Bz for the figure (passes everything through)."""

    def __init__(self, mag, log):
        self._mag, self._log = mag, log

    def __getattr__(self, name):
        return getattr(self._mag, name)

    def _keep(self, s):
        self._log["t"].append(s.t)
        self._log["bz"].append(s.field[2])
        return s

    def read(self, timeout: float = 1.0):
        return self._keep(self._mag.read(timeout))

    def read_available(self):
        return [self._keep(s) for s in self._mag.read_available()]


def score(world, mag, run: dict, key_z0: float) -> dict:
    """Grasp error (chip to the disc's true centre, table plane) and whether the key was lifted."""
    face = run["disc_at_grasp"]
    err = float(np.linalg.norm(run["chip_xy"] - face[:2]))
    lifted = world.object_pose("key").position[2] - key_z0 > 0.5 * LIFT
    return {"grasp_error_mm": err / MM, "held": bool(lifted and run["held_by_gripper"]),
            "grasp_width_mm": run["width"] / MM}


def run_trial(trial_seed: int, recorder=None, method: str = "gauss-2d") -> TrialResult:
    """One trial: magnetic localization and the vision-only baseline on the same key."""
    rng = np.random.default_rng([trial_seed, 0x4E7])
    err = vision_error(rng)
    out = {}
    for magnetic in (True, False):
        w, arm, gripper, mag = make_world(trial_seed)
        disc = w.sticker_poses()["key"].position.copy()  # scoring only
        key_z0 = w.object_pose("key").position[2]
        try:
            run = pick(w, arm, gripper, mag, disc + err, method if magnetic else None,
                       recorder if magnetic else None)
        except MagstickerError as e:
            if magnetic:
                return TrialResult("failed", False, {"vision_error_mm": float(np.linalg.norm(err)) / MM},
                                   reason=str(e))
            out[magnetic] = ({"grasp_error_mm": float("nan"), "held": False}, None)
            continue
        run["disc_at_grasp"] = disc
        out[magnetic] = (score(w, mag, run, key_z0), run)
    (m, run), (b, _) = out[True], out[False]
    metrics = {"vision_error_mm": float(np.linalg.norm(err)) / MM, **m, "method": method}
    success = m["held"] and m["grasp_error_mm"] <= SUCCESS_TOL / MM
    baseline = {**b, "success": bool(b["held"] and b["grasp_error_mm"] <= SUCCESS_TOL / MM)}
    return TrialResult("ok", bool(success), metrics, baseline=baseline, trace=_trace(run))


def _trace(run: dict) -> Trace:
    t = np.array(run["log"]["t"]) - run["t0"]
    return Trace(t, "time, s", {"Bz": np.array(run["log"]["bz"]) / UT}, {}, [],
                 "key: gauss-2d localization of the disc (30 mm then 10 mm passes in x and y)")


TASK = Task("key", "localize the key's disc and grasp it at 20 N (Fig. 8A-B; the lock phase is not run)",
            run_trial, f"key held after the lift with the chip within {SUCCESS_TOL / MM:.1f} mm of the disc's "
            "centre (the keyway's clearance per side)", headline=("grasp_error_mm",))
