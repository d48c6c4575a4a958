"""The pipette task (paper Section VI.D, Figure 9): fill a 10 mL pipette and dispense
five drops at each of three sizes by signal changes beyond minimum contact.

:func:`run_pipette`, on any `Arm`, `Gripper` and `Magnetometer`, closes on the pipette's
ring sticker in steps to minimum contact and holds it at a set force, lifts it, dips it
in the beaker (at the position vision gives) and fills it by a full squeeze
(``fill_force``) and back to the hold. The first full squeeze calibrates the signal: its
direction (for a ring around a tube the signal falls) and its range; then it closes in
position steps from the hold and reads the signal at each (`squeeze_curve`). Each size
aims at a number of whole drops (``drops_per_size``): the curve gives the signal change
at the finger travel that pushes out the middle of that many drops' volume (the bulb's
``volume_per_travel`` and a catalogue ``drop_volume``); without counts, the sizes' signal
changes scaled by the range (``reference_range``). Over the dish, for each drop it closes
the fingers in small increments until the signal has changed by the target from its value
at the hold, and holds. By default it refills before every drop, so each starts from an
empty tip. In sequence (``refill_each_drop`` False, the paper's way) each drop squeezes on
from the last, and a refill comes when the fill holds too little for the next or would give
more than ``max_drops_per_fill`` (five: five 1-drop commands a fill); in the simulation that
does not yet hold the CV target (docs/notes/2026-12-25-pipette.md). It never sees the
simulation; the measurements behind the settings: docs/notes/design-tasks.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..contact.rules import Channel
from ..errors import ConfigError, EstimateError, MagstickerError
from ..robots.base import Arm, Gripper
from ..sensors.base import Magnetometer
from .grip import MinimumContact, SignalTrace, close_to_minimum_contact, mean_of, move_in_segments, read_for, read_n
from .squeeze_curve import SqueezeCurve, aim_volume, measure_squeeze_curve


@dataclass(frozen=True)
class PipetteConfig:
    """Settings of the pipette task (SI units).

    Attributes:
        sizes: signal change per drop for each drop size, T, on a pipette whose full squeeze
            changes the signal by ``reference_range`` (the sizes' names, and their targets
            when ``drops_per_size`` is None).
        drops_per_size: whole drops each size aims at (one count per size, rising), its
            target found on the squeeze curve; None: the scaled ``sizes``. The paper's
            1, 2 and 3 drops by default.
        drop_volume: a drop of water from this tip, m^3 (Tate's law; the liquid and how far
            it wets the tip move it by about 10 %). first_drop: the push, in drop volumes,
            at which the first drop falls from a fresh fill. tip_residual: the share of a
            drop's volume the next one needs less than a whole drop (what stays at the tip
            after one falls, less what a held squeeze's jitter adds to each falling drop), so
            the drops after the first fall every ``(1 - tip_residual)`` drop volumes. The
            defaults are a slow push's; measured in sequence on tuning trials, 1.14 and 0.02.
        volume_per_travel: volume the bulb pushes out per metre of finger travel, m^3/m (the
            bulb's 17 mm diameter times the sleeve's 14 mm height).
        curve_step, curve_samples: finger travel per step of the squeeze curve, m, and the
            samples averaged at each. curve_reach: the curve goes this fraction of the full
            squeeze's finger travel.
        reference_range: the full squeeze's signal change the sizes are stated for, T. The
            first fill measures this pipette's change and every target scales by it over
            this (a rig whose full squeeze moves the signal 39 uT gets the same drops as
            one that moves it 75 uT); None: the sizes as given.
        min_range: a full squeeze that changes the signal less than this fails the task, T
            (no sleeve under the pad).
        drops: drops per size.
        increment: finger travel per increment while squeezing toward a target, m.
        fine_increment: the increment once the signal is within ``fine_band`` (scaled like
            the sizes) of the target, m: a 0.05 mm step moves about a quarter of a drop.
        hold_time: hold after each drop target is reached, s.
        fill_force: grasp force of the full squeeze, N (the bulb under the sleeve reaches
            its travel at 4.5 N; 6 N holds it there).
        step, speed, min_width: minimum contact (see ``grip.close_to_minimum_contact``).
        pipette_width: the sleeve's width across the grasp (vision's size), m.
        extra_close: how far inside the minimum-contact opening the hold grasp aims, m.
        hold_force: the hold's grasp force, N. Force-controlled, the hold grips the same
            way whatever the error of minimum contact; a firmer hold dispenses more per
            signal step.
        step_discard: samples dropped after each increment before the 3 that are averaged
            (those in flight were measured while the bulb was still settling).
        confirm_samples: when the 3-sample mean first reads past a drop's target, this many
            more samples are averaged and the squeeze stops only if their mean is past it
            too (else it goes on by another increment).
        base_samples: samples averaged for the signal at the hold that each drop's target
            is counted from.
        refill_each_drop: fill before every drop and squeeze each by its target from the
            hold; otherwise drops in sequence (the paper's way): the j-th since a fill
            squeezes on to the target of j times the size (j times its drops), and a refill
            comes first when that is past what the fill drew or past ``max_drops_per_fill``.
        max_drops_per_fill: in sequence, at most this many drops from one fill (a single
            command of more still gets its own fill). The j-th drop since a fill falls at a
            push of about j drop volumes, and the band of pushes that gives exactly j
            narrows as 1 / j, so a count far into one fill is decided by how well the drop's
            volume is known (the catalogue's, about 10 %), not by the squeeze.
        squeeze_speed: finger speed of each increment toward a drop's target, m/s. A drop
            that starts to fall takes with it what is pushed out until its neck pinches off,
            so a slower increment leaves less to chance (2 mm/s in the runs in sequence).
        track_fills: scale the squeeze curve's targets by the last fill's full-squeeze change
            over the first's (off by default: with the pad at the sleeve's height the full
            squeeze's change fell more over the fills than the signal at a drop's stop did,
            so the scaled targets stopped short).
        lift: height the pipette is lifted out of its rack, m. dip: how far the tip
            goes down into the beaker, m. carry_speed: m/s.
    """

    sizes: tuple[float, ...] = (15e-6, 30e-6, 50e-6)
    drops_per_size: tuple[int, ...] | None = (1, 2, 3)
    drop_volume: float = 0.05e-6
    first_drop: float = 1.0
    tip_residual: float = 0.1
    volume_per_travel: float = 0.017 * 0.014
    curve_step: float = 0.1e-3
    curve_samples: int = 20
    curve_reach: float = 0.95
    reference_range: float | None = 70e-6
    min_range: float = 10e-6
    drops: int = 5
    increment: float = 0.05e-3
    fine_increment: float = 0.02e-3
    fine_band: float = 6e-6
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
    max_drops_per_fill: int = 5
    squeeze_speed: float = 0.01
    track_fills: bool = False
    hold_force: float = 0.85
    step_discard: int = 2
    confirm_samples: int = 20
    base_samples: int = 50

    def __post_init__(self) -> None:
        if not self.sizes or any(not s > 0 for s in self.sizes) or int(self.drops) < 1:
            raise ConfigError(f"PipetteConfig: sizes must be > 0 T and drops >= 1; got {self.sizes}, {self.drops}")
        if int(self.confirm_samples) < 1 or int(self.base_samples) < 1:
            raise ConfigError("PipetteConfig.confirm_samples and base_samples must be >= 1; got "
                              f"{self.confirm_samples}, {self.base_samples}")
        if self.reference_range is not None and not self.reference_range > 0:
            raise ConfigError(f"PipetteConfig.reference_range must be > 0 T or None; got {self.reference_range}")
        if self.drops_per_size is not None and (
                len(self.drops_per_size) != len(self.sizes) or any(int(n) < 1 for n in self.drops_per_size)
                or any(b <= a for a, b in zip(self.drops_per_size, self.drops_per_size[1:]))):
            raise ConfigError(f"PipetteConfig.drops_per_size must give one rising count >= 1 per size "
                              f"({len(self.sizes)}); got {self.drops_per_size}")
        if not 0 <= self.tip_residual < 1 or not 0 < self.curve_reach <= 1 or int(self.curve_samples) < 1:
            raise ConfigError(f"PipetteConfig: tip_residual in [0, 1), curve_reach in (0, 1], curve_samples >= 1; "
                              f"got {self.tip_residual}, {self.curve_reach}, {self.curve_samples}")
        if int(self.max_drops_per_fill) < 1:
            raise ConfigError(f"PipetteConfig.max_drops_per_fill must be >= 1; got {self.max_drops_per_fill}")
        for name in ("increment", "fine_increment", "hold_time", "fill_force", "step", "speed", "min_range",
                     "drop_volume", "volume_per_travel", "curve_step", "squeeze_speed", "first_drop"):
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
    """What the task did.

    Attributes:
        status: "ok" or "failed" (then ``reason`` says why).
        contact: the minimum contact on the sleeve (None if not found).
        squeeze_sign: the direction the signal moved at the first full squeeze (+1 up).
        full_change: the signal change at the first full squeeze, T.
        scale: the factor every drop's target was scaled by (the measured full change over
            ``PipetteConfig.reference_range``; 1 without one).
        full_travel: the finger travel of the first full squeeze past the hold, m.
        curve: the squeeze curve measured at the first fill (None before it, or without
            ``drops_per_size``).
        fill_changes: each fill's full-squeeze signal change, T (signed), in order.
        drops: the drops commanded, in order.
        fills: (t_start, t_end) s of each fill.
        trace: everything the task read.
    """

    status: str = "ok"
    reason: str = ""
    contact: MinimumContact | None = None
    squeeze_sign: float = -1.0
    full_change: float = float("nan")
    scale: float = 1.0
    full_travel: float = float("nan")
    curve: SqueezeCurve | None = None
    fill_changes: list[float] = field(default_factory=list)
    drops: list[Drop] = field(default_factory=list)
    fills: list[tuple[float, float]] = field(default_factory=list)
    trace: SignalTrace = field(default_factory=SignalTrace)


def run_pipette(arm: Arm, gripper: Gripper, mag: Magnetometer, beaker_xy: np.ndarray, dish_xy: np.ndarray,
                config: PipetteConfig | None = None, channel: Channel | None = None) -> PipetteResult:
    """Grasp, lift, fill and dispense; see the module docstring.

    Args:
        arm, gripper, mag: the robot and fingertip; the open hand starts around the sleeve,
            the pad facing the ring sticker at its height.
        beaker_xy, dish_xy: (2,) centres, m, base frame (the pad goes over them: the
            pipette hangs under it).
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
    beaker, dish = np.asarray(beaker_xy, float), np.asarray(dish_xy, float)
    try:
        move_in_segments(arm, arm.pose().position + [0, 0, cfg.lift], cfg.carry_speed)
        tr.mark(arm.now(), "lifted")
        for k, size in enumerate(cfg.sizes):
            j = 0  # drops since this size's last fill
            for _ in range(int(cfg.drops)):
                if j == 0 or cfg.refill_each_drop or not _fits(res, cfg, k, j + 1):
                    if j > 0:
                        _hold(gripper, cfg, contact_w)
                    _fill(res, arm, gripper, mag, cfg, ch, contact_w, beaker)
                    p = arm.pose().position
                    move_in_segments(arm, np.r_[dish, p[2]], cfg.carry_speed)
                    tr.mark(arm.now(), f"over the dish: drops of {size * 1e6:.0f} uT")
                    base = mean_of(read_n(mag, gripper, tr, cfg.base_samples), ch)
                    j = 0
                target = base + _change(res, cfg, k, j + 1)
                res.drops.append(_drop(res, gripper, mag, cfg, ch, k, target, base))
                j += 1
                if cfg.refill_each_drop:
                    _hold(gripper, cfg, contact_w)
            _hold(gripper, cfg, contact_w)
            read_n(mag, gripper, tr, 20)
    except MagstickerError as e:
        res.status, res.reason = "failed", str(e)
    return res


