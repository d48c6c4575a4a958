"""Closing a drawer softly (the paper's Section VI.B, Figure 7).

A light toolbox with three drawers of random, unknown loads; a rect sticker (25 x 8 x
3 mm) on the box above each drawer. The fingertips push a drawer shut over an 8 cm
motion. While the drawer moves, the fingertip approaches the sticker and the field
along the sticker's axis rises; once the drawer is shut the box itself would move and
the chip-to-sticker geometry stops changing: stop there.

The stop rule, and why it is not the authors' as written: they stop when the mean
change over 10 samples is under 1 uT per sample. At the paper's MLX90393 settings
(DIG_FILT 4, OSR 0) the noise is about 1.5 uT (x, y) and 3 uT (z) per sample, so the
mean *absolute* change of a still signal averages 1.13 * sqrt(2) * sd = 2.4 uT, and
its 10-sample means still dip under 1 uT now and then: the rule fires on noise within
seconds, far from the sticker, where the signal is flat too (the demo records where:
``authors_rule_fired_mm``, a few mm into the push); its signed-change reading
(``Settled(mode="net")``) fires at once. Ours:

- the channel is the field along the sticker's nominal outward normal, in the chip
  frame (the axis its field points along in front of it: the largest change);
- armed (latched) once that channel has risen ``ARM_RISE`` above its start *and* its
  least-squares slope over ``WINDOW`` samples reached ``ARM_SLOPE``: the last millimetres
  before the drawer shuts (the closed geometry puts the chip about 13 mm from the face:
  a rise of 50 to 80 uT, steepest at the end; the start at 3 to 6 cm gives almost none);
- then stop when that slope falls under ``MAX_SLOPE``. With 1.5 uT noise the slope over
  20 samples has an sd of 1.5 * sqrt(12 / (20 * 399)) = 0.06 uT per sample, while the
  approach at 10 mm/s rises by 0.5 uT per sample or more over its last millimetres.

The push runs at 10 mm/s (the paper: 8 cm in 5 s, 16 mm/s): the box starts to slide about
0.25 s after the drawer shuts (the arm's compliance takes up the force first), and the
stop needs about half a window plus the sensor's latency. The
task logic sees only the arm, the magnetometer, and the vision stand-in (the box's
position with an error); gap and box displacement are scored from the simulation.
"""

from __future__ import annotations

import numpy as np

from ..contact.rules import ChangeFrom, Channel, Gradient, Settled
from ..errors import MagstickerError, SensorError
from ..robots.base import LinearMotion
from ..robots.pose import Pose
from ..sensors.geometry import CHIP_IN_PAD_ROTATION
from ..units import MM, UT
from .common import Task, Trace, TrialResult

