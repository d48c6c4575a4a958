"""Unlocking a door with a key (the paper's Section VI.C, Figure 8).

A key with a disc sticker (R 10, T 2 mm) on its bow lies across the table edge, the bow
overhanging; a lock with a ring sticker (ID 16, OD 26, T 1.5 mm) round its keyway
stands on a door nearby, facing the robot (+y). A vision stand-in gives both positions
with an error of 5 to 20 mm (the key's in the table plane, the lock's in the door
plane; the door's plane itself is known, as a depth camera gives it). The robot

1. localizes the lock's ring with the *empty* hand, fingers pointing at the door,
   the fingertips ``LOCK_STANDOFF`` (3 mm) from the ring's face, and keeps the
   estimate in the robot's frame (the lock does not move);
2. localizes the key's disc in the table plane (the paper's 2D Gaussian, or our
   ``model``), grasps the key at 20 N without feedback (the paper) and lifts it;
3. goes to the stored ring centre plus the key-in-hand offset (the paper's 4 mm: chip
   depth 2 mm plus half the key and the magnet, 2 mm, along the pad's normal; the
   blade's reach along the fingers), inserts the blade 25 mm along -y and turns the
   key 180 degrees.

Why the ring is localized first, with the empty hand (physical reasons, measured in
this MJCF; see docs/benchmarks/key.md): the ring is weak (a 4 mT sticker, 1.5 mm thick,
with a 16 mm hole). With the key held, the paper's order, the chip cannot come near it:
fingers pointing at the door, the blade sticks out 68 mm past the chip (about 1 uT from
the ring there); hand pointing down with the finger's back to the door, the finger's
slanted back (the FR3 finger is 26 mm thick at its base, 14 mm at its tip) keeps the
chip 24 mm from the ring, where it changes the field by about 6 uT, under the
detector's 10 smoothed-noise sds (the previous version refused there in 10 of 10
trials). With the empty hand pointing at the door the chip is only 9.4 mm behind the
fingertip's end (the FR3 finger mesh ends 53.9 mm from the finger's base, the pad's
centre is at 44.5 mm), so at a 3 mm standoff it is 12.4 mm from the ring's face: the
ring then changes the axial field (chip y) by about 25 uT and each lateral field by
+-20 uT, crossing zero over its centre - four times the signal and a sharp lateral
zero. The MJCF's finger is franky-sim's FR3 mesh, not a choice of ours; the pad
(4 mm, our fingertip) sits where the stock rubber pad does. Localizing before the
grasp costs one extra move; the lock does not move, so the estimate stays valid, and
the key-in-hand offset is known from the key's drawing and the disc localization (the
chip is centred on the disc, the disc on the blade's axis).

Methods. Ring: ``model`` (all three axes, the exact ring field; the lateral zero
crossings pin the centre), run twice: the second localization starts on the first
estimate (trusted: ok), so its passes sample the field symmetrically about the centre.
Measured on 16 starts (docs/benchmarks/key.md): one round leaves up to 0.8 mm in x (the
first pass runs 5 to 20 mm off the centre, where the ring's imperfections, which the
model does not know, and the sensor latency, which it fits, pull the fit), two rounds
0.33 mm at most. Its passes stay at the start's standoff (``close_standoff`` 50 mm: it
may not descend toward the door, where the fingertips would touch it) and run at 5 mm/s
(at 20 mm/s the fitted latency wanders to its bound and drags x by 0.5 mm). The paper's
``gauss-2d`` is kept as an option on the axial component (the ring's axis lies in the
pad's plane here, so the component the paper's Bz stood for is the chip's y; the wrapper
:class:`_AxialAsBz` hands it to the method as Bz), but it refused (not_found / failed)
in 9 of 10 starts and missed by 1.6 mm in the tenth: the ring's axial field is flat over its hole (25 uT, +-10 mm) and
falls to zero at 20 mm, which a Gaussian does not describe. Disc: ``model`` (0.1 to 0.2
mm in x, across the blade) or the paper's ``gauss-2d`` (0.3 to 0.45 mm in x, and 2 to 5
mm misses from starts near 20 mm). The disc's localization starts at least 15 mm beyond
the table edge (:func:`disc_scan_start`: the hand's housing, 37 mm behind the pad, pushes
the bow otherwise). Both localizers are used as they are. A localization that is not ok
(not_found, failed) stops the trial before any move on it.

World facts this relies on (world/mjcf/objects.py, changed with this version): the lock
stands 0.25 m above the table (at 0.15 m the pointing hand's housing, which reaches 104 mm
below the fingers' centre line, swept the key off the table during the ring's search);
the keyway is cut through a plug that turns in a bore of the door (a slot through the
door itself held the blade against any turn).

Success (scored from the simulation's truth, which the task never reads): the blade
*enters* the keyway, whose clearance is ``KEYWAY_CLEARANCE`` 0.5 mm per side (slot
9 x 3 mm for the 8 x 2 mm blade): after the insertion move its tip is at least
``ENTERED_DEPTH`` (22 mm of the 25 mm commanded) past the ring's face. Reported beside
it: the blade's lateral error against the keyway's axis at the pre-insertion pose
(``insertion_error_mm``, x and z at the tip and 25 mm behind it), whether the plug
turned (``unlocked``: at least 170 degrees), the ring and grasp errors. The baseline
does the same at the vision positions.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import EstimateError, MagstickerError
from ..localize.model import ModelConfig, ModelLocalizer
from ..localize.paper import Gauss2D
from ..robots.base import LinearMotion
from ..robots.pose import Pose
from ..sensors.geometry import FingertipGeometry
from ..spec.sticker import StickerSpec
from ..units import MM, UT
from .common import Task, Trace, TrialResult

PAD_DOWN = np.diag([1.0, -1.0, -1.0])  #: pad facing down, hand horizontal pointing -y (at the door, off the table edge)
VISION_ERROR = (5 * MM, 20 * MM)  #: range of the vision stand-in's error magnitude in the table plane, m
DISC_FACE_Z = 0.0043  #: m, nominal height of the disc's face (bow 2.3 mm + disc 2 mm on the table)
KEY_MID_Z = 0.00215  #: m, nominal middle of the key's thickness at the bow
SCAN_STANDOFF = 0.010  #: m, pad above the face while localizing the disc
TABLE_EDGE_Y = 0.25  #: m, the table's edge the key lies across (the set-up, which vision sees; the MJCF's edge)
EDGE_MARGIN = 0.015  #: m, the disc's localization starts at least this far beyond the edge
APPROACH_BACK = 0.05  #: m, the hand comes down this far beyond the key (+y, off the table) and slides in
GRASP_FORCE = 20.0  #: N, the paper's grasp
LIFT = 0.03  #: m
KEYWAY_CLEARANCE = 0.5 * MM  #: the MuJoCo keyway's clearance per side (world/mjcf/objects.py)
DISC_METHODS = {"gauss-2d": Gauss2D, "model": ModelLocalizer}
RING_METHODS = ("model", "gauss-2d")
KEY_OFFSET = 4 * MM  #: chip to the blade's mid-plane along the pad normal (chip depth 2 + key and magnet 2, the paper)
BLADE_REACH = 68 * MM  #: chip to the blade's tip along the fingers (the key's drawing: disc centre 18 mm past the bow's end, blade 50 mm)
FINGER_REACH = 9.4 * MM  #: chip (and pad centre) to the fingertip's end along the fingers (the FR3 finger mesh)
LOCK_STANDOFF = 3 * MM  #: fingertips to the ring's face while localizing it with the empty hand
RING_SCAN_DISTANCE = FINGER_REACH + LOCK_STANDOFF  #: chip to the ring's face while localizing it, m
PRE_INSERT = 10 * MM  #: blade tip to the ring face before the insertion
INSERT_DEPTH = 25 * MM  #: how far the blade tip goes past the ring's face (ring 1.5 + door 20 + 3.5 into the plug)
ENTERED_DEPTH = 22 * MM  #: the tip at least this far past the ring's face after the insertion: the key went in
UNLOCKED_DEG = 170.0  #: the plug turned at least this far: unlocked
LOCK_VISION_ERROR = (5 * MM, 20 * MM)  #: the vision stand-in's error on the keyhole, in the door plane, m
INSERT_SPEED = 0.01  #: m/s
TURN_STEPS = 4  #: the 180-degree turn in this many moves (the pad follows the arc closely)
#: model localizations of the ring, each started on the last estimate (see the module docstring)
RING_ROUNDS = 2
RING_SCAN_WIDTH = 0.01  #: m, the hand's opening while it localizes the ring
MODEL_RING = ModelConfig(close_standoff=0.05, scan_speed=0.005)  #: see the module docstring


def user_disc(center) -> StickerSpec:
    """The key's disc as its user knows it, at the vision position ``center`` (3,) m."""
    return StickerSpec(name="key", shape="disc", radius=10 * MM, thickness=2 * MM, remanence=4000 * UT,
                       center=np.asarray(center, float), normal=np.array([0.0, 0.0, 1.0]))