def _hold(gripper: Gripper, cfg: PipetteConfig, width: float) -> float:
    """Grasp at ``cfg.hold_force`` around ``width`` m (the sleeve's opening); the opening
    reached, m. From a squeeze the fingers open back until the sleeve pushes with that force."""
    gripper.grasp(width - cfg.extra_close, cfg.speed, cfg.hold_force, epsilon_inner=0.006, epsilon_outer=0.006)
    return gripper.width()


def _fill(res: PipetteResult, arm: Arm, gripper: Gripper, mag: Magnetometer, cfg: PipetteConfig, ch: Channel,
          contact_w: float, beaker_xy: np.ndarray) -> None:
    """Dip the tip ``cfg.dip`` into the beaker at ``beaker_xy`` (2,) m, squeeze fully and
    return to the hold at ``contact_w`` m (the bulb draws up), and rise out again. The
    first fill sets the direction of the squeeze's signal change."""
    tr = res.trace
    p = arm.pose().position
    move_in_segments(arm, np.r_[beaker_xy, p[2]], cfg.carry_speed)
    move_in_segments(arm, np.r_[beaker_xy, p[2] - cfg.dip], cfg.carry_speed)
    base = mean_of(read_n(mag, gripper, tr, 20), ch)
    t0 = tr.t[-1]
    hold_w = gripper.width()
    gripper.grasp(contact_w - 0.004, cfg.speed, cfg.fill_force, epsilon_inner=0.004, epsilon_outer=0.004)
    full = mean_of(read_for(mag, gripper, tr, 1.0)[-30:], ch)  # the grasp returns before the squeeze settles
    first = not np.isfinite(res.full_change)
    res.fill_changes.append(full - base)
    if first:
        res.full_travel = hold_w - gripper.width()
        tr.mark(tr.t[-1], f"full squeeze: {res.full_travel * 1e3:.2f} mm past the hold")
        _calibrate(res, cfg, full - base)
    _hold(gripper, cfg, contact_w)
    if first and cfg.drops_per_size is not None:
        res.curve = measure_squeeze_curve(gripper, mag, tr, ch, cfg.curve_reach * res.full_travel, cfg.curve_step,
                                          cfg.speed, cfg.curve_samples, cfg.step_discard)
        tr.mark(tr.t[-1], f"squeeze curve: {res.curve.change[-1] * 1e6:+.0f} uT at "
                          f"{res.curve.travel[-1] * 1e3:.2f} mm")
        for k in range(len(cfg.sizes)):  # every size's first drop must fit one fill
            _change(res, cfg, k, 1)
        _hold(gripper, cfg, contact_w)
    read_for(mag, gripper, tr, 0.5)
    res.fills.append((t0, tr.t[-1]))
    tr.mark(tr.t[-1], "filled")
    move_in_segments(arm, np.r_[beaker_xy, p[2]], cfg.carry_speed)


