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
DISC_FACE_Z = 0.0043  #: m, nominal height of the disc's face (bow 2.3 mm + disc 2 mm on the table)
KEY_MID_Z = 0.00215  #: m, nominal middle of the key's thickness at the bow
SCAN_STANDOFF = 0.010  #: m, pad above the face while localizing
GRASP_FORCE = 20.0  #: N, the paper's grasp
LIFT = 0.03  #: m
SUCCESS_TOL = 0.5 * MM  #: the keyway's clearance per side in the MuJoCo lock
METHODS = {"gauss-2d": Gauss2D, "model": ModelLocalizer}
#: hand pointing down, pad facing +y (away from the door), fingers closing along the door's
#: normal: the chip finger's back faces the ring, the key hangs below the fingertips
SCAN_POSE = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]) @ PAD_DOWN
KEY_OFFSET = 4 * MM  #: chip to the blade's mid-plane along the pad normal (chip depth 2 + key and magnet 2, the paper)
BLADE_REACH = 68 * MM  #: chip to the blade's tip along the fingers (the key's drawing: disc centre 18 mm past the bow's end, blade 50 mm)
CHIP_DEPTH = 2 * MM  #: chip behind the pad surface
RING_STANDOFF = 24 * MM  #: chip to the ring's face while scanning (the finger's back is 20 mm behind the chip)
PRE_INSERT = 10 * MM  #: blade tip to the ring's face before the insertion
INSERT_DEPTH = 25 * MM  #: how far the blade tip goes past the ring's face (ring 1.5 + door 20 + 3.5 into the plug)
LOCK_VISION_ERROR = (5 * MM, 20 * MM)  #: the vision stand-in's error on the keyhole, in the door plane, m
INSERT_SPEED = 0.01  #: m/s


def user_disc(center) -> StickerSpec:
    """The key's disc as its user knows it, at the vision position ``center`` (3,) m."""
    return StickerSpec(name="key", shape="disc", radius=10 * MM, thickness=2 * MM, remanence=4000 * UT,
                       center=np.asarray(center, float), normal=np.array([0.0, 0.0, 1.0])).ideal()


def make_world(trial_seed: int):
    from ..robots.mujoco_arm import MujocoArm, MujocoGripper
    from ..robots.safety import MotionLimits
    from ..world.mujoco_sensor import MujocoMagnetometer
    from ..world.mujoco_world import build_world

    w = build_world(objects=("key", "lock"), seed=trial_seed % (2**31))
    # the hand turns 90 degrees at once between the ring scan and the insertion, and in the lock
    arm = MujocoArm(w, MotionLimits(max_step=0.12, max_rotation=np.radians(91.0)))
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


def user_ring(center) -> StickerSpec:
    """The lock's ring (ID 16, OD 26, T 1.5 mm) as its user knows it, at ``center`` (3,) m, facing +y."""
    return StickerSpec(name="lock", shape="ring", inner_radius=8 * MM, outer_radius=13 * MM, thickness=1.5 * MM,
                       remanence=4000 * UT, center=np.asarray(center, float),
                       normal=np.array([0.0, 1.0, 0.0])).ideal()


def lock_vision_error(rng) -> np.ndarray:
    """(3,) m: a random direction in the door plane (x, z), magnitude uniform in ``LOCK_VISION_ERROR``."""
    a, r = rng.uniform(0, 2 * np.pi), rng.uniform(*LOCK_VISION_ERROR)
    return np.array([r * np.cos(a), 0.0, r * np.sin(a)])


class _BackFacing:
    """The magnetometer as a chip facing the ring would read it: the chip reads the ring
    through the back of its finger, so its Bz is the negative of the paper's (whose chip
    faced the magnet). Gauss-2d (Eq. 4 from a positive start amplitude) sees -Bz, -Bx."""

    def __init__(self, mag, tare=None):
        self._mag = mag
        self._tare = np.zeros(3) if tare is None else np.asarray(tare, float)

    def __getattr__(self, name):
        return getattr(self._mag, name)

    def _flip(self, s):
        import dataclasses

        f = (np.asarray(s.field, float) - self._tare) * np.array([-1.0, 1.0, -1.0])
        return dataclasses.replace(s, field=f)

    def read(self, timeout: float = 1.0):
        return self._flip(self._mag.read(timeout))

    def read_available(self):
        return [self._flip(s) for s in self._mag.read_available()]