def user_ring(center) -> StickerSpec:
    """The lock's ring (ID 16, OD 26, T 1.5 mm) as its user knows it, at ``center`` (3,) m, facing +y."""
    return StickerSpec(name="lock", shape="ring", inner_radius=8 * MM, outer_radius=13 * MM, thickness=1.5 * MM,
                       remanence=4000 * UT, center=np.asarray(center, float),
                       normal=np.array([0.0, 1.0, 0.0]))


def make_world(trial_seed: int):
    from ..robots.safety import MotionLimits
    from ..sim.mujoco.arm import MujocoArm, MujocoGripper
    from ..sim.mujoco.magnetometer import MujocoMagnetometer
    from ..sim.mujoco.world import build_world

    w = build_world(objects=("key", "lock"), seed=trial_seed % (2**31))
    # the key turns in the lock in moves of 45 degrees
    arm = MujocoArm(w, MotionLimits(max_step=0.12, max_rotation=np.radians(91.0)))
    return w, arm, MujocoGripper(w), MujocoMagnetometer(w, trial_seed=trial_seed)


def vision_error(rng) -> np.ndarray:
    """(3,) m: a random direction in the table plane, magnitude uniform in ``VISION_ERROR``."""
    a, r = rng.uniform(0, 2 * np.pi), rng.uniform(*VISION_ERROR)
    return np.array([r * np.cos(a), r * np.sin(a), 0.0])


