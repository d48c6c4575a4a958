"""Pipette drops by fixed finger displacements, without the magnetic signal.

What a user without the fingertip would do: grasp the sleeve with the hand's own force
grasp (``hold_force`` around its catalogue width), lift, fill as the magnetic task does (a
``fill_force`` squeeze in the beaker and back to the hold), and make each drop by closing a
fixed displacement past the hold, one per size, calibrated once as its user would: on a
tuning rig, the middle of the displacements that let exactly one, two and three drops fall
every time (`python -m benchmarks.pipette_baseline`; docs/notes/2026-12-25-ketchup-pipette.md).
It refills before every drop, as the magnetic task does by default.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...clock import Clock
from ...errors import ConfigError, MagstickerError
from ...robots.base import Arm, Gripper
from ..grip import move_in_segments, phase_log


@dataclass(frozen=True)
class FixedDropConfig:
    """Settings (SI units).

    Attributes:
        displacements: finger travel past the hold for each drop size, m.
        drops: drops per size. hold_time: each drop is held this long, s.
        pipette_width: the sleeve's catalogue width, m; the hold grasps ``extra_close``
            inside it at ``hold_force`` N; the fill squeezes at ``fill_force`` N.
        speed: finger speed, m/s. lift, dip: m; carry_speed: m/s. settle_time: s at the
            hold after a fill.
    """

    displacements: tuple[float, ...] = (0.60e-3, 1.10e-3, 1.55e-3)
    drops: int = 5
    hold_time: float = 0.5
    pipette_width: float = 0.017
    extra_close: float = 1.0e-3
    hold_force: float = 0.85
    fill_force: float = 6.0
    speed: float = 0.01
    lift: float = 0.06
    dip: float = 0.03
    carry_speed: float = 0.05
    settle_time: float = 0.5

    def __post_init__(self) -> None:
        if not self.displacements or any(not d > 0 for d in self.displacements) or int(self.drops) < 1:
            raise ConfigError("FixedDropConfig: displacements must be > 0 m and drops >= 1; got "
                              f"{self.displacements}, {self.drops}")


@dataclass(frozen=True)
class TimedDrop:
    """One commanded drop: its size index, the opening it closed to (m), its window s."""

    size: int
    width: float
    t_start: float
    t_end: float


@dataclass
class FixedDropResult:
    """What the baseline did: status "ok" or "failed" (``reason``), the first hold's
    opening (m), the drops in order and the fills' windows (s)."""

    status: str = "ok"
    reason: str = ""
    hold_width: float = float("nan")
    drops: list[TimedDrop] = field(default_factory=list)
    fills: list[tuple[float, float]] = field(default_factory=list)


def run_fixed_drops(arm: Arm, gripper: Gripper, clock: Clock, beaker_xy: np.ndarray, dish_xy: np.ndarray,
                    config: FixedDropConfig | None = None) -> FixedDropResult:
    """Grasp, lift, and for every drop fill, go over the dish and close the size's fixed
    displacement past the hold.

    Args:
        arm, gripper: the robot, the open hand around the sleeve. clock: holds pass on it.
        beaker_xy, dish_xy: (2,) centres, m, base frame.
        config: settings.
    """
    cfg = config or FixedDropConfig()
    res = FixedDropResult()
    try:
        res.hold_width = _hold(gripper, cfg)
        move_in_segments(arm, arm.pose().position + [0, 0, cfg.lift], cfg.carry_speed)
        for k, d in enumerate(cfg.displacements):
            for _ in range(int(cfg.drops)):
                hold = _fill(res, arm, gripper, clock, cfg, np.asarray(beaker_xy, float))
                move_in_segments(arm, np.r_[dish_xy, arm.pose().position[2]], cfg.carry_speed)
                phase_log.info("drop of size %d: %.2f mm past the hold", k + 1, d * 1e3)
                t0 = clock.now()
                gripper.move(hold - d, cfg.speed)
                clock.sleep(cfg.hold_time)
                res.drops.append(TimedDrop(k, gripper.width(), t0, clock.now()))
                _hold(gripper, cfg)
    except MagstickerError as e:
        res.status, res.reason = "failed", str(e)
    return res


def _hold(gripper: Gripper, cfg: FixedDropConfig) -> float:
    """The hand's force grasp at ``hold_force`` around the sleeve; the opening reached, m."""
    gripper.grasp(cfg.pipette_width - cfg.extra_close, cfg.speed, cfg.hold_force, epsilon_inner=0.006,
                  epsilon_outer=0.006)
    return gripper.width()


def _fill(res: FixedDropResult, arm: Arm, gripper: Gripper, clock: Clock, cfg: FixedDropConfig,
          beaker_xy: np.ndarray) -> float:
    """Dip into the beaker, squeeze at ``fill_force``, back to the hold (the bulb draws up),
    rise; the hold's opening after it, m (each drop's displacement counts from it)."""
    p = arm.pose().position
    move_in_segments(arm, np.r_[beaker_xy, p[2]], cfg.carry_speed)
    move_in_segments(arm, np.r_[beaker_xy, p[2] - cfg.dip], cfg.carry_speed)
    t0 = clock.now()
    gripper.grasp(res.hold_width - 0.004, cfg.speed, cfg.fill_force, epsilon_inner=0.004, epsilon_outer=0.004)
    clock.sleep(1.0)
    hold = _hold(gripper, cfg)
    clock.sleep(cfg.settle_time)
    res.fills.append((t0, clock.now()))
    move_in_segments(arm, np.r_[beaker_xy, p[2]], cfg.carry_speed)
    return hold
