"""The MuJoCo world and its in-process arm and gripper, on real physics.

Run the speed benchmark alone with: PYTHONPATH=src python tests/test_mujoco_world.py
"""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("franky_sim")

from magsticker.errors import ConfigError, RobotError, UnsafeMotionError
from magsticker.robots.base import LinearMotion
from magsticker.robots.pose import Pose
from magsticker.sensors.geometry import FingertipGeometry
from magsticker.sim.mujoco.arm import MujocoArm
from magsticker.sim.mujoco.hand import MujocoGripper
from magsticker.sim.mujoco.world import build_world

MM = 1e-3
PAD_DOWN = np.diag([1.0, -1.0, -1.0])  # pad facing down: hand horizontal, pointing -y
PAD_PLUS_Y = np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])  # hand down, pad facing +y
PAD_MINUS_Y_FORWARD = np.array([[0.0, 1, 0], [0, 0, -1], [-1, 0, 0]])  # hand pointing +x, pad facing -y
OBJECT_BODIES = ("key", "lock", "glass_bottle", "squeeze_bottle", "toolbox", "ketchup", "pipette")


@pytest.fixture(scope="module")
def world_once():
    w = build_world(seed=3)
    w.step(50)
    return w


def make(objects=OBJECT_BODIES, seed=1):
    w = build_world(objects=objects, seed=seed)
    return w, MujocoArm(w), MujocoGripper(w)


def test_world_builds_steps_and_has_every_object(world_once):
    w = world_once
    assert w.time == pytest.approx(0.05)
    for name in OBJECT_BODIES + ("toolbox_drawer1", "toolbox_drawer2", "toolbox_drawer3"):
        assert np.all(np.isfinite(w.object_pose(name).position))
    assert set(w.sticker_names) == {"key", "lock", "glass_bottle", "squeeze_bottle", "drawer1", "drawer2",
                                    "drawer3", "ketchup", "pipette"}
    assert w.sticker_spec("lock").inner_radius == pytest.approx(8 * MM)
    assert w.sticker_spec("drawer1").length == pytest.approx(25 * MM)
    with pytest.raises(ConfigError):
        w.sticker_spec("nope")
    with pytest.raises(ConfigError):
        build_world(objects=("key", "sofa"))


def test_chip_sits_2mm_inside_the_pad_with_the_geometry_axes(world_once):
    pad, chip = world_once.pad_pose(), world_once.chip_pose()
    expected = pad @ FingertipGeometry(depth=2 * MM).chip_in_pad()
    assert np.allclose(chip.position, expected.position, atol=1e-9)
    assert np.allclose(chip.rotation, expected.rotation, atol=1e-9)


def test_objects_rest_on_the_table_and_the_key_overhangs_its_edge(world_once):
    w = world_once
    for name in ("key", "glass_bottle", "squeeze_bottle", "toolbox", "ketchup"):
        assert abs(w.object_pose(name).position[2]) < 0.5 * MM, name
    key_face = w.sticker_poses()["key"]
    assert key_face.rotation[:, 2] @ [0, 0, 1] > 0.999
    from magsticker.sim.mujoco.mjcf.objects import TABLE_EDGE_Y
    assert key_face.position[1] - 10 * MM > TABLE_EDGE_Y  # the whole disc is past the edge


def test_stickers_follow_their_bodies():
    w = build_world(objects=("key", "toolbox"), seed=2)
    before = w.sticker_poses()
    # the rect stickers sit on the box above each drawer: moving the box moves them ...
    toolbox_free = w.model.jnt_qposadr[w._id(__import__("mujoco").mjtObj.mjOBJ_JOINT, "toolbox_free")]
    w.data.qpos[toolbox_free] += 0.05
    w.wake()
    after = w.sticker_poses()
    for k in ("drawer1", "drawer2", "drawer3"):
        assert np.allclose(after[k].position - before[k].position, [0.05, 0, 0], atol=1e-9)
    # ... sliding a drawer moves the drawer, not the sticker above it
    d0 = w.object_pose("toolbox_drawer2").position
    w.set_joint_value("toolbox_drawer2_slide", 0.0)
    assert w.object_pose("toolbox_drawer2").position[0] > d0[0] + 0.02
    assert np.allclose(w.sticker_poses()["drawer2"].position, after["drawer2"].position)
    # the key's disc follows the key when it is turned over by a quarter turn
    key_free = w.model.jnt_qposadr[w._id(__import__("mujoco").mjtObj.mjOBJ_JOINT, "key_free")]
    w.data.qpos[key_free + 3: key_free + 7] = [np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0]
    w.wake()
    assert np.allclose(w.sticker_poses()["key"].rotation[:, 2], [0, -1, 0], atol=1e-9)