def lock_vision_error(rng) -> np.ndarray:
    """(3,) m: a random direction in the door plane (x, z), magnitude uniform in ``LOCK_VISION_ERROR``."""
    a, r = rng.uniform(0, 2 * np.pi), rng.uniform(*LOCK_VISION_ERROR)
    return np.array([r * np.cos(a), 0.0, r * np.sin(a)])


def chip_position(pose: Pose) -> np.ndarray:
    """(3,) m: the chip's centre for the pad at ``pose`` (2 mm inside the pad)."""
    return pose.position + pose.rotation @ FingertipGeometry().chip_in_pad().position


# ---------------------------------------------------------------------------- magnetometer views
class _Logged:
    """The magnetometer, recording each sample (t, field) for the figure; passes everything through."""

    def __init__(self, mag, log):
        self._mag, self._log = mag, log

    def __getattr__(self, name):
        return getattr(self._mag, name)

    def _keep(self, s):
        self._log["t"].append(s.t)
        self._log["field"].append(np.asarray(s.field, float))
        return s

    def read(self, timeout: float = 1.0):
        return self._keep(self._mag.read(timeout))

    def read_available(self):
        return [self._keep(s) for s in self._mag.read_available()]


class _AxialAsBz:
    """The magnetometer turned so the ring's axial field reads as Bz, for the paper's gauss-2d.

    The hand points at the door: the ring's axis is the chip's y, in the pad's plane. The
    paper's method fits a Gaussian to the component along the magnet's axis (its Bz, the
    chip facing the magnet); here that is the chip's y. This view rotates the reading by
    90 degrees about the chip's x, (x, y, z) -> (x, -z, y), a proper rotation: Bz' = By.
    """

    def __init__(self, mag):
        self._mag = mag

    def __getattr__(self, name):
        return getattr(self._mag, name)

    @staticmethod
    def _turn(s):
        f = np.asarray(s.field, float)
        return dataclasses.replace(s, field=np.array([f[0], -f[2], f[1]]))

    def read(self, timeout: float = 1.0):
        return self._turn(self._mag.read(timeout))

    def read_available(self):
        return [self._turn(s) for s in self._mag.read_available()]


# ---------------------------------------------------------------------------- the task's steps
def ring_scan_pose(center) -> Pose:
    """Pad pose, fingers at the door: the chip on the ring's axis through ``center`` (3,) m
    (the ring's face centre), ``RING_SCAN_DISTANCE`` in front of the face."""
    chip = np.asarray(center, float) + np.array([0.0, RING_SCAN_DISTANCE, 0.0])
    return Pose(chip - CHIP_DEPTH_DOWN, PAD_DOWN)


CHIP_DEPTH_DOWN = np.array([0.0, 0.0, FingertipGeometry().depth])  #: chip minus pad, pad facing down, m