def _calibrate(res: PipetteResult, cfg: PipetteConfig, change: float) -> None:
    """Take the first full squeeze's signal ``change`` T: its direction, and the targets'
    scale. MagstickerError if it is under ``cfg.min_range`` (nothing was squeezed)."""
    res.full_change = change
    res.squeeze_sign = 1.0 if change > 0 else -1.0
    if abs(change) < cfg.min_range:
        raise MagstickerError(f"the full squeeze changed the signal by only {change * 1e6:+.1f} uT (at least "
                              f"{cfg.min_range * 1e6:.0f} uT expected): is the sleeve under the pad?")
    if cfg.reference_range is not None:
        res.scale = abs(change) / cfg.reference_range
    res.trace.mark(res.trace.t[-1], f"full squeeze {change * 1e6:+.0f} uT: targets x {res.scale:.2f}")


def _travel(cfg: PipetteConfig, size: int, steps: int) -> float:
    """Finger travel past the hold, m, that pushes out the middle of ``steps`` times size
    ``size``'s drops from an empty tip."""
    n = steps * int(cfg.drops_per_size[size]) if cfg.drops_per_size is not None else steps
    return aim_volume(n, cfg.drop_volume, cfg.tip_residual, cfg.first_drop) / cfg.volume_per_travel


def _change(res: PipetteResult, cfg: PipetteConfig, size: int, steps: int) -> float:
    """The signal change from the hold, T (signed), for ``steps`` times size ``size`` after
    a fill: on the squeeze curve, or the scaled size. MagstickerError past the curve."""
    if cfg.drops_per_size is None or res.curve is None:
        return res.squeeze_sign * steps * cfg.sizes[size] * res.scale
    return res.curve.change_at(_travel(cfg, size, steps)) * _drift(res, cfg)


