"""The fast simulated world: determinism, the truth's realism, scans pairing samples with poses."""

import numpy as np
import pytest

from magsticker.localize.scan import record_scan
from magsticker.robots.pose import Pose
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.truth import ideal_sticker
from magsticker.spec.scene import load_scene, parse_scene
from magsticker.units import MM, UT


def _scan(world, y=0.0, h=8 * MM):
    c = world.scene.sticker().center
    world.arm.move_to(c + np.array([-15 * MM, y, h]))
    return record_scan(world.arm, world.magnetometer, c + np.array([15 * MM, y, h]))


def test_same_seed_same_readings_and_other_seed_differs():
    sc = load_scene("paper-disc")
    a, b, c = (_scan(FastWorld(sc, trial_seed=s)) for s in (4, 4, 5))
    np.testing.assert_array_equal(a.field, b.field)
    np.testing.assert_array_equal(a.t, b.t)
    assert not np.array_equal(a.field, c.field)


def test_scan_samples_are_quantized_timed_and_paired():
    sc = load_scene("paper-disc")
    w = FastWorld(sc, trial_seed=1)
    s = _scan(w)
    lsb = sc.sensor.settings.lsb
    np.testing.assert_allclose(s.field / lsb, np.round(s.field / lsb), atol=1e-9)
    dt = np.diff(s.t)
    assert np.all(dt >= 0)
    assert np.median(dt) == pytest.approx(0.01, abs=0.002)  # 100 Hz
    assert len(s) == pytest.approx(s.duration * 100, abs=8)
    # pad positions follow the straight line of the scan (where the arm settles: the scene's
    # settle offset off the commanded line)
    c = sc.sticker().center
    line = np.array([c[1], c[2] + 8 * MM]) + sc.arm.settle_offset[1:]
    np.testing.assert_allclose(s.pad_position[:, 1:], np.tile(line, (len(s), 1)), atol=1e-9)
    # the field peaks over the sticker; Bz is positive with the north face toward the pad
    i = np.argmax(s.bz)
    assert abs(s.pad_position[i, 0] - c[0]) < 2 * MM
    assert s.bz[i] > 150 * UT


def test_truth_differs_from_ideal_by_a_realistic_mismatch():
    sc = load_scene("paper-disc")
    w = FastWorld(sc)
    spec = sc.sticker()
    truth = w.stickers[spec.name]
    ideal = ideal_sticker(spec)
    pts = spec.center + np.array([[x, y, 8 * MM] for x in np.linspace(-15, 15, 7) * MM for y in (0, 5 * MM)])
    bt, bi = truth.field(pts), ideal.field(pts)
    rel = np.linalg.norm(bt - bi, axis=1) / np.linalg.norm(bi, axis=1)
    assert 0.005 < np.median(rel) < 0.3  # imperfect, but still the same sticker
    # far away an imperfect sticker is still a dipole of (almost) its nominal moment
    far = spec.center + np.array([0, 0, 0.3])
    assert truth.field(far)[2] == pytest.approx(ideal.field(far)[2], rel=0.35)


def test_no_imperfection_scene_matches_ideal_model():
    sc = parse_scene({"sticker": [{"center_mm": [500, 0, 0], "imperfection": {
        "settling": 0, "remanence_spread": 0, "clumps": 0, "tilt_deg": 0}}]})
    w = FastWorld(sc)
    spec = sc.sticker()
    pts = spec.center + np.array([[1 * MM, 2 * MM, 6 * MM], [-4 * MM, 0, 12 * MM]])
    np.testing.assert_allclose(w.stickers[spec.name].field(pts), ideal_sticker(spec).field(pts), rtol=1e-12)


def test_asynchronous_move_stops_short_and_time_advances_with_reads():
    sc = load_scene("paper-disc")
    w = FastWorld(sc, trial_seed=2)
    arm, mag = w.arm, w.magnetometer
    start = arm.pose().position.copy()
    from magsticker.robots.base import LinearMotion
    arm.move(LinearMotion(Pose(start + [0, 0, -30 * MM], arm.pose().rotation), 0.01), asynchronous=True)
    n = 0
    while arm.is_moving:
        mag.read()
        n += 1
        if n == 150:
            arm.stop()
    arm.wait()
    moved = start[2] - arm.pose().position[2]
    assert 5 * MM < moved < 25 * MM
    assert w.clock.now() > 1.4


def test_arm_errors_cancel_in_the_arm_frame():
    sc = load_scene("paper-disc")
    w = FastWorld(sc)
    c_arm, n_arm = w.sticker_truth_in_arm_frame()
    true_c = w.stickers["key"].face_center
    # the true face centre maps through the arm's systematic error into its own frame
    np.testing.assert_allclose(w.arm_error.to_true(c_arm), true_c, atol=1e-12)
    assert np.linalg.norm(c_arm - true_c) < 3 * sc.arm.accuracy * np.sqrt(3) + 1e-3
    assert n_arm @ sc.sticker().normal > np.cos(np.radians(5))


def test_an_arm_that_settles_off_its_targets_reports_where_it_is():
    sc = parse_scene({"sticker": [{"center_mm": [500, 0, 20]}], "arm": {"settle_offset_mm": [0, 0.5, 0]}})
    w = FastWorld(sc, trial_seed=1)
    target = w.arm.pose().position + np.array([3, -2, -5]) * MM
    w.arm.move_to(target, speed=0.01)
    np.testing.assert_allclose(w.arm.pose().position, target + [0, 0.5 * MM, 0], atol=1e-12)
    # the truth follows what the arm reports, so the offset is physical, not a reading error
    pos, _ = w.true_pad_poses([w.clock.now()])
    np.testing.assert_allclose(pos[0], w.arm_error.to_true(w.arm.pose().position) + w._repeat_at(
        np.array([w.clock.now()]))[0], atol=1e-12)