def locate_lock(arm, mag, seen: np.ndarray, method: str) -> np.ndarray:
    """Localize the lock's ring with the empty hand from its vision position ``seen`` (3,)
    m (face centre; its y, the door's plane, is known). Returns the face centre (3,) m in
    the robot's frame. Raises EstimateError when the localization is not ok (no move is
    made on it)."""
    if method not in RING_METHODS:
        raise MagstickerError(f"key: unknown ring method {method!r}; allowed: {', '.join(RING_METHODS)}")
    start = np.asarray(seen, float)
    for k in range(RING_ROUNDS if method == "model" else 1):
        if k > 0:  # start the next round on the (trusted) estimate, at the same standoff
            arm.move(LinearMotion(ring_scan_pose(start), 0.02))
        sticker = user_ring(start)
        if method == "model":
            loc = ModelLocalizer(MODEL_RING).localize(arm, mag, sticker)
        else:
            loc = Gauss2D().localize(arm, _AxialAsBz(mag), sticker)
        if not loc.ok:
            raise EstimateError(loc.status, f"lock's ring ({method}, round {k + 1}): {loc.reason}")
        centre = chip_position(arm.pose()) if method == "gauss-2d" else np.asarray(loc.center, float)
        start = np.array([centre[0], seen[1], centre[2]])  # the door's plane is known
    return start


def disc_scan_start(seen: np.ndarray) -> np.ndarray:
    """Where the disc's localization starts: the vision position, but at least
    ``EDGE_MARGIN`` beyond the table's edge (the bow overhangs it: that is the set-up).
    The hand's housing reaches 37 mm behind the pad, so a scan pass that brings the pad
    nearer than about 30 mm to the bow's end (edge + 30 mm) pushes the key (measured: a
    start 15 mm short of the disc in y moved the key 5 mm and the fit refused)."""
    out = np.asarray(seen, float).copy()
    out[1] = max(out[1], TABLE_EDGE_Y + EDGE_MARGIN)
    return out


def go_to_key(arm, gripper, seen: np.ndarray) -> None:
    """From anywhere in front of the door to the disc's scan pose over its vision position
    ``seen``: back off the door, come down beyond the table edge (the open hand's lower
    finger passes below the table top there), slide in under the bow."""
    here = arm.pose().position
    arm.move(LinearMotion(Pose(here + [0, 0.06, 0], PAD_DOWN), 0.05))
    scan = np.array([seen[0], seen[1], DISC_FACE_Z + SCAN_STANDOFF])
    above = scan + [0, APPROACH_BACK, 0.10]
    _segments(arm, above, 0.05)
    gripper.move(0.08, 0.1)  # the pad rises with the finger as the hand opens
    _segments(arm, scan + [0, APPROACH_BACK, 0], 0.05)
    arm.move(LinearMotion(Pose(scan, PAD_DOWN), 0.03))


def _segments(arm, target, speed: float, step: float = 0.1) -> None:
    start = arm.pose().position
    d = np.asarray(target, float) - start
    n = max(int(np.ceil(np.linalg.norm(d) / step)), 1)
    for k in range(1, n + 1):
        arm.move(LinearMotion(Pose(start + d * k / n, PAD_DOWN), speed))


def pick(world, arm, gripper, mag, seen: np.ndarray, method: str | None) -> dict:
    """Localize the disc from the scan pose over ``seen`` (unless ``method`` is None: vision
    alone), grasp at 20 N and lift. Returns the run's figures (chip position at the grasp)."""
    world.step(100)
    if method is not None:
        loc = DISC_METHODS[method]().localize(arm, mag, user_disc([seen[0], seen[1], DISC_FACE_Z]))
        if not loc.ok:
            raise EstimateError(loc.status, f"key's disc ({method}): {loc.reason}")
        if method == "model":  # go over the estimated centre (trusted: the fit is ok)
            c = np.asarray(loc.center, float)
            arm.move(LinearMotion(Pose([c[0], c[1], arm.pose().position[2]], PAD_DOWN), 0.02))
    here = arm.pose().position
    chip_xy = chip_position(arm.pose())[:2]
    # centre the hand on the key's thickness, then close on it at 20 N
    arm.move(LinearMotion(Pose([here[0], here[1], KEY_MID_Z + gripper.width() / 2], PAD_DOWN), 0.02))
    held = gripper.grasp(0.005, 0.02, GRASP_FORCE)
    grasp_t = world.time
    arm.move(LinearMotion(arm.pose().translated([0, 0, LIFT]), 0.02))
    world.step(300)
    return {"chip_xy": chip_xy, "held_by_gripper": bool(held), "width": gripper.width(), "grasp_t": grasp_t}


