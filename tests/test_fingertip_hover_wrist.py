"""The rig's fingertip hover and a Franka's wrist: the tilt's direction swung within
`RIG_AZIMUTH_SPAN` round the direction toward the base instead of round the full circle, which, with the pad low over a
table, drives the FR3's wrist joints to their limits (the served arm then stopped up to
29 mm off its targets, and a real one would stop itself)."""

from __future__ import annotations

import numpy as np
import pytest

from magsticker.calibrate.fingertip.hover import turn_steps
from magsticker.calibrate.fingertip.plan import RIG_AZIMUTH_SPAN, RIG_YAW_SPAN, hover_envelope, hover_rotations
from magsticker.errors import ConfigError
from magsticker.robots.pose import Pose
from magsticker.spec.scene import load_scene
from magsticker.units import DEG

DEPTH = 0.002


def _tips(spec, rots):
    """Each pose's tilt (rad) and the horizontal direction its pad axis tips toward."""
    axis = np.array([R[:, 2] for R in rots])  # the pad's z: -normal when facing
    tilt = np.arccos(np.clip(axis @ -spec.normal, -1, 1))
    return tilt, axis + spec.normal


def test_the_swung_hover_tips_the_pad_on_the_bases_side_and_keeps_its_turns_small():
    spec = load_scene("paper-disc").sticker()
    toward = -spec.center
    swung = hover_rotations(spec, tilt_deg=30, yaw_span_deg=RIG_YAW_SPAN, azimuth_span_deg=RIG_AZIMUTH_SPAN,
                            toward=toward)
    full = hover_rotations(spec, tilt_deg=30, yaw_span_deg=RIG_YAW_SPAN)
    tilt, tip = _tips(spec, swung)
    assert tilt[0] == pytest.approx(15 * DEG) and np.allclose(tilt[1:], 30 * DEG)
    flat = toward - spec.normal * (spec.normal @ toward)
    side = tip @ flat / np.linalg.norm(flat)
    # the first tips straight toward it; the swing reaches half the span either way, no further
    assert side[0] == pytest.approx(np.sin(15 * DEG))
    assert np.min(side) == pytest.approx(np.sin(30 * DEG) * np.cos(RIG_AZIMUTH_SPAN / 2 * DEG))
    turns = [np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1))) for a, b in zip(swung, swung[1:])]
    assert max(turns[1:]) < 8.0 and turns[0] < 16.0
    # the full circle tips the pad straight away from the base too
    _, tip_full = _tips(spec, full)
    assert np.min(tip_full @ flat / np.linalg.norm(flat)) < -0.49


def test_a_swung_hover_needs_a_direction_across_the_normal():
    spec = load_scene("paper-disc").sticker()
    with pytest.raises(ConfigError, match="direction across the sticker's normal"):
        hover_rotations(spec, azimuth_span_deg=180.0, toward=spec.normal)
    with pytest.raises(ConfigError, match="direction across"):
        hover_rotations(spec, azimuth_span_deg=180.0)


def test_the_envelope_swings_toward_the_robots_base():
    spec = load_scene("paper-disc").sticker()
    near = np.array([0.0, 0.5, 0.02])  # the sticker off to the robot's left: the base lies along -y
    plan = hover_envelope(spec, near, DEPTH, (30.0,), yaw_span_deg=RIG_YAW_SPAN,
                          azimuth_span_deg=RIG_AZIMUTH_SPAN)[0]
    _, tip = _tips(spec, plan.rotations)
    assert tip[0] @ [0, -1, 0] == pytest.approx(np.sin(15 * DEG))


@pytest.mark.slow
def test_the_rig_hover_keeps_the_fr3_wrist_inside_its_joint_limits_where_the_full_circle_does_not():
    """Joint paths by IK along the turns (2 deg steps) from the posture ``sim serve`` starts
    in (the pad 10 mm over paper-disc's sticker, 30 mm over the base)."""
    pytest.importorskip("franky_sim")
    from franky_sim.mujoco_simulator import DEFAULT_INITIAL_JOINT_POS

    from magsticker.calibrate.fingertip.plan import _hover_point, corner_standoff
    from magsticker.robots.streamed import fingertip_tool
    from magsticker.sim.live.serve import FR3Kinematics
    from magsticker.sim.starts import start_pose

    scene = load_scene("paper-disc")
    spec = scene.sticker()
    kin, tool = FR3Kinematics(), fingertip_tool()
    q0 = kin.inverse(start_pose(scene) @ tool.inverse(), DEFAULT_INITIAL_JOINT_POS)
    lo, hi = kin.model.lowerPositionLimit, kin.model.upperPositionLimit
    point = _hover_point(spec, spec.center, corner_standoff(30 * DEG, DEPTH), DEPTH, 0.7)
    nominal = np.array([0.0, 0.0, -DEPTH])

    def smallest_margin(rots) -> float:
        q, prev, worst = q0.copy(), rots[0], np.inf
        for R in rots:
            for Q in turn_steps(prev, R, 2 * DEG):
                q = kin.inverse(Pose(point - Q @ nominal, Q) @ tool.inverse(), q, iterations=300, tol=1e-5)
                worst = min(worst, float(np.min(np.minimum(q - lo, hi - q))))
            prev = R
            if worst < 0.02:
                break
        return worst

    n = 40  # the full circle reaches a wrist limit after about 22 poses
    full = hover_rotations(spec, n_poses=n, tilt_deg=30, yaw_span_deg=RIG_YAW_SPAN)
    swung = hover_rotations(spec, n_poses=n, tilt_deg=30, yaw_span_deg=RIG_YAW_SPAN,
                            azimuth_span_deg=RIG_AZIMUTH_SPAN, toward=-spec.center)
    assert smallest_margin(full) < 0.02
    assert smallest_margin(swung) > 0.3