def test_a_toolbox_slides_at_its_own_friction_and_the_contacts_stay_stiff():
    # the contact override once made every friction 1.0: a 0.7 kg box on a 0.35 table then
    # resisted 7.4 N, three times its Coulomb force
    import mujoco

    from magsticker.sim.mujoco.mjcf.objects import TABLE_FRICTION
    from magsticker.sim.mujoco.mjcf.scene import STIFF_SOLREF

    w = build_world(objects=("toolbox_light",), seed=0)
    m, d = w.model, w.data
    box = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "toolbox")
    coulomb = TABLE_FRICTION * m.body_subtreemass[box] * 9.81
    w.step(300)
    w.wake()
    assert d.ncon > 0
    assert {round(float(d.contact[i].friction[0]), 3) for i in range(d.ncon)} == {TABLE_FRICTION}
    assert np.allclose(d.contact[0].solref, [float(x) for x in STIFF_SOLREF.split()])
    start, force = d.xpos[box].copy(), 0.0
    while np.linalg.norm((d.xpos[box] - start)[:2]) < 1e-3 and force < 3 * coulomb:
        force += 2.0 * m.opt.timestep  # 2 N/s along +x, at the box's centre of mass
        d.xfrc_applied[box, :3] = [force, 0.0, 0.0]
        mujoco.mj_step(m, d)
    assert 0.8 * coulomb < force < 1.3 * coulomb, (force, coulomb)


def test_same_seed_same_world_other_seed_other_drawers():
    a, b, c = (build_world(objects=("toolbox",), seed=s) for s in (5, 5, 6))
    ja = [a.joint_value(f"toolbox_drawer{i}_slide") for i in (1, 2, 3)]
    assert ja == [b.joint_value(f"toolbox_drawer{i}_slide") for i in (1, 2, 3)]
    assert ja != [c.joint_value(f"toolbox_drawer{i}_slide") for i in (1, 2, 3)]


def test_each_pipette_draws_its_own_stiffness_and_leaves_the_other_draws_alone():
    import mujoco

    from magsticker.sim.mujoco.mjcf.objects import PIPETTE_STIFFNESS, PIPETTE_STIFFNESS_SPREAD

    ks = []
    for seed in range(8):
        w = build_world(objects=("toolbox", "pipette"), seed=seed)
        k = w.sticker_spec("pipette").stiffness
        j = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_JOINT, "sticker_pipette_compression")
        assert w.model.jnt_stiffness[j] == pytest.approx(k, rel=1e-5)  # the joint is the spec the sensor model reads
        ks.append(k / PIPETTE_STIFFNESS)
        alone = build_world(objects=("toolbox",), seed=seed)
        assert [w.joint_value(f"toolbox_drawer{i}_slide") for i in (1, 2, 3)] == \
            [alone.joint_value(f"toolbox_drawer{i}_slide") for i in (1, 2, 3)]
    lo, hi = PIPETTE_STIFFNESS_SPREAD
    assert lo <= min(ks) and max(ks) <= hi and max(ks) - min(ks) > 0.15
    assert build_world(objects=("pipette",), seed=3).sticker_spec("pipette").stiffness == \
        build_world(objects=("pipette",), seed=3).sticker_spec("pipette").stiffness


def test_30mm_line_reaches_its_target_straight_and_within_speed():
    w, arm, _ = make(objects=("key",))
    start = Pose([0.45, 0.0, 0.15], PAD_DOWN)
    arm.place(start)
    w.step(20)
    t0 = w.time
    target = start.translated([0.03, 0.0, 0.0])
    arm.move(LinearMotion(target, 0.01))
    end = arm.pose()
    assert np.linalg.norm(end.position - target.position) < 0.5 * MM
    assert end.angle_to(target) < np.radians(0.1)
    trace = arm.pose_trace(t0, w.time)
    assert np.allclose(np.diff(trace.t), w.timestep)  # a pose every physics step
    off_line = np.linalg.norm((trace.position - start.position)[:, 1:], axis=1)
    assert off_line.max() < 0.5 * MM
    speed = np.linalg.norm(np.diff(trace.position, axis=0), axis=1) / np.diff(trace.t)
    assert speed.max() < 0.0105
    assert w.time - t0 == pytest.approx(3.0, abs=0.2)