def insertion_pad_pose(center, tip_gap: float) -> Pose:
    """Pad pose (pad down, fingers -y) that puts the blade's tip ``tip_gap`` m in front of
    the ring face at ``center`` (3,), the chip ``KEY_OFFSET`` above the keyway's axis."""
    chip = np.asarray(center, float) + np.array([0.0, BLADE_REACH + tip_gap, KEY_OFFSET])
    return Pose(chip - CHIP_DEPTH_DOWN, PAD_DOWN)


def unlock(world, arm, center: np.ndarray, score_fn=None) -> dict:
    """Carry the held key to the ring centre ``center`` (3,) m (face centre, estimated or
    seen) plus the key-in-hand offset, insert along -y (the door's normal) and turn 180
    degrees. ``score_fn()`` is called at the pre-insertion pose (scoring only)."""
    here = arm.pose().position
    pre = insertion_pad_pose(center, PRE_INSERT)
    _segments(arm, [here[0], here[1], pre.position[2]], 0.05)
    _segments(arm, pre.position + [0, 0.03, 0], 0.05)
    arm.move(LinearMotion(pre, 0.02))
    world.step(200)
    scored = score_fn() if score_fn is not None else {}
    t_insert = world.time
    arm.move(LinearMotion(insertion_pad_pose(center, -INSERT_DEPTH), INSERT_SPEED))
    world.step(200)
    t_turn = world.time
    turned = 0.0
    p0 = insertion_pad_pose(center, -INSERT_DEPTH)
    try:  # turn 180 degrees about the keyway's axis, anticlockwise as the robot sees it (+y)
        for k in range(1, TURN_STEPS + 1):
            a = np.pi * k / TURN_STEPS
            r = _about_y(a)
            p = center + r @ (p0.position - center)
            p[1] = p0.position[1]
            arm.move(LinearMotion(Pose(p, r @ PAD_DOWN), 0.01))
            turned = a
    except MagstickerError as e:
        scored["turn_error"] = str(e)
    world.step(200)
    return {**scored, "turned_deg": float(np.degrees(turned)), "t_insert": t_insert, "t_turn": t_turn}


def _about_y(a: float) -> np.ndarray:
    """Rotation by ``a`` rad about world +y (the keyway's axis, out of the door): the way
    the lock's plug turns, and the way this arm can roll its hand from the insertion pose
    (its last joint has about 45 degrees left the other way)."""
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


# ---------------------------------------------------------------------------- scoring (truth)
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
            "aligned": bool(ex <= KEYWAY_CLEARANCE / MM and ez <= KEYWAY_CLEARANCE / MM)}


def tip_depth(world) -> float:
    """Scoring only: how far the blade's tip is past the ring's face (along -y), m."""
    kp = world.object_pose("key")
    tip = kp.position + kp.rotation @ np.array([0.0, -0.050, 0.001])
    return float(world.sticker_poses()["lock"].position[1] - tip[1])


def grasp_score(world, run: dict, disc: np.ndarray, key_z0: float) -> dict:
    """Grasp error (chip to the disc's true centre, table plane) and whether the key was lifted."""
    err = float(np.linalg.norm(run["chip_xy"] - disc[:2]))
    lifted = world.object_pose("key").position[2] - key_z0 > 0.5 * LIFT
    return {"grasp_error_mm": err / MM, "grasp_error_x_mm": float(abs(run["chip_xy"][0] - disc[0])) / MM,
            "held": bool(lifted and run["held_by_gripper"]), "grasp_width_mm": run["width"] / MM}


