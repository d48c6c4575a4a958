"""The ketchup task (paper Section VI.A, Figure 6): squeeze a bottle 1, 2 and 3 times
over three cups, alternating minimum contact and a 20 N grasp.

The robot grasps the soft bottle at minimum contact (closing in 2 mm steps until the
fingertip signal stops rising with width: the bottle deforms instead of the sticker),
lifts it, and over each cup squeezes with the gripper's own 20 N grasp for
``hold_time`` and returns to the minimum-contact opening.

Slip (the paper's downward drift in Fig. 6): the heavy bottle slips and pivots down the
fingers, moving the sticker off the chip, so the signal at the hold falls. The task
watches it with a ``contact.rules.ChangeFrom`` rule (falls only: after a 20 N squeeze
the sticker's own hysteresis and a slight pivot of the bottle raise the baseline a
little, which is not a slip) against the baseline it took after the last (re)grasp: after
the lift, before every squeeze and after every squeeze (once the hand is back at the
hold, before the bottle is carried on). Measured in the MuJoCo world (seed 408484264 of
``demo ketchup --seed 1``): the slip starts while the fingers return from the squeeze to
the hold (the bottle tilts 2.6 degrees, the signal falls 45 uT in 0.5 s) and runs away
during the next carry (7.6 degrees, the sticker 10 mm down the pad, 400 uT under the
first value); checking only before the next squeeze, as before, found it too late.

A fall of more than ``slip_drop`` triggers a regrasp: set the bottle down (lower it by
the lift; there is table under every cup here - on hardware give a free spot), open to
the first grasp's opening, localize the sticker with ``model`` and centre the pad on it
across its face (the bottle slid in the grasp, so it stands off the hand's axis once set
down: closing on it there grasped it off its axis and it hung tilted 5 to 6.5 degrees,
after which a 20 N squeeze gave 10.6 g instead of 4.2), find minimum contact again as the
first time, close
``extra_close`` plus ``tighten`` beyond it (the paper's remedy for a heavy
bottle: "close beyond the minimum contact detection to increase grasp strength"), take a
new baseline and lift again. After ``max_regrasps`` the task fails; when minimum contact
is not found again (no bottle in the hand any more) it fails with that reason.

:func:`run_ketchup` is the task on any `Arm`, `Gripper` and `Magnetometer`; it never
sees the simulation's truth. The grams dispensed are scored from the world's flow
model by :func:`simulate_ketchup`, which builds the MuJoCo world, runs the task once
and scores it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..contact.rules import ChangeFrom, Channel
from ..errors import ConfigError, EstimateError, MagstickerError
from ..robots.base import Arm, Gripper
from ..sensors.base import Magnetometer
from .common import Task, TrialResult
from .grip import (MinimumContact, SignalTrace, close_to_minimum_contact, mean_of, move_in_segments, read_for,
    read_n, signal_figure)


@dataclass(frozen=True)
class KetchupConfig:
    """Settings of the ketchup task (SI units).

    Attributes:
        squeezes: squeezes per cup, in cup order (the paper: 1, 2, 3).
        squeeze_force: the gripper's grasp force for a squeeze, N.
        squeeze_speed: finger speed into and out of a squeeze, m/s.
        squeeze_depth: how far under the hold the squeeze's grasp aims, m (the bottle's
            walls give about 8 mm at 20 N).
        hold_time: how long each squeeze is held once the grasp has closed, s (the
            closing itself takes about 0.4 s at force: the paper's 4 g in all).
        settle_time: time at minimum contact after a squeeze before the next, s.
        step: closing step to find minimum contact, m. speed: finger speed, m/s.
        min_width: no contact above this opening means no bottle, m.
        bottle_width: the bottle's width across the grasp (vision's size), m; contact is
            believed only within ``width_margin`` of it.
        extra_close: how far past minimum contact the hold closes, m (the paper's advice
            for a heavy bottle: minimum contact alone lets it slide out).
        lift: how high the bottle is lifted, m. carry_speed: arm speed, m/s.
        slip_drop: fall of the baseline (Bz at the hold) that means slip, T.
        tighten: how much further than ``extra_close`` a regrasp closes, m (once: more
            presses the contents past the valve at the hold).
        max_regrasps: then fail.
        relocalize: on a regrasp, localize the sticker and centre the pad on it first.
        sticker_radius, sticker_thickness, sticker_remanence: the bottle's disc sticker
            as its user knows it (m, m, T).
    """

    squeezes: tuple = (1, 2, 3)
    squeeze_force: float = 20.0
    squeeze_speed: float = 0.05
    squeeze_depth: float = 0.008
    hold_time: float = 0.5
    settle_time: float = 0.5
    step: float = 2e-3
    speed: float = 0.01
    min_width: float = 0.02
    bottle_width: float = 0.062
    width_margin: float = 0.002
    extra_close: float = 3e-3
    lift: float = 0.05
    carry_speed: float = 0.03
    slip_drop: float = 8e-6
    tighten: float = 1e-3
    max_regrasps: int = 3
    relocalize: bool = True
    sticker_radius: float = 0.010
    sticker_thickness: float = 0.002
    sticker_remanence: float = 4000e-6

    def __post_init__(self):
        if not self.squeezes or any(int(n) < 1 for n in self.squeezes):
            raise ConfigError(f"KetchupConfig.squeezes must be positive counts; got {self.squeezes}")
        for name in ("squeeze_force", "hold_time", "step", "speed", "slip_drop", "tighten"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"KetchupConfig.{name} must be > 0 (SI units); got {getattr(self, name)}")


@dataclass
class Squeeze:
    """One squeeze: cup index, times it started and ended (back at minimum contact), s,
    the peak signal change during it, T, and the baseline before it, T."""

    cup: int
    t_start: float
    t_end: float
    peak_change: float
    baseline: float


@dataclass
class KetchupResult:
    """What the task did. status "ok" or "failed" (with reason)."""

    status: str = "ok"
    reason: str = ""
    contact: MinimumContact | None = None
    hold_width: float = float("nan")
    squeezes: list = field(default_factory=list)
    regrasps: list = field(default_factory=list)  #: (t s, baseline change T) that triggered each
    open_width: float = float("nan")  #: the opening the first grasp closed from, m
    trace: SignalTrace = field(default_factory=SignalTrace)


def run_ketchup(arm: Arm, gripper: Gripper, mag: Magnetometer, cups, bottle_xy,
                config: KetchupConfig | None = None, channel: Channel | None = None) -> KetchupResult:
    """Grasp the bottle at minimum contact, lift it, and squeeze over each cup.

    The arm starts with the open hand around the bottle, the chip's pad facing the
    sticker at its height.

    Args:
        arm, gripper, mag: the robot and fingertip.
        cups: (n, 2) cup centres (x, y), m, base frame; one per entry of ``config.squeezes``.
        bottle_xy: (2,) where the bottle's axis is believed to be (vision), m.
        config: task settings. channel: the signal to watch (default Bz).
    """
    cfg = config or KetchupConfig()
    ch = channel or Channel.bz()
    cups = np.asarray(cups, float).reshape(-1, 2)
    if len(cups) != len(cfg.squeezes):
        raise ConfigError(f"run_ketchup: {len(cfg.squeezes)} squeeze counts but {len(cups)} cups")
    res = KetchupResult()
    tr = res.trace
    res.open_width = gripper.width()
    try:
        _grasp(res, gripper, mag, cfg, ch)
    except EstimateError as e:
        res.status, res.reason = "failed", f"grasp: {e.reason}"
        return res
    bottle = np.asarray(bottle_xy, float).copy()
    try:
        move_in_segments(arm, arm.pose().position + [0, 0, cfg.lift], cfg.carry_speed)
        tr.mark(arm.now(), "lifted")
        baseline = mean_of(read_n(mag, gripper, tr, 20), ch)
        for cup_i, (cup, n) in enumerate(zip(cups, cfg.squeezes)):
            move_in_segments(arm, arm.pose().position + np.r_[cup - bottle, 0.0], cfg.carry_speed)
            bottle = cup.copy()
            tr.mark(arm.now(), f"over cup {cup_i + 1}")
            for _ in range(int(n)):
                baseline = _check_slip(res, arm, gripper, mag, cfg, ch, baseline)
                res.squeezes.append(_squeeze(res, gripper, mag, cfg, ch, cup_i, baseline))
                baseline = _check_slip(res, arm, gripper, mag, cfg, ch, baseline)
    except EstimateError as e:
        res.status, res.reason = "failed", f"regrasp: {e.reason}"
    except MagstickerError as e:
        res.status, res.reason = "failed", str(e)
    return res


def _grasp(res: KetchupResult, gripper, mag, cfg: KetchupConfig, ch) -> float:
    """Close to minimum contact from the current opening, then ``extra_close`` beyond it
    (plus ``tighten`` on a regrasp). Returns the baseline there, T."""
    tr = res.trace
    res.contact = close_to_minimum_contact(gripper, mag, tr, min_width=cfg.min_width, step=cfg.step,
                                           speed=cfg.speed, channel=ch,
                                           accept_below=cfg.bottle_width + cfg.width_margin)
    res.hold_width = res.contact.width - cfg.extra_close - (cfg.tighten if res.regrasps else 0.0)
    gripper.move(res.hold_width, cfg.speed)
    return mean_of(read_n(mag, gripper, tr, 20), ch)


def _check_slip(res: KetchupResult, arm, gripper, mag, cfg: KetchupConfig, ch, baseline: float) -> float:
    """Compare the signal at the hold with ``baseline``; on a slip, regrasp. Returns the
    baseline to use next, T."""
    tr = res.trace
    samples = read_n(mag, gripper, tr, 20)
    slipped = ChangeFrom(cfg.slip_drop, baseline=baseline, direction=-1, channel=ch)
    if not slipped.update(samples[-1].t, np.mean([s.field for s in samples], axis=0)):
        return baseline
    now = mean_of(samples, ch)
    if len(res.regrasps) >= cfg.max_regrasps:
        raise MagstickerError(f"the bottle keeps slipping after {len(res.regrasps)} regrasps "
                              f"(signal {(now - baseline) * 1e6:+.0f} uT from its baseline)")
    res.regrasps.append((samples[-1].t, now - baseline))
    tr.mark(samples[-1].t, f"slip ({(now - baseline) * 1e6:+.1f} uT): regrasp")
    # set the bottle down, let go, and grasp it again as the first time
    move_in_segments(arm, arm.pose().position - [0, 0, cfg.lift], cfg.carry_speed)
    gripper.move(res.open_width, cfg.speed * 2)
    tr.mark(arm.now(), "set down and opened")
    if cfg.relocalize:
        _recentre(res, arm, mag, cfg)
    _grasp(res, gripper, mag, cfg, ch)
    move_in_segments(arm, arm.pose().position + [0, 0, cfg.lift], cfg.carry_speed)
    tr.mark(arm.now(), "lifted again")
    return mean_of(read_n(mag, gripper, tr, 20), ch)


def _recentre(res: KetchupResult, arm, mag, cfg: KetchupConfig) -> None:
    """Localize the sticker (``model``) from the open hand and centre the pad on it across
    its face, at the same standoff: a bottle that slid in the grasp stands off the hand's
    axis once set down, and closing on it there grasps it off its axis (measured: it then
    hangs tilted 5 to 6.5 degrees). Raises EstimateError when the localization is not ok
    (no move is made on it)."""
    from ..localize.model import ModelLocalizer
    from ..robots.base import LinearMotion
    from ..robots.pose import Pose
    from ..spec.sticker import StickerSpec

    pose = arm.pose()
    n = pose.rotation[:, 2]  # the pad's outward normal, toward the sticker
    guess = pose.position + n * (res.open_width - res.contact.width) / 2
    spec = StickerSpec(name="ketchup", shape="disc", radius=cfg.sticker_radius, thickness=cfg.sticker_thickness,
                       remanence=cfg.sticker_remanence, center=guess, normal=-n)
    loc = ModelLocalizer().localize(arm, mag, spec)
    if not loc.ok:
        raise EstimateError(loc.status, f"the sticker after the set-down: {loc.reason}")
    d = np.asarray(loc.center, float) - guess
    arm.move(LinearMotion(Pose(pose.position + d - n * (d @ n), pose.rotation), cfg.speed))
    res.trace.mark(arm.now(), f"re-centred by {np.linalg.norm(d - n * (d @ n)) * 1e3:.1f} mm")


def _squeeze(res: KetchupResult, gripper, mag, cfg: KetchupConfig, ch, cup: int, baseline: float) -> Squeeze:
    """One squeeze: a ``squeeze_force`` grasp, held ``hold_time`` of fresh samples once the
    grasp call returns, then back to the hold and ``settle_time`` there. Samples that
    arrived while a gripper call blocked are recorded first (they are older), so the hold
    and the squeeze's window are on the current time. (Before, they were read as if fresh:
    the window ended 1.6 s before the fingers were back, a squeeze dispensed 9.2 g of which
    the window saw 4.1, and the rest flowed during the next carry.)"""
    tr = res.trace
    _record_buffered(mag, gripper, tr)
    t0 = mag.read().t
    tr.mark(t0, f"squeeze (cup {cup + 1})")
    # aim a little inside the squeezed width (about 8 mm under the hold at 20 N), so the
    # grasp call returns soon after the force is reached
    gripper.grasp(res.contact.width - cfg.extra_close - cfg.squeeze_depth, cfg.squeeze_speed, cfg.squeeze_force,
                  epsilon_inner=0.004, epsilon_outer=cfg.squeeze_depth)
    _record_buffered(mag, gripper, tr)
    held = read_for(mag, gripper, tr, cfg.hold_time)
    gripper.move(res.hold_width, cfg.squeeze_speed)
    _record_buffered(mag, gripper, tr)
    after = read_for(mag, gripper, tr, cfg.settle_time)
    peak = max(abs(ch(s.field) - baseline) for s in held)
    return Squeeze(cup, t0, after[-1].t, peak, baseline)


def _record_buffered(mag, gripper, tr: SignalTrace) -> None:
    """Put the samples that arrived while the task was not reading into the trace."""
    for s in mag.read_available():
        tr.add(s, gripper.width())


# -- one trial in the MuJoCo world, scored from the simulation's truth -------------------
PAD_PLUS_Y = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  #: hand down, pad facing +y
CUP_RADIUS = 0.035  #: m
VISION_SD = 0.002  #: m, error of the bottle position given to the task
IMPRATIO = 10.0  #: MuJoCo friction-to-normal impedance ratio for these trials (see below)


def default_magnetometer(world, sticker: str, seed: int):
    """The fingertip MLX90393 of ``world.mujoco_sensor`` (the paper's settings), noise seeded by ``seed``."""
    from ..sim.mujoco.magnetometer import MujocoMagnetometer

    return MujocoMagnetometer(world, trial_seed=seed)


def grip_friction(world) -> None:
    """Elliptic friction cones with ``impratio`` 10 in ``world`` (a ``MujocoWorld``).

    With the scene's default pyramidal cones a held bottle creeps down the fingers at
    about 3 mm/s whatever the grip force (the solver's soft friction, not Coulomb
    friction). With elliptic cones and a higher impratio a firm grip creeps about
    0.05 mm/s - the paper's slow slip - and a grip below the Coulomb limit slides.
    """
    import mujoco

    world.model.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    world.model.opt.impratio = IMPRATIO


def simulate_ketchup(seed: int, make_magnetometer=None, config: KetchupConfig | None = None,
                     recorder=None) -> dict:
    """Build the world with the ketchup bottle, run :func:`run_ketchup` once, score it.

    Args:
        seed: the trial's seed (world, vision error, sensor noise).
        make_magnetometer: ``f(world, sticker_name, seed) -> Magnetometer`` over the world
            (default: the fingertip MLX90393 of ``world.mujoco_sensor``).
        config: task settings.
        recorder: a ``common.VideoRecorder`` to attach, or None.
    Returns:
        a dict with ``status``, ``reason``, the per-trial figures in human units
        (``dispensed_g`` per squeeze, per cup, ``regrasps``, ``dropped``) and ``result``
        (the `KetchupResult`, for figures).
    """
    from ..robots.pose import Pose
    from ..sim.fluids import GRAM, KetchupBottle, attach_ketchup
    from ..sim.mujoco.arm import MujocoArm, MujocoGripper
    from ..sim.mujoco.world import build_world

    cfg = config or KetchupConfig()
    rng = np.random.default_rng([seed, 0xCA7])
    world = build_world(objects=("ketchup",), seed=seed)
    grip_friction(world)
    arm, gripper = MujocoArm(world), MujocoGripper(world)
    mag = (make_magnetometer or default_magnetometer)(world, "ketchup", seed)
    bottle = attach_ketchup(world, KetchupBottle())
    log_t, log_m = [], []
    world.add_post_step(lambda t: (log_t.append(t), log_m.append(bottle.dispensed)))
    axis = world.object_pose("ketchup").position
    face = world.sticker_poses()["ketchup"].position
    seen = axis[:2] + rng.normal(0.0, VISION_SD, 2)
    if recorder is not None:
        recorder.attach(world, lookat=axis + [0.05, -0.06, 0.08], distance=0.6, azimuth=120, elevation=-20)
    gripper.move(gripper.max_width)
    arm.place(Pose([seen[0], seen[1] - gripper.max_width / 2, face[2]], PAD_PLUS_Y))
    world.step(100)  # let the hand settle where it was set; samples from before are stale
    mag.read_available()
    cups = axis[:2] + np.array([[0.0, -0.12], [0.10, -0.12], [0.10, 0.0]])[: len(cfg.squeezes)]
    result = run_ketchup(arm, gripper, mag, cups, seen, cfg)
    t_log, m_log = np.array(log_t), np.array(log_m)

    def grams(t0, t1):
        return float(np.interp(t1, t_log, m_log) - np.interp(t0, t_log, m_log)) / GRAM

    per = [grams(s.t_start, s.t_end) for s in result.squeezes]
    pad_z = arm.pose().position[2]
    dropped = bool(world.object_pose("ketchup").position[2] < 0.5 * cfg.lift)  # back on the table or below
    spilled = grams(0.0, result.squeezes[0].t_start) if result.squeezes else bottle.dispensed / GRAM
    cup_g = [sum(g for g, s in zip(per, result.squeezes) if s.cup == i) for i in range(len(cfg.squeezes))]
    bottle_xy = world.object_pose("ketchup").position[:2]
    status, reason = result.status, result.reason
    if status == "ok" and dropped:
        status, reason = "failed", "dropped the bottle"
    mean = float(np.mean(per)) if per else float("nan")
    return {
        "status": status, "reason": reason,
        "dispensed_g": per,
        "cup_g": cup_g,
        "grams_per_squeeze_mean_g": mean,
        "grams_per_squeeze_range_pct": float((max(per) - min(per)) / mean * 100) if per else float("nan"),
        "grams_per_squeeze_cv_pct": float(np.std(per, ddof=1) / mean * 100) if len(per) > 1 else float("nan"),
        "spilled_before_first_squeeze_g": spilled,
        "outside_squeezes_g": float(bottle.dispensed / GRAM - sum(per)),  # e.g. while regrasping
        "regrasps": len(result.regrasps),
        "dropped": dropped,
        "bottle_to_pad_z_mm": float((world.object_pose("ketchup").position[2] - pad_z) * 1e3),
        "last_cup_offset_mm": float(np.linalg.norm(bottle_xy - cups[-1]) * 1e3),
        "result": result,
    }


# -- the demo (``magsticker demo ketchup``) ---------------------------------------------
SPREAD_TARGET = 0.15  #: (max - min) / mean of the grams per squeeze of a trial (issue 7)


def run_trial(trial_seed: int, recorder=None) -> TrialResult:
    """One demo trial: :func:`simulate_ketchup` with the fingertip MLX90393. The paper has no
    baseline without magnetic feedback for this task, so none is run."""
    r = simulate_ketchup(trial_seed % (2**31), None, recorder=recorder)
    per = r["dispensed_g"]
    metrics = {
        "dispensed_g": float(sum(per)),
        "grams_per_squeeze_g": r["grams_per_squeeze_mean_g"],
        "grams_per_squeeze_range_pct": r["grams_per_squeeze_range_pct"],
        "grams_per_squeeze_cv_pct": r["grams_per_squeeze_cv_pct"],
        "squeezes": len(per),
        "cup1_g": r["cup_g"][0] if r["cup_g"] else float("nan"),
        "cup2_g": r["cup_g"][1] if len(r["cup_g"]) > 1 else float("nan"),
        "cup3_g": r["cup_g"][2] if len(r["cup_g"]) > 2 else float("nan"),
        "spilled_before_first_squeeze_g": r["spilled_before_first_squeeze_g"],
        "outside_squeezes_g": r["outside_squeezes_g"],
        "regrasps": r["regrasps"],
        "dropped": r["dropped"],
    }
    res = r["result"]
    ok = r["status"] == "ok"
    success = (ok and not r["dropped"] and len(per) == sum(KetchupConfig().squeezes)
               and r["grams_per_squeeze_range_pct"] <= SPREAD_TARGET * 100)
    events = [(s.t_start, f"squeeze {i + 1}") for i, s in enumerate(res.squeezes)]
    events += [(t, "regrasp") for t, _ in res.regrasps]
    trace = signal_figure(res.trace, "ketchup: Bx, By, Bz at the fingertip; 1, 2, 3 squeezes at 20 N", events)
    return TrialResult(r["status"], bool(success), metrics, reason=r["reason"], trace=trace)


TASK = Task("ketchup", "squeeze 1, 2 and 3 times over three cups at 20 N from minimum contact (Fig. 6)",
            run_trial, f"all six squeezes, no dropped bottle, grams per squeeze within "
            f"{SPREAD_TARGET * 100:.0f} % of each other ((max - min) / mean)",
            headline=("grams_per_squeeze_g", "grams_per_squeeze_range_pct", "dispensed_g"))