def test_the_chip_settings_switch_while_streaming():
    """configure() as the firmware does it: the quieter filter's noise, the new rate, the
    old samples not read discarded, the clock moved only to the first new sample, and a
    switch that cannot be confirmed in time refused with nothing changed."""
    from dataclasses import replace

    from magsticker.errors import SensorError

    sc = load_scene("paper-disc")
    w = FastWorld(sc, trial_seed=3)
    mag, fast = w.magnetometer, sc.sensor.settings
    quiet = replace(fast, oversampling=1, rate_hz=50.0)
    w.arm.move_to(sc.sticker().center + np.array([0, 0, 30 * MM]))  # far: the field barely changes
    w.clock.sleep(0.5)
    mag.clear()

    def still(seconds):
        t_end = w.clock.now() + seconds
        out = []
        while w.clock.now() < t_end:
            out.append(mag.read())
        return out

    before = still(1.0)
    w.clock.sleep(0.2)  # 20 samples arrive unread
    t_switch = w.clock.now()
    mag.configure(quiet)
    assert mag.settings == quiet and mag.rate_hz == 50.0
    waited = w.clock.now() - t_switch
    # the command's trip, the measurement under way, the new conversion, the frame's trip
    lo = 2 * mag.latency + quiet.conversion_time
    assert lo < waited < lo + 1 / fast.rate_hz + 1e-3 + 4 * mag.latency_jitter
    after = still(2.0)
    assert after[0].t == pytest.approx(t_switch + waited)  # the confirming sample is kept
    assert all(s.device_time > t_switch for s in after)  # nothing measured before the switch
    assert np.median(np.diff([s.t for s in after])) == pytest.approx(0.02, abs=0.002)
    sd_fast = np.std([s.field for s in before], axis=0)
    sd_quiet = np.std([s.field for s in after], axis=0)
    # twice the averaged conversions: noise / sqrt(2) (the quantization step adds a little)
    np.testing.assert_allclose(sd_quiet / sd_fast, 2 ** -0.5, rtol=0.3)
    assert np.allclose(sd_fast, fast.noise_sd, rtol=0.3) and np.allclose(sd_quiet, quiet.noise_sd, rtol=0.3)
    assert [s.seq for s in after] == list(range(after[0].seq, after[0].seq + len(after)))
    # refused when it cannot be confirmed in time: the settings and the stream stay
    t = w.clock.now()
    with pytest.raises(SensorError, match="old ones"):
        mag.configure(fast, timeout=1e-4)
    assert mag.settings == quiet and w.clock.now() == t
    assert np.median(np.diff([s.t for s in still(0.5)])) == pytest.approx(0.02, abs=0.002)


def test_the_pad_presses_a_disc_sticker():
    """Below a disc's true face the pad compresses it (the force stand's model): the field
    is continuous at the touch and grows more slowly after it; beside the disc, or over a
    ring, nothing is compressed."""
    from dataclasses import replace

    sc = load_scene("paper-disc")
    sc = replace(sc, arm=replace(sc.arm, repeatability=0.0))  # every move ends where it was sent
    w = FastWorld(sc, trial_seed=0)
    st = w.stickers[sc.sticker().name]
    n = st.frame[:, 2]
    face = w.arm_error.to_reported(st.face_center)  # where the arm must go to meet the true face
    heights = np.linspace(0.3, -0.3, 61) * MM  # of the pad surface above the face
    w.arm.move_to(face + n * 2 * MM)
    # hold the pad at each height and read the chip's noise-free field there
    fields = []
    for h in heights:
        w.arm.move_to(face + n * h, speed=0.01)
        t = np.array([w.clock.now()])
        pos, rot = w.true_chip_poses(t)
        delta = w.compression(t)
        b = w.field_base(pos, t) + (w._pressed_field(st.spec.name, pos, delta[st.spec.name]) if delta else 0)
        fields.append(np.linalg.norm(b))
        assert bool(delta) == (h < -1e-9)
        if delta:
            np.testing.assert_allclose(delta[st.spec.name], -h, atol=1e-8)  # 10 nm: the arm's scale error
    fields = np.array(fields) / UT
    slope = -np.diff(fields) / np.diff(heights / MM)  # uT per mm of descent
    above, below = slope[:15].mean(), slope[-15:].mean()
    assert below < 0.9 * above and below > 0.3 * above  # the top moves with the pad
    # the field is continuous (no step beyond the free slope's), its slope breaks once, at the touch
    step = abs(heights[1] - heights[0]) / MM
    assert np.max(np.abs(np.diff(fields))) < 1.05 * above * step
    jumps = np.flatnonzero(np.abs(np.diff(slope)) > 0.2 * above)
    assert len(jumps) == 1 and abs(heights[jumps[0] + 1]) < 1e-9
    # beside the disc (lateral 12 mm > its 10 mm radius) the pad presses nothing
    u = st.frame[:, 0]
    w.arm.move_to(face + n * 2 * MM + u * 12 * MM)
    w.arm.move_to(face - n * 0.2 * MM + u * 12 * MM, speed=0.01)
    assert not w.compression(np.array([w.clock.now()]))
    ring = FastWorld(load_scene("ring-lock"), trial_seed=0)
    rs = next(iter(ring.stickers.values()))
    ring.arm.move_to(ring.arm_error.to_reported(rs.face_center) - rs.frame[:, 2] * 0.2 * MM, speed=0.02)
    assert not ring.compression(np.array([ring.clock.now()]))