def _drift(res: PipetteResult, cfg: PipetteConfig) -> float:
    """The last fill's full-squeeze change over the first's (1 without ``cfg.track_fills``):
    how far the signal per travel has moved since the squeeze curve was measured."""
    if not cfg.track_fills or len(res.fill_changes) < 2:
        return 1.0
    return res.fill_changes[-1] / res.fill_changes[0]


def _fits(res: PipetteResult, cfg: PipetteConfig, size: int, steps: int) -> bool:
    """Whether ``steps`` times size ``size`` fits in what one fill drew (and, with drop
    counts, in ``cfg.max_drops_per_fill``)."""
    if cfg.drops_per_size is None or res.curve is None:
        return steps * cfg.sizes[size] * res.scale <= cfg.curve_reach * abs(res.full_change)
    return (steps * int(cfg.drops_per_size[size]) <= int(cfg.max_drops_per_fill)
            and _travel(cfg, size, steps) <= res.curve.travel[-1])


def _drop(res: PipetteResult, gripper: Gripper, mag: Magnetometer, cfg: PipetteConfig, ch: Channel, size: int,
          target: float, base: float) -> Drop:
    """Close by ``cfg.increment`` steps until the signal is past ``target`` T (confirmed on
    ``cfg.confirm_samples``), hold ``cfg.hold_time``; the drop of size index ``size``, its
    change counted from ``base`` T. MagstickerError if the fingers close first."""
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
        w -= cfg.fine_increment if sign * (target - x) < cfg.fine_band * res.scale else cfg.increment
        if w < cfg.min_width:
            raise MagstickerError(f"the signal change {abs(target - base) * 1e6:.0f} uT was not reached "
                                  "before the fingers closed")
        gripper.move(w, cfg.squeeze_speed)
        x = mean_of(read_n(mag, gripper, tr, cfg.step_discard + 3)[cfg.step_discard:], ch)
    held = read_for(mag, gripper, tr, cfg.hold_time)
    reached = mean_of(held[-10:], ch) - base
    tr.mark(tr.t[-1], f"drop: {reached * 1e6:+.0f} uT")
    return Drop(size, target - base, reached, gripper.width(), t0, tr.t[-1])