def run_once(trial_seed: int, key_err, lock_err, disc_method: str | None, ring_method: str | None,
             recorder=None) -> tuple[dict, dict]:
    """One run in a fresh world: magnetic when the methods are given, vision alone when
    they are None. Returns (figures, log). Raises MagstickerError when the task refuses."""
    w, arm, gripper, mag = make_world(trial_seed)
    if recorder is not None:
        recorder.attach(w, lookat=[0.43, 0.2, 0.07], distance=0.55, azimuth=60, elevation=-20)
    disc = w.sticker_poses()["key"].position.copy()  # scoring only
    ring = w.sticker_poses()["lock"].position.copy()  # scoring only
    key_z0 = w.object_pose("key").position[2]
    log = {"t": [], "field": [], "events": []}
    lm = _Logged(mag, log)
    seen_disc, seen_ring = disc_scan_start(disc + key_err), ring + lock_err
    out = {}
    if ring_method is not None:
        scan = ring_scan_pose(seen_ring)
        gripper.move(RING_SCAN_WIDTH, 0.1)  # the hand's housing stays 104 mm + half this below the pad
        arm.place(Pose(scan.position + [0, 0.06, 0.05], PAD_DOWN))  # set-up: in front of the door
        arm.move(LinearMotion(scan, 0.05))
        w.step(100)
        log["events"].append((w.time, "ring scan"))
        centre = locate_lock(arm, lm, seen_ring, ring_method)
        out["ring_error_mm"] = float(np.linalg.norm((centre - ring)[[0, 2]])) / MM
        go_to_key(arm, gripper, seen_disc)
    else:
        centre = seen_ring
        gripper.move(0.08, 0.1)
        arm.place(Pose([seen_disc[0], seen_disc[1], DISC_FACE_Z + SCAN_STANDOFF], PAD_DOWN))
    log["events"].append((w.time, "disc scan"))
    run = pick(w, arm, gripper, lm, seen_disc, disc_method)
    log["events"].append((run["grasp_t"], "grasp 20 N"))
    out.update(grasp_score(w, run, disc, key_z0))
    if not out["held"]:
        return {**out, "entered": False, "unlocked": False, "reason": "key not held"}, log
    u = unlock(w, arm, centre, lambda: key_tip_error(w))
    log["events"] += [(u["t_insert"], "insert"), (u["t_turn"], "turn")]
    out.update({k: v for k, v in u.items() if not k.startswith("t_")})
    out["tip_depth_mm"] = tip_depth(w) / MM
    out["entered"] = bool(out["tip_depth_mm"] >= ENTERED_DEPTH / MM)
    out["plug_turn_deg"] = float(np.degrees(w.joint_value("lock_plug_turn")))
    out["unlocked"] = bool(out["plug_turn_deg"] >= UNLOCKED_DEG)
    return out, log


def run_trial(trial_seed: int, recorder=None, disc_method: str = "model", ring_method: str = "model",
              baseline: bool = True) -> TrialResult:
    """One trial: magnetic localization (the ring with the empty hand, then the disc) and
    vision alone, on the same key, lock and vision errors."""
    rng = np.random.default_rng([trial_seed, 0x4E7])
    err = vision_error(rng)
    lerr = lock_vision_error(rng)
    head = {"vision_error_mm": float(np.linalg.norm(err)) / MM, "lock_vision_error_mm": float(np.linalg.norm(lerr)) / MM}
    try:
        m, log = run_once(trial_seed, err, lerr, disc_method, ring_method, recorder)
    except MagstickerError as e:
        return TrialResult("failed", False, head, reason=str(e))
    b = None
    if baseline:
        try:
            b, _ = run_once(trial_seed, err, lerr, None, None)
        except MagstickerError as e:  # the baseline broke off (e.g. the arm stopped): not entered
            b = {"entered": False, "unlocked": False, "reason": str(e)}
        b = {k: v for k, v in b.items() if k != "reason"}
        b["success"] = bool(b.get("entered", False))
    metrics = {**head, **{k: v for k, v in m.items() if k != "reason"}, "disc_method": disc_method,
               "ring_method": ring_method}
    return TrialResult("ok", bool(m.get("entered", False)), metrics, reason=m.get("reason", ""), baseline=b,
                       trace=_trace(log, disc_method, ring_method))


def _trace(log: dict, disc_method, ring_method) -> Trace:
    t = np.array(log["t"])
    f = np.array(log["field"]) if log["field"] else np.zeros((0, 3))
    t0 = t[0] if len(t) else 0.0
    return Trace(t - t0, "time, s", {f"B{a}": f[:, k] / UT for k, a in enumerate("xyz")}, {},
                 [(float(te - t0), label) for te, label in log["events"]],
                 f"key: ring ({ring_method}, empty hand at the door), disc ({disc_method}), insertion")


TASK = Task("key", "localize the lock's ring and the key's disc, grasp at 20 N, insert and turn (Fig. 8)",
            run_trial, f"the blade enters the keyway (clearance {KEYWAY_CLEARANCE / MM:.1f} mm per side): its tip "
            f"at least {ENTERED_DEPTH / MM:.0f} mm past the ring's face after the {INSERT_DEPTH / MM:.0f} mm insertion",
            headline=("insertion_error_mm", "ring_error_mm", "grasp_error_mm", "unlocked"))