PUSH = 0.08  #: m, the paper's push
SPEED = 0.010  #: m/s
FINAL_SPEED = 0.004  #: m/s once the stop is armed (the last millimetres): the force on the box builds 2.5x slower
START_BEFORE_FRONT = 0.070  #: m, fingertips start this far in front of the box's front (vision)
VISION_SD = 3 * MM  #: sd per axis of the vision stand-in's box position
PAD_ABOVE_DRAWER = 0.027  #: m, pad centre above the drawer front's centre: 5.5 mm of fingertip on the front's top, the chip 5 mm under the sticker
FINGERTIP_AHEAD = 0.0095  #: m, fingertip ahead of the pad centre along the finger
ARM_RISE = 15 * UT  #: rise of the channel from the start that (with ARM_SLOPE) arms the stop
WINDOW = 20  #: samples of the slope (slope noise sd 1.5 uT * sqrt(12 / (20 * 399)) = 0.06 uT per sample)
ARM_SLOPE = 0.35 * UT  #: per sample: 6 noise sds; the approach reaches 0.5 to 0.8 at 10 mm/s near the end
MAX_SLOPE = 0.12 * UT  #: per sample: 2 noise sds
FINAL_WINDOW = 40  #: samples of the slope at ``FINAL_SPEED`` (noise sd 1.5 uT * sqrt(12 / (40 * 1599)) = 0.02 uT per sample)
FINAL_MAX_SLOPE = 0.06 * UT  #: per sample at ``FINAL_SPEED``: 3 noise sds; the approach there is 0.14 or more
SETTLE = 0.5  #: s after the push before scoring
RETREAT = 0.01  #: m the fingertips back off after the push
CLOSED_TOL = 1 * MM  #: success: drawer gap within it ...
BOX_TOL = 1 * MM  #: ... and box displacement under it
#: pad facing +y, fingers pointing +x (into the box): x = world z, y = world x, z = world y
PAD_FORWARD = np.column_stack([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
BOX_HALF_DEPTH = 0.08  #: m, the toolbox's half depth along x (its front is at centre - this)
DRAWER_Z = (0.031, 0.095, 0.159)  #: m, drawer front centres above the table (the box's catalogue)


class DrawerStop:
    """Armed (and latched) once the channel rose ``ARM_RISE`` from its first sample with a
    slope over ``WINDOW`` samples of at least ``ARM_SLOPE`` per sample (the last millimetres
    before the drawer shuts); then holds when that slope falls under ``max_slope``.

    :meth:`rearm` starts the flat test afresh (after the push slowed down: a window that
    spans the change of speed is not the signal's own slope), with ``max_slope``
    scaled to the new speed."""

    def __init__(self, channel: Channel, max_slope: float = MAX_SLOPE):
        self.channel = channel
        self.rise = ChangeFrom(ARM_RISE, direction=+1, channel=channel)
        self.steep = Gradient(ARM_SLOPE, window=WINDOW, above=True, channel=channel)
        self.flat = Gradient(max_slope, window=WINDOW, above=False, channel=channel)
        self.armed = False

    def rearm(self, max_slope: float, window: int = WINDOW) -> None:
        self.flat = Gradient(max_slope, window=window, above=False, channel=self.channel)

    def update(self, t: float, field, saturated: bool = False) -> bool:
        """Take one sample (t s, field (3,) T); True once armed and settled."""
        risen, steep = self.rise.update(t, field, saturated), self.steep.update(t, field, saturated)
        flat = self.flat.update(t, field, saturated)
        self.armed = self.armed or (risen and steep)
        return self.armed and flat


def authors_rule(channel: Channel):
    """The authors' rule as written: mean |change| over 10 samples under 1 uT per sample."""
    return Settled(10, 1 * UT, mode="abs", channel=channel)


def make_world(trial_seed: int):
    """The toolbox world of one trial, with arm, gripper and fingertip sensor."""
    from ..robots.safety import MotionLimits
    from ..sim.mujoco.arm import MujocoArm, MujocoGripper
    from ..sim.mujoco.magnetometer import MujocoMagnetometer
    from ..sim.mujoco.world import build_world

    w = build_world(objects=("toolbox",), seed=trial_seed % (2**31))
    arm = MujocoArm(w, MotionLimits(max_step=PUSH + 0.01))
    return w, arm, MujocoGripper(w), MujocoMagnetometer(w, trial_seed=trial_seed)


def push(world, arm, gripper, mag, drawer: int, box_seen: np.ndarray, feedback: bool, recorder=None) -> dict:
    """Push drawer ``drawer`` (1..3) shut from the vision position ``box_seen`` (3,) m.

    Returns the run's log: times s, push distance m, channel T, stop index, rule events.
    """
    if recorder is not None:
        recorder.attach(world, lookat=box_seen + [-0.12, 0, 0.1], distance=0.55, azimuth=200, elevation=-20)
    gripper.move(0.0, 0.05)
    front = box_seen[0] - BOX_HALF_DEPTH
    start = np.array([front - START_BEFORE_FRONT - FINGERTIP_AHEAD, box_seen[1],
                      box_seen[2] + DRAWER_Z[drawer - 1] + PAD_ABOVE_DRAWER])
    arm.place(Pose(start, PAD_FORWARD))
    world.step(100)
    n_chip = (PAD_FORWARD @ CHIP_IN_PAD_ROTATION).T @ np.array([-1.0, 0.0, 0.0])  # sticker normal, chip frame
    channel = Channel.projection(n_chip, name="B along the sticker normal")
    rule, authors = DrawerStop(channel), authors_rule(channel)
    mag.clear()
    arm.move(LinearMotion(Pose(start + [PUSH, 0, 0], PAD_FORWARD), SPEED), asynchronous=True)
    t, x, b = [], [], []
    stop_i, authors_i, armed_i = None, None, None
    while arm.is_moving:
        try:
            s = mag.read(timeout=0.2)
        except SensorError:
            continue
        t.append(s.t)
        b.append(channel(s.field))
        x.append(arm.pose().position[0] - start[0])
        fired = rule.update(s.t, s.field, s.saturated)
        if armed_i is None and rule.armed:
            armed_i = len(b) - 1
            if feedback and FINAL_SPEED < SPEED:  # the last millimetres slowly, the flat test afresh
                arm.move(LinearMotion(Pose(start + [PUSH, 0, 0], PAD_FORWARD), FINAL_SPEED), asynchronous=True)
                rule.rearm(FINAL_MAX_SLOPE, FINAL_WINDOW)
                fired = False
        if authors.update(s.t, s.field, s.saturated) and authors_i is None:
            authors_i = len(b) - 1
        if feedback and fired and stop_i is None:
            stop_i = len(b) - 1
            arm.stop()
    arm.wait()
    pushed = float(arm.pose().position[0] - start[0])
    arm.move(LinearMotion(arm.pose().translated([-RETREAT, 0, 0]), SPEED))  # let go of the drawer
    return {"t": np.array(t), "x": np.array(x), "b": np.array(b), "stop": stop_i, "armed": armed_i,
            "authors": authors_i, "pushed": pushed}


def score(world, drawer: int, box0: np.ndarray) -> dict:
    """Drawer gap and box displacement from the simulation's truth, after ``SETTLE`` s."""
    world.step(int(SETTLE / world.timestep))
    gap = max(world.joint_value(f"toolbox_drawer{drawer}_slide"), 0.0)
    moved = float(np.linalg.norm((world.object_pose("toolbox").position - box0)[:2]))
    return {"drawer_gap_mm": gap / MM, "box_displacement_mm": moved / MM}


def run_trial(trial_seed: int, recorder=None) -> TrialResult:
    """One trial: the magnetic stop and the full-push baseline on the same random toolbox."""
    rng = np.random.default_rng([trial_seed, 0xD2A])
    drawer = int(rng.integers(1, 4))
    seen_error = np.clip(rng.normal(0, VISION_SD, 3), -2 * VISION_SD, 2 * VISION_SD) * [1, 1, 0]
    runs = {}
    for feedback in (True, False):  # the same world and the same vision error for both
        w, arm, gripper, mag = make_world(trial_seed)
        box0 = w.object_pose("toolbox").position.copy()  # scoring only (and the vision stand-in's truth)
        seen = box0 + seen_error
        opened = w.joint_value(f"toolbox_drawer{drawer}_slide")  # scoring only
        try:
            log = push(w, arm, gripper, mag, drawer, seen, feedback, recorder if feedback else None)
        except MagstickerError as e:
            return TrialResult("failed", False, {"drawer": drawer}, reason=str(e))
        runs[feedback] = (log, score(w, drawer, box0), opened)
    (log, mag_score, opened), (base_log, base_score, _) = runs[True], runs[False]
    stopped = log["stop"] is not None
    metrics = {"drawer": drawer, "opened_mm": opened / MM, **mag_score, "pushed_mm": log["pushed"] / MM,
               "stopped_on_signal": stopped,
               "authors_rule_fired_mm": (float(log["x"][log["authors"]]) / MM if log["authors"] is not None
                                         else float("nan"))}
    baseline = {**base_score, "pushed_mm": base_log["pushed"] / MM}
    success = stopped and mag_score["drawer_gap_mm"] <= CLOSED_TOL / MM and mag_score["box_displacement_mm"] < BOX_TOL / MM
    return TrialResult("ok", bool(success), metrics, baseline=baseline,
                       trace=_trace(log, drawer, "magnetic stop"), baseline_trace=_trace(base_log, drawer, "baseline"),
                       reason="" if stopped else "the signal never settled: the full push ran")


def _trace(log: dict, drawer: int, what: str) -> Trace:
    events = []
    for key, label in (("armed", "armed"), ("stop", "stop"), ("authors", "authors' rule")):
        if log[key] is not None:
            events.append((float(log["x"][log[key]] / MM), label))
    return Trace(log["x"] / MM, "push distance, mm", {"B along the sticker normal": log["b"] / UT}, {},
                 events, f"drawer {drawer}: {what} (push at {SPEED / MM:.0f} mm/s)")


TASK = Task("drawer", "close a drawer without pushing the toolbox (Fig. 7)", run_trial,
            f"stopped on the signal with the drawer gap <= {CLOSED_TOL / MM:.0f} mm and the box moved "
            f"< {BOX_TOL / MM:.0f} mm", headline=("box_displacement_mm", "drawer_gap_mm"))
