"""The fingertip calibration's hover, on the arm: hold the nominal chip at each point of a
`HoverPlan` and turn the pad about it, one still scan after each turn. Lengths m, times s."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from ...errors import SensorError
from ...localize.common import move_in_steps
from ...localize.scan import Scan, scan_from_samples
from ...robots.base import Arm
from ...robots.pose import facing_rotation
from ...sensors.base import Magnetometer
from ...spec.sticker import StickerSpec
from ...units import DEG
from .plan import MOVE_OVERHEAD, SETTLE, TURN_RATE, HoverPlan


def turn_about(arm: Arm, point: np.ndarray, nominal: np.ndarray, rotation: np.ndarray, speed: float,
               max_angle: float = 25 * DEG) -> None:
    """Turn the pad to ``rotation`` keeping the nominal chip (``nominal``, pad coordinates, m)
    at ``point`` (base frame, m), in steps of at most ``max_angle`` rad (the motion limits')."""
    cur = arm.pose()
    rel = Rotation.from_matrix(cur.rotation.T @ rotation)
    n = max(1, int(np.ceil(rel.magnitude() / max_angle)))
    for k in range(1, n + 1):
        R = cur.rotation @ Rotation.from_rotvec(rel.as_rotvec() * k / n).as_matrix()
        arm.move_to(point - R @ nominal, speed=speed, rotation=R)


def still_scan(arm: Arm, mag: Magnetometer, dwell: float, settle: float = SETTLE) -> Scan:
    """The samples of ``dwell`` s with the arm at rest, from ``settle`` s after now (a
    magnetometer that fails ends the scan early)."""
    rot = arm.pose().rotation
    mag.clear()
    t0 = arm.now()
    samples = []
    while arm.now() < t0 + settle + dwell:
        try:
            samples.append(mag.read(timeout=max(t0 + settle + dwell - arm.now(), 1e-3)))
        except SensorError:
            break
    samples = [s for s in samples if s.t >= t0 + settle]
    return scan_from_samples(samples, arm, t0, arm.now(), rot)


def record(arm: Arm, mag: Magnetometer, sticker: StickerSpec, plan: HoverPlan, depth: float,
           deadline: float = np.inf, dwell: float = 0.1, speed: float = 0.01,
           progress: Callable[[int, int], None] | None = None,
           reposition_speed: float = 0.04) -> list[list[Scan]]:
    """Hover the nominal chip (``depth`` m behind the pad) at each of ``plan.points`` in turn
    and turn the pad about it through that leg's orientations, as many as end (back facing
    the sticker) by the arm time ``deadline`` s, the time shared evenly between the legs; one
    still scan of ``dwell`` s after each turn. Between points the pad keeps its orientation
    (the standoff allows the tilt at both). ``speed``, ``reposition_speed``: m/s of the turns
    and of the moves between points. Returns the still scans of each leg."""
    nominal = np.array([0.0, 0.0, -depth])
    base = facing_rotation(sticker.normal)
    move_in_steps(arm, plan.points[0] - base @ nominal, reposition_speed)
    turn_about(arm, plan.points[0], nominal, base, speed)
    start = arm.now()
    out = []
    done, total = 0, len(plan.rotations)
    for j, (point, rotations) in enumerate(zip(plan.points, plan.legs)):
        if j:
            move_in_steps(arm, point - arm.pose().rotation @ nominal, reposition_speed)
        leg_end = start + (deadline - start) * (j + 1) / len(plan.legs) if np.isfinite(deadline) else deadline
        poses = []
        last = 0.0
        for R in rotations:
            back = Rotation.from_matrix(R.T @ base).magnitude() / TURN_RATE + 2 * MOVE_OVERHEAD  # the turn back, s
            if arm.now() + last + back > leg_end:
                break
            t = arm.now()
            turn_about(arm, point, nominal, R, speed)
            poses.append(still_scan(arm, mag, dwell))
            last = arm.now() - t
            done += 1
            if progress:
                progress(done, total)
        out.append(poses)
    turn_about(arm, plan.points[-1], nominal, base, speed)
    return out