def test_asynchronous_move_advances_time_only_when_waited_on():
    w, arm, _ = make(objects=("key",))
    arm.place(Pose([0.45, 0.0, 0.15], PAD_DOWN))
    t0 = w.time
    arm.move(LinearMotion(arm.pose().translated([0, 0, 0.01]), 0.01), asynchronous=True)
    assert arm.is_moving and w.time == t0
    w.step(200)
    assert arm.is_moving and w.time == pytest.approx(t0 + 0.2)
    arm.stop()
    assert arm.wait(timeout=1.0)
    assert not arm.is_moving
    risen = arm.pose().position[2] - 0.15
    assert 1 * MM < risen < 4 * MM  # stopped early, not at the 10 mm target


def test_unsafe_or_unreachable_lines_are_refused_before_moving():
    from magsticker.robots.safety import MotionLimits

    w, arm, _ = make(objects=("key",))
    arm.place(Pose([0.45, 0.0, 0.15], PAD_DOWN))
    before = arm.joint_positions()
    far = LinearMotion(Pose([1.5, 0.0, 0.15], PAD_DOWN), 0.05)
    with pytest.raises(UnsafeMotionError):  # the default limits: outside the workspace
        arm.move(far)
    arm.limits = MotionLimits(workspace_min=[-2, -2, -2], workspace_max=[2, 2, 2], max_step=2.0)
    with pytest.raises(RobotError):  # allowed by these limits, but out of the arm's reach
        arm.move(far)
    assert np.allclose(arm.joint_positions(), before)
    assert not arm.is_moving


def test_squeezing_the_key_disc_compresses_it_more_the_deeper_it_is_commanded():
    w, arm, gripper = make(objects=("key",))
    face = w.sticker_poses()["key"].position
    gripper.move(0.03)
    # hand centred on the key's thickness (bow 2.3 mm + sticker 2 mm): pad 15 mm above the middle
    arm.place(Pose([face[0], face[1], 0.00215 + 0.015], PAD_DOWN))
    w.step(50)
    seen, every10 = [], []
    w.add_sensor_callback(lambda t, chip, stickers, comp: seen.append((t, comp["key"])))
    w.add_sensor_callback(lambda t, *_: every10.append(t), every=10)
    results = []
    for width in (0.006, 0.0038, 0.0033, 0.0028):
        gripper.move(width, 0.01)
        results.append(w.compression("key"))
    delta = np.array([r[0] for r in results])
    force = np.array([r[1] for r in results])
    assert delta[0] < 0.02 * MM and force[0] == 0.0  # not touching yet
    assert np.all(np.diff(delta) > 0.05 * MM) and np.all(np.diff(force) > 0.5)
    k = w.sticker_spec("key").stiffness
    assert force[-1] == pytest.approx(k * delta[-1], rel=0.05)  # the pad's force is the sticker's spring
    assert len(seen) > 100 and np.allclose(np.diff([s[0] for s in seen]), w.timestep)
    assert np.allclose(np.diff(every10), 10 * w.timestep) and abs(len(every10) - len(seen) / 10) <= 1


def test_gripper_grasps_the_glass_bottle_and_lifts_it():
    w, arm, gripper = make(objects=("glass_bottle",))
    face = w.sticker_poses()["glass_bottle"].position
    axis = w.object_pose("glass_bottle").position
    gripper.move(0.08)
    arm.place(Pose([axis[0], axis[1] - 0.04, face[2]], PAD_PLUS_Y))
    assert gripper.grasp(0.062, 0.02, 20.0)
    delta, force = w.compression("glass_bottle")
    assert delta > 0.5 * MM and force == pytest.approx(20.0, rel=0.1)
    z0 = w.object_pose("glass_bottle").position[2]
    arm.move(LinearMotion(arm.pose().translated([0, 0, 0.04]), 0.02))
    assert w.object_pose("glass_bottle").position[2] - z0 > 0.035
    assert gripper.is_grasped()