def insertion_pad_pose(center, tip_gap: float) -> Pose:
    """Pad pose (pad down, fingers -y) that puts the blade's tip ``tip_gap`` m in front of
    the ring face at ``center`` (3,), the chip ``KEY_OFFSET`` above the keyway's axis."""
    chip = np.asarray(center, float) + np.array([0.0, BLADE_REACH + tip_gap, KEY_OFFSET])
    return Pose(chip - CHIP_DEPTH * np.array([0.0, 0.0, 1.0]), PAD_DOWN)


def unlock(world, arm, mag, seen: np.ndarray, method: str | None, score_fn=None) -> dict:
    """Carry the held key to the lock's vision position ``seen`` (ring face centre), localize
    the ring there (unless ``method`` is None), insert along -y (the door's normal) and turn
    180 degrees. ``score_fn()`` is called at the pre-insertion pose (scoring only)."""
    up = arm.pose().translated([0, 0, 0.10])
    arm.move(LinearMotion(up, 0.05))
    scan_pad = seen + np.array([0.0, RING_STANDOFF + CHIP_DEPTH, 0.0])
    arm.move(LinearMotion(Pose(scan_pad + [0, 0.06, 0.04], SCAN_POSE), 0.05))
    # tare: the key's own disc, 2 mm from the chip, reads ~400 uT here and moves with the
    # chip; 60 mm back from the door the ring adds under 1 uT
    world.step(100)
    mag.clear()
    tare = np.median([mag.read().field for _ in range(50)], axis=0)
    arm.move(LinearMotion(Pose(scan_pad, SCAN_POSE), 0.03))
    world.step(100)
    if method is None:
        center = seen.copy()
    else:
        loc = METHODS[method]().localize(arm, _BackFacing(mag, tare) if method == "gauss-2d" else mag, user_ring(seen))
        if not loc.ok:
            raise EstimateError(loc.status, loc.reason)
        if method == "gauss-2d":  # the chip sits on the ring's axis; the face's depth is the known door plane
            chip = arm.pose().position - CHIP_DEPTH * np.array([0.0, 1.0, 0.0])
            center = np.array([chip[0], seen[1], chip[2]])
        else:
            center = np.array([loc.position[0], seen[1], loc.position[2]])
    # back off, turn the hand horizontal (fingers toward the door) and line the blade up
    here = arm.pose().position
    arm.move(LinearMotion(Pose(here + [0, 0.06, 0.04], SCAN_POSE), 0.03))
    pre = insertion_pad_pose(center, PRE_INSERT)
    arm.move(LinearMotion(Pose(pre.position + [0, 0.03, 0], PAD_DOWN), 0.05))
    arm.move(LinearMotion(pre, 0.02))
    world.step(200)
    scored = score_fn() if score_fn is not None else {}
    arm.move(LinearMotion(insertion_pad_pose(center, -INSERT_DEPTH), INSERT_SPEED))
    turned = 0.0
    try:  # turn 180 degrees about the blade's axis, in two halves
        axis_pt = center + np.array([0.0, 0.0, 0.0])
        for k in (1, 2):
            a = np.pi / 2 * k
            r = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
            p0 = insertion_pad_pose(center, -INSERT_DEPTH)
            p = axis_pt + r @ (p0.position - axis_pt)
            p[1] = p0.position[1]
            arm.move(LinearMotion(Pose(p, r @ PAD_DOWN), 0.01))
            turned = a
    except MagstickerError as e:
        scored["turn_error"] = str(e)
    scored["turned_deg"] = float(np.degrees(turned))
    return {"center": center, **scored}


