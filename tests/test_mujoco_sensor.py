"""The fingertip MLX90393 in the MuJoCo world: truth at the chip, the stream, pairing with poses."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("franky_sim")

from magsticker.localize.scan import record_scan
from magsticker.physics.magnets import Disc
from magsticker.robots.pose import Pose
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.mujoco.arm import MujocoArm
from magsticker.sim.mujoco.hand import MujocoGripper
from magsticker.sim.mujoco.magnetometer import MujocoMagnetometer, draw_fingertip_truth
from magsticker.sim.mujoco.world import build_world
from magsticker.spec.scene import load_scene

MM, UT = 1e-3, 1e-6
PAD_DOWN = np.diag([1.0, -1.0, -1.0])
MEAN_TOL = 1.0 * UT  #: mean of 50 samples against the truth: noise 3 uT / sqrt(50) plus quantization
PEAK_TOL = 1.5 * MM  #: a scan's Bz peak against the disc's centre (sticker imperfections, chip offset)


@pytest.fixture(scope="module")
def key_world():
    w = build_world(objects=("key",), seed=1)
    arm, gripper = MujocoArm(w), MujocoGripper(w)
    mag = MujocoMagnetometer(w, load_scene("paper-disc"), trial_seed=3)
    return w, arm, gripper, mag


def test_same_scene_same_fingertip_as_the_fast_world():
    scene = load_scene("paper-disc")
    fast = FastWorld(scene)
    ambient, chip = draw_fingertip_truth(scene)
    assert np.allclose(chip.gain_matrix, fast.sensor_truth.gain_matrix)
    assert np.allclose(ambient.hand_field, fast.ambient.hand_field)
    assert chip.temperature == pytest.approx(fast.temperature0)
    # the same chip offset from the pad: pad -> site (-depth z, diag(1,-1,-1)) -> true chip
    site = Pose([0, 0, -scene.sensor.depth], np.diag([1.0, -1.0, -1.0]))
    assert np.allclose((site @ chip.in_site).position, fast.sensor_truth.chip_in_pad.position, atol=1e-12)


def test_held_still_the_stream_reads_the_truth_within_noise(key_world):
    w, arm, _, mag = key_world
    face = w.sticker_poses()["key"]
    arm.place(Pose(face.position + [0.002, -0.001, 0.008], PAD_DOWN))
    w.step(30)
    mag.clear()
    samples = [mag.read() for _ in range(50)]
    measured = np.mean([s.field for s in samples], axis=0)
    expected = mag.chip.gain_matrix @ mag.true_field()
    assert np.all(np.abs(measured - expected) < MEAN_TOL + 3 * mag.settings.lsb)
    # the truth itself: the sticker's field is the ideal disc's, give or take its imperfections
    chip = mag.true_chip_pose()
    ideal = Disc(10 * MM, 2 * MM, 4000 * UT, face.position - face.rotation[:, 2] * 1 * MM, face.rotation)
    b_ideal = chip.rotation.T @ ideal.field(chip.position)
    ambient = chip.rotation.T @ mag.ambient.field_base(chip.position[None], w.time)[0] + mag.ambient.hand_field
    b_sticker = mag.true_field() - ambient
    assert b_sticker[2] > 80 * UT  # Eq. 2 gives 122 uT at 10 mm on the axis
    assert np.dot(b_ideal, b_sticker) / np.linalg.norm(b_ideal) / np.linalg.norm(b_sticker) > 0.98
    assert 0.7 < np.linalg.norm(b_sticker) / np.linalg.norm(b_ideal) < 1.3
    # timestamps: arrival = measurement + conversion + latency (+ jitter), on the world's clock
    lag = np.array([s.t - s.device_time for s in samples])
    lead = mag.settings.conversion_time + mag.latency
    assert np.all(lag >= lead - 1e-9) and np.median(lag) < lead + 4 * mag.latency_jitter
    assert np.allclose(np.diff([s.device_time for s in samples]), 0.01)


def test_a_scan_pairs_samples_with_the_pad_poses_and_peaks_over_the_disc(key_world):
    w, arm, _, mag = key_world
    face = w.sticker_poses()["key"].position
    arm.place(Pose(face + [-0.015, 0.0, 0.010], PAD_DOWN))
    w.step(50)  # samples measured before the jump arrive up to 25 ms later
    scan = record_scan(arm, mag, face + [0.015, 0.0, 0.010], speed=0.01, latency=mag.latency)
    assert 280 <= len(scan) <= 320 and abs(len(scan) - 100 * scan.duration) <= 5  # 3 s + ramps at 100 Hz
    assert np.all(np.diff(scan.pad_position[:, 0]) >= -0.02 * MM)  # the poses follow the line (servo ripple)
    assert abs(scan.pad_position[-1, 0] - face[0] - 0.015) < 0.3 * MM
    assert np.abs(scan.pad_position[:, 1] - face[1]).max() < 0.5 * MM
    peak = scan.pad_position[np.argmax(scan.bz), 0] - face[0]
    assert abs(peak) < PEAK_TOL


def test_compressing_the_disc_raises_bz():
    w = build_world(objects=("key",), seed=1)
    arm, gripper = MujocoArm(w), MujocoGripper(w)
    mag = MujocoMagnetometer(w, load_scene("paper-disc"), trial_seed=4)
    face = w.sticker_poses()["key"].position
    gripper.move(0.03)
    arm.place(Pose([face[0], face[1], 0.0025 + 0.015], PAD_DOWN))
    gripper.move(0.0052, 0.01)  # just touching (bow 3 mm + disc 2 mm)
    mag.clear()
    touch = np.mean([mag.read().field[2] for _ in range(20)])
    assert gripper.grasp(0.005, 0.01, 20.0)
    delta, force = w.compression("key")
    assert delta > 0.5 * MM and force == pytest.approx(20.0, rel=0.15)
    mag.clear()
    pressed = np.mean([mag.read().field[2] for _ in range(20)])
    assert pressed - touch > 1 * UT  # the compressed disc reads higher (physics/mechanics.py)
    # and the compression term is in the truth: a rigid disc would read the same chip pose differently
    model = mag._stickers["key"]
    p = np.array([[0.0, 0.0, 2 * MM - delta]])
    assert abs(model.field_local(p, delta)[0, 2] - model.truth.field(p)[0, 2]) > 2 * UT


def test_squeezing_the_pipette_sleeve_lowers_the_signal_by_the_papers_couple_of_hundred_uT():
    """The paper: a ring around a symmetric object reads lower with force, about -200 uT at
    full compression. With the chip on the pad (2 mm behind it) along the sleeve's pressed
    side, the normal field falls with the joint's travel, by 100 to 350 uT at the joint's
    limit, and never reads like a chip inside the material (the frame and near-face bugs
    gave -3.4 mT at 1.6 mm)."""
    from magsticker.sim.mujoco.magnetometer import sleeve_indent

    w = build_world(objects=("pipette",), seed=1)
    mag = MujocoMagnetometer(w, load_scene("ring-pipette"))
    spec = w.sticker_spec("pipette")
    # the sleeve's pose keeps its site's x: the side its joint is pressed from (-y in the base)
    x_site = w.data.site_xmat[w._sticker_site[w.sticker_names.index("pipette")]].reshape(3, 3)[:, 0]
    assert np.allclose(w.sticker_poses()["pipette"].rotation[:, 0], x_site)
    model = mag._stickers["pipette"]
    deltas = np.linspace(0.0, spec.max_compression, 14)
    bn = []
    for d in deltas:
        p = np.array([[spec.outer_radius + 2 * MM - d, 0.0, -spec.thickness / 2]])
        b = model.field_local(p, d)[0]
        assert np.linalg.norm(b) < 400 * UT
        bn.append(b[0])
    change = np.array(bn) - bn[0]
    assert np.all(np.diff(change[deltas <= 2 * MM]) < 0)  # falls over the drops' range
    assert -350 * UT < change[-1] < -100 * UT
    # past that the wall's indentation barely grows and the bulb's flattening (which alone
    # raises the signal, test_mechanics.py) holds it level: no rebound of note
    assert change[-1] - change.min() < 10 * UT
    # the wall is the soft part: 6 N indents it by about a millimetre, 0.6 N by about half that
    assert 0.9 * MM < sleeve_indent(6.0, 8.5 * MM, 2 * MM, 14 * MM, 1.8 * MM) < 1.4 * MM
    assert 0.3 * MM < sleeve_indent(0.6, 8.5 * MM, 2 * MM, 14 * MM, 1.8 * MM) < 0.7 * MM


def test_a_deformed_stickers_unchecked_pieces_are_the_checked_magnets():
    """The pieces a squeezed sticker is built of skip the magnets' checks; each must be the
    magnet the checked constructor gives, and its negation the same with -J."""
    from magsticker.physics.magnets import Rect, Ring
    from magsticker.physics.mechanics import Piece
    from magsticker.sim.mujoco.magnetometer import _negated, _piece_magnet

    c, s = np.cos(0.3), np.sin(0.3)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    origin = np.array([0.4, -0.01, 0.02])
    pieces = [Piece("disc", (0.005, 0.001), np.array([0.001, 0.0, -0.0005]), np.eye(3), np.array([0.0, 0.0, 0.1])),
              Piece("ring", (0.002, 0.006, 0.001), np.zeros(3), rot.T, np.array([0.0, 0.0, -0.05])),
              Piece("rect", (0.004, 0.003, 0.002), np.array([0.0, 0.002, 0.0]), rot, np.array([0.0, 0.0, 0.08]))]
    points = np.array([[0.401, -0.008, 0.026], [0.395, -0.012, 0.03], [0.41, 0.0, 0.025]])
    for p in pieces:
        kw = p.kwargs()
        checked = {"disc": Disc, "ring": Ring, "rect": Rect}[p.shape](
            **{**kw, "position": rot @ kw["position"] + origin, "rotation": rot @ kw["rotation"]})
        fast = _piece_magnet(p, rot, origin)
        assert type(fast) is type(checked)
        np.testing.assert_array_equal(fast.field(points), checked.field(points))
        np.testing.assert_array_equal(_negated(fast).field(points), -checked.field(points))


def test_a_compressions_kept_field_is_the_field_rebuilt(monkeypatch):
    """The magnetometer keeps the field of the last compressions used; going back to one
    (kept, or pushed out and rebuilt) gives the same field."""
    import magsticker.sim.mujoco.magnetometer as mm

    monkeypatch.setattr(mm, "DELTA_CACHE", 2)
    w = build_world(objects=("pipette",), seed=1)
    model = MujocoMagnetometer(w, load_scene("ring-pipette"))._stickers["pipette"]
    spec = w.sticker_spec("pipette")
    p = np.array([[spec.outer_radius + 2 * MM, 0.0, -spec.thickness / 2]])
    first = model.field_local(p, 1.0 * MM)
    key = round(1.0 * MM / mm.COMPRESSION_STEP)
    assert model._deltas[key][1] > 0  # the sleeve's wall dented there
    model.field_local(p, 0.5 * MM)
    assert np.array_equal(model.field_local(p, 1.0 * MM), first)  # kept
    model.field_local(p, 0.5 * MM)
    model.field_local(p, 1.5 * MM)  # 1 mm's pushed out of a cache of two
    assert len(model._deltas) == 2 and key not in model._deltas
    assert np.array_equal(model.field_local(p, 1.0 * MM), first)  # rebuilt
