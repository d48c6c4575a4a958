"""The pipette task (paper Section VI.D, Figure 9): fill a 10 mL pipette and dispense
five drops at each of three sizes by signal changes beyond minimum contact.

The robot closes on the pipette's ring sticker in steps to minimum contact, lifts it,
dips it in the beaker, fills it by closing fully (the gripper's 20 N grasp) and
returning to minimum contact, raises it over the dish, and for each drop moves the
fingers in small increments until the signal has changed by a further ``size`` (15,
30 or 50 uT) from its value at minimum contact, holds, and goes on. The direction of
the change is the one the full squeeze showed (for a ring around a tube the paper saw
the signal fall). Before each size it refills, so each size starts from minimum
contact with a full bulb (the paper's five large drops, 250 uT, are more than its
200 uT full-squeeze range).

:func:`run_pipette` is the task on any `Arm`, `Gripper` and `Magnetometer`; the drop
volumes are scored from the world's bulb model by :func:`simulate_pipette`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..contact.rules import Channel
from ..errors import ConfigError, EstimateError, MagstickerError
from ..robots.base import Arm, Gripper
from ..sensors.base import Magnetometer
from .common import Task, TrialResult
from .grip import (MinimumContact, SignalTrace, close_to_minimum_contact, mean_of, move_in_segments, read_for,
    read_n, signal_figure)


@dataclass(frozen=True)
class PipetteConfig:
    """Settings of the pipette task (SI units).

    Attributes:
        sizes: signal change per drop for each drop size, T (the paper: 15, 30, 50 uT).
        drops: drops per size.
        increment: finger travel per increment while squeezing toward a target, m.
        hold_time: hold after each drop target is reached, s.
        fill_force: grasp force of the full squeeze, N. The bulb under the sleeve
            (1500 N/m) reaches its 3 mm travel at 4.5 N; 6 N holds it there (20 N pushed
            the joint 0.6 mm past that soft limit).
        step, speed, min_width: minimum contact (see ``grip.close_to_minimum_contact``).
        pipette_width: the sleeve's width across the grasp (vision's size), m.
        extra_close: how far inside the minimum-contact opening the hold grasp aims, m.
        hold_force: the hold's grasp force, N. The hold is force-controlled: minimum
            contact on the sleeve may come out a millimetre wide (the 'object width
            reached' branch), and a hold at a fixed opening past it then barely touches
            the sleeve: the pipette slid 17 mm down the fingers on the lift, the pad ended
            above the sleeve and the full squeeze never compressed it (7 of 10 trials).
            A set force grips the same way whatever that error. Why 0.85 N and not less:
            the signal follows the sleeve's wall indentation, which goes about as the log
            of the force (``world.mujoco_sensor.sleeve_indent``), while the drawn-up
            volume follows the bulb's travel, linear in the force; so a signal step
            dispenses more the firmer the hold. From 0.6 N a 15 uT step drew less than one
            drop (none fell); from 0.75 N one fell in 2 of 5; 0.9 N gave 1 / 2-3 / 7 drops
            at 15 / 30 / 50 uT, 1.2 N 3 / 6 / 11 (one trial each, simulate_pipette(1)).
        step_discard: samples dropped after each increment before the 3 that are averaged:
            the ones in flight (15 ms USB latency) were measured while the bulb was still
            settling, and stopping on them overshot the 30 uT step into a third drop.
        confirm_samples: when the 3-sample mean first reads past a drop's target, this many
            more samples are averaged and the squeeze stops only if their mean is past it
            too (else it goes on by another increment). A sample's Bz scatters by about
            3.5 uT here (seen at a fixed opening in trial 0) and one increment moves it
            by about 4.5 uT, so a 3-sample mean (about 2 uT) often crossed a 15 uT target one
            increment early: one such stop (settled -14.4 uT) pushed out less than a Tate
            drop, surface tension held it and the next drop was two (trial 0, CV 56 %).
        base_samples: samples averaged for the signal at the hold that each drop's target
            is counted from (20 gave about 0.8 uT of scatter on every target).
        refill_each_drop: fill before every drop and squeeze each by ``size`` from minimum
            contact; otherwise fill once per size and squeeze by 1, 2, .. 5 times ``size``
            (the paper's way, which needs a full-squeeze range over 5 times the largest size).
        lift: height the pipette is lifted out of its rack, m. dip: how far the tip
            goes down into the beaker, m. carry_speed: m/s.
    """

    sizes: tuple = (15e-6, 30e-6, 50e-6)
    drops: int = 5
    increment: float = 0.05e-3
    hold_time: float = 0.5
    fill_force: float = 6.0
    step: float = 2e-3
    speed: float = 0.01
    min_width: float = 0.005
    pipette_width: float = 0.017
    lift: float = 0.06
    dip: float = 0.03
    carry_speed: float = 0.05
    extra_close: float = 1.0e-3
    refill_each_drop: bool = True
    hold_force: float = 0.85
    step_discard: int = 2
    confirm_samples: int = 20
    base_samples: int = 50

    def __post_init__(self):
        if not self.sizes or any(not s > 0 for s in self.sizes) or int(self.drops) < 1:
            raise ConfigError(f"PipetteConfig: sizes must be > 0 T and drops >= 1; got {self.sizes}, {self.drops}")
        if int(self.confirm_samples) < 1 or int(self.base_samples) < 1:
            raise ConfigError("PipetteConfig.confirm_samples and base_samples must be >= 1; got "
                              f"{self.confirm_samples}, {self.base_samples}")
        for name in ("increment", "hold_time", "fill_force", "step", "speed"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"PipetteConfig.{name} must be > 0 (SI units); got {getattr(self, name)}")


@dataclass
class Drop:
    """One commanded drop: size index, target change from minimum contact (T, signed),
    the change reached (T), the opening (m) and the time window [t_start, t_end) s."""

    size: int
    target: float
    reached: float
    width: float
    t_start: float
    t_end: float


@dataclass
class PipetteResult:
    status: str = "ok"
    reason: str = ""
    contact: MinimumContact | None = None
    squeeze_sign: float = -1.0
    full_change: float = float("nan")  #: signal change at the full squeeze, T
    drops: list = field(default_factory=list)
    fills: list = field(default_factory=list)  #: (t_start, t_end) s of each fill
    trace: SignalTrace = field(default_factory=SignalTrace)


def run_pipette(arm: Arm, gripper: Gripper, mag: Magnetometer, beaker_xy, dish_xy,
                config: PipetteConfig | None = None, channel: Channel | None = None) -> PipetteResult:
    """Grasp, lift, fill and dispense; see the module docstring.

    Args:
        arm, gripper, mag: the robot and fingertip; the open hand starts around the sleeve.
        beaker_xy, dish_xy: (2,) centres, m, base frame. pipette position is where the
            hand starts.
        config: task settings. channel: the signal (default Bz).
    """
    cfg = config or PipetteConfig()
    ch = channel or Channel.bz()
    res = PipetteResult()
    tr = res.trace
    try:
        res.contact = close_to_minimum_contact(gripper, mag, tr, min_width=cfg.min_width, step=cfg.step,
                                               speed=cfg.speed, channel=ch,
                                               accept_below=cfg.pipette_width + 0.002)
    except EstimateError as e:
        res.status, res.reason = "failed", f"grasp: {e.reason}"
        return res
    contact_w = _hold(gripper, cfg, res.contact.width)
    here = np.asarray(arm.pose().position[:2], float)
    offset = here - arm.pose().position[:2]
    try:
        move_in_segments(arm, arm.pose().position + [0, 0, cfg.lift], cfg.carry_speed)
        tr.mark(arm.now(), "lifted")
        for k, size in enumerate(cfg.sizes):
            for j in range(int(cfg.drops)):
                if j == 0 or cfg.refill_each_drop:
                    _fill(res, arm, gripper, mag, cfg, ch, contact_w, np.asarray(beaker_xy, float) + offset)
                    p = arm.pose().position
                    move_in_segments(arm, np.r_[np.asarray(dish_xy, float) + offset, p[2]], cfg.carry_speed)
                    tr.mark(arm.now(), f"over the dish: drops of {size * 1e6:.0f} uT")
                    base = mean_of(read_n(mag, gripper, tr, cfg.base_samples), ch)
                steps = 1 if cfg.refill_each_drop else j + 1
                res.drops.append(_drop(res, gripper, mag, cfg, ch, k, base + res.squeeze_sign * steps * size, base))
                if cfg.refill_each_drop:
                    _hold(gripper, cfg, contact_w)
            _hold(gripper, cfg, contact_w)
            read_n(mag, gripper, tr, 20)
    except MagstickerError as e:
        res.status, res.reason = "failed", str(e)
    return res


def _hold(gripper, cfg, width: float) -> float:
    """Grasp at ``cfg.hold_force`` around ``width`` m (the sleeve's opening); the opening
    reached, m. From a squeeze the fingers open back until the sleeve pushes with that force."""
    gripper.grasp(width - cfg.extra_close, cfg.speed, cfg.hold_force, epsilon_inner=0.006, epsilon_outer=0.006)
    return gripper.width()


def _fill(res, arm, gripper, mag, cfg, ch, contact_w, beaker_xy) -> None:
    tr = res.trace
    p = arm.pose().position
    move_in_segments(arm, np.r_[beaker_xy, p[2]], cfg.carry_speed)
    move_in_segments(arm, np.r_[beaker_xy, p[2] - cfg.dip], cfg.carry_speed)
    base = mean_of(read_n(mag, gripper, tr, 20), ch)
    t0 = tr.t[-1]
    gripper.grasp(contact_w - 0.004, cfg.speed, cfg.fill_force, epsilon_inner=0.004, epsilon_outer=0.004)
    full = mean_of(read_for(mag, gripper, tr, 1.0)[-30:], ch)  # the grasp returns before the squeeze settles
    if not np.isfinite(res.full_change):
        res.full_change = full - base
        res.squeeze_sign = 1.0 if full > base else -1.0
    _hold(gripper, cfg, contact_w)
    read_for(mag, gripper, tr, 0.5)
    res.fills.append((t0, tr.t[-1]))
    tr.mark(tr.t[-1], "filled")
    move_in_segments(arm, np.r_[beaker_xy, p[2]], cfg.carry_speed)


def _drop(res, gripper, mag, cfg, ch, size: int, target: float, base: float) -> Drop:
    tr = res.trace
    sign = res.squeeze_sign
    t0 = tr.t[-1]
    w = gripper.width()
    x = mean_of(read_n(mag, gripper, tr, 3), ch)
    while True:
        if sign * (x - target) >= 0:  # past the target on a short mean: confirm on a longer one
            x = mean_of(read_n(mag, gripper, tr, int(cfg.confirm_samples)), ch)
            if sign * (x - target) >= 0:
                break
        w -= cfg.increment
        if w < cfg.min_width:
            raise MagstickerError(f"the signal change {abs(target - base) * 1e6:.0f} uT was not reached "
                                  "before the fingers closed")
        gripper.move(w, cfg.speed)
        x = mean_of(read_n(mag, gripper, tr, cfg.step_discard + 3)[cfg.step_discard:], ch)
    held = read_for(mag, gripper, tr, cfg.hold_time)
    reached = mean_of(held[-10:], ch) - base
    tr.mark(tr.t[-1], f"drop: {reached * 1e6:+.0f} uT")
    return Drop(size, target - base, reached, gripper.width(), t0, tr.t[-1])


# -- one trial in the MuJoCo world, scored from the simulation's truth -------------------
PAD_PLUS_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  #: hand down, pad facing +y


def simulate_pipette(seed: int, make_magnetometer=None, config: PipetteConfig | None = None,
                     recorder=None) -> dict:
    """Build the world with the pipette, run :func:`run_pipette` once, score it.

    Args:
        seed: the trial's seed.
        make_magnetometer: ``f(world, sticker_name, seed) -> Magnetometer`` over the world.
        config: task settings.
    Returns:
        per-trial figures in human units (``drop_volume_mL`` per size, their mean and
        CV), ``status``, ``reason`` and ``result`` (the `PipetteResult`).
    """
    from ..robots.pose import Pose
    from ..sim.fluids import ML, Beaker, PipetteBulb, attach_pipette, bulb_volume
    from ..sim.mujoco.arm import MujocoArm, MujocoGripper
    from ..sim.mujoco.world import build_world
    from .ketchup import default_magnetometer, grip_friction

    cfg = config or PipetteConfig()
    world = build_world(objects=("pipette",), seed=seed)
    grip_friction(world)
    arm, gripper = MujocoArm(world), MujocoGripper(world)
    mag = (make_magnetometer or default_magnetometer)(world, "pipette", seed)
    spec = world.sticker_spec("pipette")
    axis = world.object_pose("pipette").position
    beaker_xy = axis[:2] + np.array([0.10, 0.0])
    dish_xy = axis[:2] + np.array([0.10, -0.06])
    bulb = attach_pipette(world, PipetteBulb(max_compression=spec.max_compression,
                                             full_volume=bulb_volume(spec.max_compression)),
                          Beaker(tuple(beaker_xy)))
    site = world.sticker_poses()["pipette"].position
    if recorder is not None:
        recorder.attach(world, lookat=axis + [0.05, -0.03, 0.12], distance=0.5, azimuth=120, elevation=-20)
    gripper.move(gripper.max_width)
    arm.place(Pose([axis[0], axis[1] - gripper.max_width / 2, site[2] - spec.thickness / 2], PAD_PLUS_Y))
    world.step(100)  # let the hand settle where it was set; samples from before are stale
    mag.read_available()
    result = run_pipette(arm, gripper, mag, beaker_xy, dish_xy, cfg)
    vols = [[bulb.dispensed_since(d.t_start, d.t_end) / ML for d in result.drops if d.size == k]
            for k in range(len(cfg.sizes))]
    means = [float(np.mean(v)) if v else float("nan") for v in vols]
    cvs = [float(np.std(v, ddof=1) / np.mean(v) * 100) if len(v) > 1 and np.mean(v) > 0 else float("nan")
           for v in vols]
    # distinct: each size's mean drop exceeds the one before by more than their two sds
    sds = [float(np.std(v, ddof=1)) if len(v) > 1 else 0.0 for v in vols]
    distinct = all(v for v in vols) and all(means[i + 1] - means[i] > sds[i] + sds[i + 1]
                                            for i in range(len(vols) - 1))
    return {
        "status": result.status, "reason": result.reason,
        "drop_volume_mL": vols,
        "drop_volume_mean_mL": means,
        "drop_volume_cv_pct": cvs,
        "sizes_distinct": bool(distinct),
        "full_squeeze_change_uT": float(result.full_change * 1e6),
        "drops_total": len(bulb.drops),
        "result": result,
    }


# -- the demo (``magsticker demo pipette``) ---------------------------------------------
CV_TARGET = 15.0  #: %, the drop volume's coefficient of variation per size (issue 7)


def run_trial(trial_seed: int, recorder=None, config: PipetteConfig | None = None) -> TrialResult:
    """One demo trial: :func:`simulate_pipette` with the fingertip MLX90393 (no baseline: the
    paper has none for this task)."""
    cfg = config or PipetteConfig()
    r = simulate_pipette(trial_seed % (2**31), None, cfg, recorder=recorder)
    metrics = {"full_squeeze_change_uT": r["full_squeeze_change_uT"], "drops_total": r["drops_total"],
               "sizes_distinct": r["sizes_distinct"]}
    for k, size in enumerate(cfg.sizes):
        tag = f"{size * 1e6:.0f}uT"
        metrics[f"drop_volume_{tag}_mL"] = r["drop_volume_mean_mL"][k]
        metrics[f"drop_volume_cv_{tag}_pct"] = r["drop_volume_cv_pct"][k]
    vols = [v for vs in r["drop_volume_mL"] for v in vs]
    metrics["drop_volume_mL"] = float(np.mean(vols)) if vols else float("nan")
    ok = r["status"] == "ok"
    success = ok and r["sizes_distinct"] and all(np.isfinite(c) and c <= CV_TARGET for c in r["drop_volume_cv_pct"])
    res = r["result"]
    events = [(d.t_start, f"drop {d.target * 1e6:+.0f} uT") for d in res.drops[:: max(int(cfg.drops), 1)]]
    events += [(t0, "fill") for t0, _ in res.fills[:1]]
    trace = signal_figure(res.trace, "pipette: Bx, By, Bz at the fingertip; drops of 15, 30, 50 uT from minimum "
                                     "contact", events)
    return TrialResult(r["status"], bool(success), metrics, reason=r["reason"], trace=trace)


TASK = Task("pipette", "fill a pipette and dispense five drops at each of 15, 30, 50 uT (Fig. 9)", run_trial,
            f"every size's drop volumes with a CV <= {CV_TARGET:.0f} % and the sizes distinct (each mean above "
            "the one before by more than their two sds)",
            headline=("drop_volume_15uT_mL", "drop_volume_30uT_mL", "drop_volume_50uT_mL",
                      "drop_volume_cv_30uT_pct"))