def key_tip_error(world) -> dict:
    """Scoring only: the blade's tip and a point 25 mm behind it against the keyway axis (mm)."""
    kp = world.object_pose("key")
    ring = world.sticker_poses()["lock"].position
    out = {}
    for name, along in (("tip", 0.050), ("back", 0.025)):
        p = kp.position + kp.rotation @ np.array([0.0, -along, 0.001])
        out[name] = (p - ring)[[0, 2]] / MM
    ex = max(abs(out["tip"][0]), abs(out["back"][0]))
    ez = max(abs(out["tip"][1]), abs(out["back"][1]))
    return {"insertion_error_mm": float(np.hypot(*out["tip"])), "insertion_error_x_mm": float(ex),
            "insertion_error_z_mm": float(ez),
            "inserted": bool(ex <= SUCCESS_TOL / MM and ez <= SUCCESS_TOL / MM)}


def score(world, mag, run: dict, key_z0: float) -> dict:
    """Grasp error (chip to the disc's true centre, table plane) and whether the key was lifted."""
    face = run["disc_at_grasp"]
    err = float(np.linalg.norm(run["chip_xy"] - face[:2]))
    lifted = world.object_pose("key").position[2] - key_z0 > 0.5 * LIFT
    return {"grasp_error_mm": err / MM, "held": bool(lifted and run["held_by_gripper"]),
            "grasp_width_mm": run["width"] / MM}


def run_trial(trial_seed: int, recorder=None, method: str = "gauss-2d") -> TrialResult:
    """One trial: magnetic localization (disc, then ring) and vision alone on the same key and lock."""
    rng = np.random.default_rng([trial_seed, 0x4E7])
    err = vision_error(rng)
    lerr = lock_vision_error(rng)
    out = {}
    nan = {"insertion_error_mm": float("nan"), "inserted": False, "plug_turn_deg": 0.0}
    for magnetic in (True, False):
        w, arm, gripper, mag = make_world(trial_seed)
        disc = w.sticker_poses()["key"].position.copy()  # scoring only
        ring = w.sticker_poses()["lock"].position.copy()  # scoring only
        key_z0 = w.object_pose("key").position[2]
        m = method if magnetic else None
        try:
            run = pick(w, arm, gripper, mag, disc + err, m, recorder if magnetic else None)
            run["disc_at_grasp"] = disc
            sc = score(w, mag, run, key_z0)
            if not sc["held"]:
                out[magnetic] = ({**sc, **nan, "reason": "key not held"}, run)
                continue
            u = unlock(w, arm, mag, ring + lerr, m, lambda: key_tip_error(w))
            sc.update({k: v for k, v in u.items() if k != "center"})
            sc["plug_turn_deg"] = float(np.degrees(w.data.qpos[w.model.jnt_qposadr[
                w.model.joint("lock_plug_turn").id]]))
            sc["ring_error_mm"] = float(np.linalg.norm((u["center"] - ring)[[0, 2]])) / MM
        except MagstickerError as e:
            if magnetic:
                return TrialResult("failed", False, {"vision_error_mm": float(np.linalg.norm(err)) / MM,
                                                     "lock_vision_error_mm": float(np.linalg.norm(lerr)) / MM},
                                   reason=str(e))
            out[magnetic] = ({"grasp_error_mm": float("nan"), "held": False, **nan}, None)
            continue
        out[magnetic] = (sc, run)
    (m, run), (b, _) = out[True], out[False]
    metrics = {"vision_error_mm": float(np.linalg.norm(err)) / MM,
               "lock_vision_error_mm": float(np.linalg.norm(lerr)) / MM, **m, "method": method}
    success = bool(m["held"] and m.get("inserted", False))
    baseline = {**b, "success": bool(b["held"] and b.get("inserted", False))}
    return TrialResult("ok", success, metrics, baseline=baseline, trace=_trace(run))


def _trace(run: dict) -> Trace:
    t = np.array(run["log"]["t"]) - run["t0"]
    return Trace(t, "time, s", {"Bz": np.array(run["log"]["bz"]) / UT}, {}, [],
                 "key: gauss-2d localization of the disc (30 mm then 10 mm passes in x and y)")


TASK = Task("key", "localize the key's disc, grasp it at 20 N, localize the lock's ring, insert and turn (Fig. 8)",
            run_trial, f"blade within {SUCCESS_TOL / MM:.1f} mm of the keyway's axis in x and z, at its tip and "
            "25 mm behind it, at the pre-insertion pose (the keyway's clearance per side)",
            headline=("insertion_error_mm", "grasp_error_mm"))