def test_pushing_a_drawer_closes_it_then_moves_the_toolbox():
    w, arm, gripper = make(objects=("toolbox",))
    gripper.move(0.0, 0.05)
    opened = w.joint_value("toolbox_drawer2_slide")
    front = w.object_pose("toolbox_drawer2").position[0] - 0.086  # front face of the drawer
    arm.place(Pose([front - 0.0095 - 0.005, -0.26, 0.095], PAD_MINUS_Y_FORWARD))  # fingertips 5 mm short
    box0 = w.object_pose("toolbox").position.copy()
    log = []
    w.add_post_step(lambda t: log.append((w.joint_value("toolbox_drawer2_slide"),
                                          w.object_pose("toolbox").position[0] - box0[0])))
    for _ in range(5):  # 100 mm in 20 mm moves
        arm.move(LinearMotion(arm.pose().translated([0.02, 0, 0]), 0.01))
    drawer, box_dx = np.array(log).T
    assert opened > 0.03
    closed = np.nonzero(drawer < 0.5 * MM)[0]
    assert len(closed) and abs(box_dx[closed[0]]) < 0.5 * MM  # the drawer closed before the box moved
    assert box_dx[-1] > 0.01  # then the box slid


def line_scan_speed() -> dict:
    """Wall time of a 30 mm scan at 10 mm/s, 10 mm above the key's disc, in the full world
    with a sensor callback attached."""
    w, arm, _ = make()
    face = w.sticker_poses()["key"].position
    arm.place(Pose(face + [-0.015, 0, 0.010], PAD_DOWN))
    calls = []
    w.add_sensor_callback(lambda t, chip, stickers, comp: calls.append(t))
    t_sim, t_wall = w.time, time.perf_counter()
    arm.move(LinearMotion(arm.pose().translated([0.03, 0, 0]), 0.01))
    wall = time.perf_counter() - t_wall
    sim = w.time - t_sim
    return {"sim_s": sim, "wall_s": wall, "real_time_factor": sim / wall, "steps": len(calls)}


def test_a_30mm_scan_takes_its_simulated_time():
    # Speed is a benchmark (docs/notes/2026-12-14-mujoco-speed.md), not a test: only the simulated
    # duration of the scan is checked here.
    r = line_scan_speed()
    print(f"\n30 mm at 10 mm/s: {r['sim_s']:.3f} s simulated in {r['wall_s']:.3f} s wall, "
          f"{r['real_time_factor']:.1f}x real time ({r['steps']} steps)")
    assert 3.0 <= r["sim_s"] < 3.5  # 3 s at speed plus the ramps
    assert r["steps"] == round(r["sim_s"] / 0.001)


if __name__ == "__main__":
    for _ in range(3):
        print(line_scan_speed())


def test_the_arm_reports_its_controllers_belief_and_the_hand_its_width_reading():
    """With a rig's arm errors the reported pose is not the truth: a move ends where the arm
    believes it commanded, the true pad off by the rig's systematic and repeatability error
    (sub-millimetre to a millimetre); the pose trace is in the same belief; the hand's width
    reading is off by its offset."""
    import dataclasses

    from magsticker.sim.mujoco.belief import ArmBelief, rig_arm_error
    from magsticker.spec.scene import load_scene

    w = build_world(objects=(), seed=1)
    error = rig_arm_error(dataclasses.replace(load_scene("paper-disc"), seed=1000))
    arm = MujocoArm(w, belief=ArmBelief(error, np.random.default_rng(1)))
    gripper = MujocoGripper(w, width_offset=0.5 * MM)
    start = arm.pose()
    target = Pose(start.position + [0.02, 0.0, -0.02], start.rotation)
    arm.move(LinearMotion(target, 0.05))
    w.step(200)
    here, true = arm.pose(), w.pad_pose()
    assert np.linalg.norm(here.position - target.position) < 0.05 * MM  # it believes it arrived
    off = np.linalg.norm(true.position - target.position)
    assert 0.01 * MM < off < 2 * MM  # the truth is off by the rig's errors
    tr = arm.pose_trace(w.time - 0.01, w.time)
    assert np.allclose(tr.position[-1], here.position, atol=1e-6)
    gripper.move(0.04)
    assert gripper.width() == pytest.approx(0.04, abs=0.2 * MM)
    assert w.hand_width() == pytest.approx(0.04 - 0.5 * MM, abs=0.2 * MM)
