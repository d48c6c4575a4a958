"""The pipette task: the bulb and drop model alone, and one run in the MuJoCo world."""

from __future__ import annotations

import pytest

from magsticker.errors import ConfigError
from magsticker.sim.fluids import ML, PipetteBulb

DROP_ML = 0.05  #: mL, the paper's smallest drop
DROP_TOL = 0.005  #: mL


def fill(b: PipetteBulb, full: float, hold: float, t: float = 0.0) -> float:
    b.in_liquid = True
    for c in (hold, full, hold):
        b.step(c, t)
        t += 0.1
    b.in_liquid = False
    return t


def test_tate_drop_is_about_005_mL_and_filling_draws_what_the_bulb_reexpands():
    b = PipetteBulb()
    assert b.drop_volume / ML == pytest.approx(DROP_ML, abs=DROP_TOL)
    fill(b, b.max_compression, 0.1 * b.max_compression)
    assert b.liquid == pytest.approx(b.displaced(b.max_compression) - b.displaced(0.1 * b.max_compression))


def push(b: PipetteBulb, c0: float, c1: float, t: float, n: int = 200) -> None:
    """Squeeze from c0 to c1 (m) in n small steps, as the 1 ms physics steps do."""
    for k in range(1, n + 1):
        b.step(c0 + (c1 - c0) * k / n, t + k * 1e-3)


def test_drops_fall_at_the_tate_volume_and_a_held_back_drop_makes_the_next_step_larger():
    b = PipetteBulb()
    t = fill(b, b.max_compression, 0.0)
    per_m = b.full_volume / b.max_compression
    # push 0.9 of a drop volume: it stays at the tip (surface tension holds it)
    c = 0.9 * b.drop_volume / per_m
    push(b, 0.0, c, t)
    assert b.drops == [] and b.pendant == pytest.approx(0.9 * b.drop_volume)
    # a second step of the same size dispenses the held-back drop as well
    push(b, c, 2 * c, t + 1)
    push(b, 2 * c, 3 * c, t + 2)
    first, second = b.dispensed_since(t, t + 1), b.dispensed_since(t + 1, t + 2)
    assert first == 0.0 and len(b.drops) >= 2
    assert second == pytest.approx(b.drops[0][1])
    # what is pushed out while the neck pinches off (the push's rate times its time) joins the drop
    rate = c * per_m / 0.2  # m^3/s: each push takes 200 steps of 1 ms
    neck = b.physics.neck_time()
    assert b.drops[0][1] == pytest.approx((1 - b.residual) * b.drop_volume + rate * neck, rel=0.03)
    with pytest.raises(ConfigError, match="residual"):
        PipetteBulb(residual=1.0)


def test_drop_volume_follows_tate_harkins_brown_and_varies_with_the_liquid_the_tip_and_the_rate():
    import numpy as np

    from magsticker.sim.drops import DropPhysics, draw_drop_physics, harkins_brown

    # Harkins and Brown's fraction: 0.73 at r / V^(1/3) = 0.3, about 0.61 near 1
    assert harkins_brown(0.3) == pytest.approx(0.734, abs=0.005)
    assert harkins_brown(1.0) == pytest.approx(0.610, abs=0.005)
    base = DropPhysics()
    assert base.static_volume() == pytest.approx(PipetteBulb().drop_volume)
    assert DropPhysics(surface_tension=0.066).static_volume() < base.static_volume()
    assert DropPhysics(wetted_radius=1.6e-3).static_volume() < base.static_volume()
    vols = [draw_drop_physics(np.random.default_rng(k)).static_volume() / ML for k in range(50)]
    assert 0.043 < min(vols) < max(vols) < 0.056 and np.std(vols) > 0.001
    # a varying bulb: each drop differs, by about its 2 % spread, and a faster push makes larger drops
    def drops_at(n_steps: int) -> list[float]:
        b = PipetteBulb(physics=draw_drop_physics(np.random.default_rng(3)), rng=np.random.default_rng(4))
        t = fill(b, b.max_compression, 0.0)
        push(b, 0.0, b.max_compression, t, n=n_steps)
        for k in range(200):  # let the last neck pinch off
            b.step(b.max_compression, t + n_steps * 1e-3 + k * 1e-3)
        return [v for _, v in b.drops][1:-1]
    slow, fast = drops_at(20000), drops_at(500)
    assert 0.005 < np.std(slow) / np.mean(slow) < 0.05
    assert np.mean(fast) > 1.05 * np.mean(slow)


def test_pipette_run_in_the_world_draws_up_and_dispenses_without_slipping():
    """One drop at each of 15 and 30 uT (the demo runs five at 15, 30, 50): the force-held
    grasp keeps the pad on the sleeve through the lift, the fill draws liquid up, and the
    larger signal change gives no smaller drop. (With a fixed-width hold 1 mm past a
    too-wide minimum contact the pipette slid 17 mm down the fingers and nothing was drawn.)"""
    pytest.importorskip("mujoco")
    pytest.importorskip("franky_sim")
    from magsticker.repro import demos
    from magsticker.repro.demos import pipette
    from magsticker.tasks.pipette import PipetteConfig

    assert demos.load("pipette") is pipette.TASK
    r = pipette.run_trial(demos.trial_seed(1, 0), config=PipetteConfig(sizes=(15e-6, 30e-6), drops_per_size=(1, 3),
                                                                            drops=1))
    assert r.status == "ok", r.reason
    m = r.metrics
    assert m["full_squeeze_change_uT"] < -FULL_SQUEEZE_MIN_UT  # it falls, as the paper's ring did
    v = [m["drop_volume_15uT_mL"], m["drop_volume_30uT_mL"]]
    assert v[0] >= (1 - 0.1) * DROP_ML - DROP_TOL  # at least one drop fell at the smallest change
    assert v[1] >= v[0]
    assert set(r.trace.signals) == {"Bx", "By", "Bz"}


FULL_SQUEEZE_MIN_UT = 30.0  #: uT: the full squeeze moves the signal (one rigid sleeve gave 0.2 uT)


class _Fingers:
    """A gripper for `_drop` alone: it goes where it is told."""

    def __init__(self, width: float):
        self.w = width
        self.moves = 0

    def width(self) -> float:
        return self.w

    def move(self, width: float, speed: float) -> None:
        self.w = width
        self.moves += 1


class _SqueezedSleeve:
    """Bz falls ``per_m`` T per metre of closing; the first ``flight`` samples after each
    move read ``overshoot`` T lower (the fingers still pressing in) before it settles."""

    def __init__(self, fingers: _Fingers, per_m: float, flight: int, overshoot: float):
        self.f, self.w0, self.per_m, self.flight, self.overshoot = fingers, fingers.w, per_m, flight, overshoot
        self.t, self.since, self.moves = 0.0, 0, 0

    def read_available(self):
        return []

    def read(self, timeout: float = 1.0):
        import numpy as np

        from magsticker.sensors.base import Sample

        if self.f.moves != self.moves:
            self.moves, self.since = self.f.moves, 0
        self.since += 1
        self.t += 0.014
        bz = -self.per_m * (self.w0 - self.f.w) - (self.overshoot if self.since <= self.flight else 0.0)
        return Sample(self.t, np.array([0.0, 0.0, bz]), 25.0, False)


def test_a_drop_target_crossed_only_in_flight_is_not_taken_as_reached():
    """One increment moves Bz by 4.5 uT; in flight it reads 3 uT lower for 5 samples. Three
    increments settle at -13.5 uT, short of a -15 uT target, though their in-flight 3-sample
    mean reads -16.5 uT: the squeeze must go on to the fourth increment (-18 uT settled).
    (Stopping at three is what held back a 15 uT drop in the demo's trial 0.)"""
    from magsticker.contact.rules import Channel
    from magsticker.tasks.pipette import PipetteConfig, PipetteResult, _drop

    cfg = PipetteConfig(hold_time=0.1, fine_band=0.0)  # coarse increments only
    fingers = _Fingers(0.0145)
    mag = _SqueezedSleeve(fingers, per_m=4.5e-6 / cfg.increment, flight=5, overshoot=3e-6)
    res = PipetteResult()
    res.trace.add(mag.read(), fingers.width())
    d = _drop(res, fingers, mag, cfg, Channel.bz(), 0, -15e-6, 0.0)
    assert fingers.moves == 4
    assert d.reached == pytest.approx(-18e-6)
    with pytest.raises(ConfigError, match="confirm_samples"):
        PipetteConfig(confirm_samples=0)


def test_drop_targets_scale_with_the_full_squeeze_and_a_squeeze_that_moves_nothing_fails():
    """A full squeeze of -39 uT on a pipette the sizes are stated for at 70 uT scales every
    target by 39 / 70 (a 22 uT drop is sought at 12.3 uT); one of 2 uT fails the task."""
    from magsticker.errors import MagstickerError
    from magsticker.tasks.pipette import PipetteConfig, PipetteResult, _calibrate

    cfg = PipetteConfig()
    res = PipetteResult()
    res.trace.events.append((0.0, "start"))
    res.trace.t.append(0.0)
    _calibrate(res, cfg, -39e-6)
    assert res.squeeze_sign == -1.0 and res.scale == pytest.approx(39 / 70)
    assert res.scale * 22e-6 == pytest.approx(12.26e-6, rel=1e-3)
    assert PipetteConfig(reference_range=None).reference_range is None
    with pytest.raises(MagstickerError, match="only"):
        _calibrate(PipetteResult(), cfg, 2e-6)
    with pytest.raises(ConfigError, match="reference_range"):
        PipetteConfig(reference_range=0.0)


def test_the_last_increments_before_a_target_are_fine():
    """4.5 uT per 0.05 mm increment: coarse steps reach -13.5 uT, within the 6 uT band of a
    -15 uT target, then 0.02 mm steps (1.8 uT) stop at -15.3 uT; coarse alone overshoots to -18."""
    from magsticker.contact.rules import Channel
    from magsticker.tasks.pipette import PipetteConfig, PipetteResult, _drop

    for band, reached in ((6e-6, -15.3e-6), (0.0, -18e-6)):
        cfg = PipetteConfig(hold_time=0.1, fine_band=band)
        fingers = _Fingers(0.0145)
        mag = _SqueezedSleeve(fingers, per_m=4.5e-6 / cfg.increment, flight=0, overshoot=0.0)
        res = PipetteResult()
        res.trace.add(mag.read(), fingers.width())
        assert _drop(res, fingers, mag, cfg, Channel.bz(), 0, -15e-6, 0.0).reached == pytest.approx(reached)


def test_a_jittering_squeeze_pumps_nothing_out_the_tip_is_reversible():
    """The sleeve's joint jitters in the physics (some 0.03 mm at a held squeeze). Opening in
    air draws the pendant back into the tip, then air, which the next squeeze pushes out
    first: a pendant short of a drop stays short however often the squeeze wobbles. (Before,
    each wobble pushed out fresh liquid: at a held 0.6 mm squeeze about two drops too many.)"""
    b = PipetteBulb()
    t = fill(b, b.max_compression, 0.0)
    per_m = b.full_volume / b.max_compression
    c = 0.8 * b.drop_volume / per_m
    push(b, 0.0, c, t)
    assert b.drops == [] and b.pendant == pytest.approx(0.8 * b.drop_volume)
    liquid = b.liquid
    for k in range(400):  # a tenth of a drop either way at the held squeeze
        b.step(c + (0.1 if k % 2 else -0.1) * b.drop_volume / per_m, t + 1 + k * 1e-3)
    b.step(c, t + 2)
    assert b.drops == []
    assert b.pendant == pytest.approx(0.8 * b.drop_volume) and b.liquid == pytest.approx(liquid)
    # opening further than the pendant draws air into the tip; squeezing back pushes it out first
    push(b, c, 0.0, t + 3)
    assert b.pendant == 0.0 and b.air == pytest.approx(c * per_m - 0.8 * b.drop_volume)
    push(b, 0.0, c, t + 4)
    assert b.drops == [] and b.air == pytest.approx(0.0) and b.pendant == pytest.approx(0.8 * b.drop_volume)


def test_aim_volume_is_the_middle_of_the_pushes_that_let_n_drops_fall():
    """From an empty tip, n drops fall for pushes between V (1 + 0.9 (n - 1)) and V (1 + 0.9 n)
    (a tenth stays at the tip): the bulb model agrees at the aim and 0.4 of a drop either side
    of it, for 1, 3 and 6 drops."""
    from magsticker.tasks.squeeze_curve import aim_volume

    b0 = PipetteBulb()
    v = b0.drop_volume
    assert aim_volume(1, v, 0.1) == pytest.approx(1.45 * v) and aim_volume(3, v, 0.1) == pytest.approx(3.25 * v)
    per_m = b0.full_volume / b0.max_compression
    for n in (1, 3, 6):
        for off in (-0.4, 0.0, 0.4):
            b = PipetteBulb()
            t = fill(b, b.max_compression, 0.0)
            push(b, 0.0, (aim_volume(n, v, b.residual) + off * v) / per_m, t, n=20000)  # slow: no inflow
            for k in range(100):
                b.step(b._last / per_m, t + 21 + k * 1e-3)
            assert len(b.drops) == n, (n, off)
    with pytest.raises(ConfigError, match="aim_volume"):
        aim_volume(0, v, 0.1)
    # a first drop that needs 1.14 drops' push and 0.98 for each next: 3 drops aim at 3.59
    assert aim_volume(3, v, 0.02, first=1.14) == pytest.approx(3.59 * v)
    with pytest.raises(ConfigError, match="aim_volume"):
        aim_volume(1, v, 0.1, first=0.0)


def test_squeeze_curve_is_measured_step_by_step_and_read_back_monotone():
    """4.5 uT per 0.05 mm closing, 3 uT lower in flight after each move, measured in 0.1 mm
    steps to 0.5 mm: the curve reads -9 uT at 0.1 mm and -20.25 at 0.225 (between points);
    past its end it refuses, saying so."""
    import numpy as np

    from magsticker.contact.rules import Channel
    from magsticker.errors import MagstickerError
    from magsticker.tasks.grip import SignalTrace
    from magsticker.tasks.squeeze_curve import SqueezeCurve, measure_squeeze_curve

    fingers = _Fingers(0.0145)
    mag = _SqueezedSleeve(fingers, per_m=4.5e-6 / 0.05e-3, flight=2, overshoot=3e-6)
    mag.read(), mag.read()  # the sleeve settled before the curve
    curve = measure_squeeze_curve(fingers, mag, SignalTrace(), Channel.bz(), 0.5e-3, 0.1e-3, 0.01)
    assert len(curve.travel) == 6 and curve.travel[-1] == pytest.approx(0.5e-3) and curve.sign == -1.0
    assert curve.change_at(0.1e-3) == pytest.approx(-9e-6) and curve.change_at(0.225e-3) == pytest.approx(-20.25e-6)
    with pytest.raises(MagstickerError, match="past the measured squeeze"):
        curve.change_at(0.6e-3)
    # one noisy point does not fold the curve back: the read-back never turns
    noisy = SqueezeCurve(np.array([0, 1, 2, 3, 4]) * 1e-4, np.array([0, -10, -8, -30, -40]) * 1e-6)
    vals = [noisy.change_at(x) for x in np.linspace(0, 4e-4, 41)]
    assert np.all(np.diff(vals) <= 0)
    with pytest.raises(ConfigError, match="SqueezeCurve"):
        SqueezeCurve(np.array([0.0, 1e-4]), np.array([0.0, -1e-6]))


def test_drop_counts_become_targets_and_drops_in_sequence_refill_when_the_fill_is_short():
    """On a linear curve (90 uT per mm to 1.4 mm) with 0.05 mL drops and 0.238 mL per mm:
    3 drops aim at 3.25 drops' volume (0.683 mm, -61.5 uT); in sequence the 2nd drop of 3
    aims at the middle of 6 (1.25 mm) and fits, the 3rd (9 drops) does not: a refill first."""
    import numpy as np

    from magsticker.tasks.pipette import PipetteConfig, PipetteResult, _change, _fits
    from magsticker.tasks.squeeze_curve import SqueezeCurve

    cfg = PipetteConfig(refill_each_drop=False, drops_per_size=(1, 3, 5), max_drops_per_fill=10, tip_residual=0.1,
                        first_drop=1.0)
    travel = np.linspace(0, 1.4e-3, 15)
    res = PipetteResult(curve=SqueezeCurve(travel, -90e-3 * travel))
    tau = 3.25 * 0.05e-6 / (0.017 * 0.014)
    assert _change(res, cfg, 1, 1) == pytest.approx(-90e-3 * tau)
    assert _fits(res, cfg, 1, 2) and not _fits(res, cfg, 1, 3)
    assert _fits(res, cfg, 0, 5) and not _fits(res, cfg, 2, 2)
    capped = PipetteConfig(refill_each_drop=False)  # in sequence, at most 5 drops a fill by default
    assert PipetteConfig().refill_each_drop and capped.max_drops_per_fill == 5
    assert _fits(res, capped, 0, 5) and not _fits(res, capped, 0, 6)
    assert _fits(res, capped, 1, 2) and not _fits(res, capped, 1, 3)  # 4 drops fit, 6 do not
    assert _fits(res, capped, 2, 1) and not _fits(res, capped, 2, 2)
    with pytest.raises(ConfigError, match="max_drops_per_fill"):
        PipetteConfig(max_drops_per_fill=0)


def test_targets_follow_the_full_squeeze_of_the_last_fill():
    """With ``track_fills`` a target on the first fill's curve is scaled by the last fill's
    full-squeeze change over the first's (a pipette that slid in the fingers gives less
    signal for the same squeeze); without it, or before a second fill, it is the curve's."""
    import numpy as np

    from magsticker.tasks.pipette import PipetteConfig, PipetteResult, _change
    from magsticker.tasks.squeeze_curve import SqueezeCurve

    travel = np.linspace(0, 1.4e-3, 15)
    res = PipetteResult(curve=SqueezeCurve(travel, -90e-3 * travel), fill_changes=[-80e-6])
    on, off = PipetteConfig(track_fills=True), PipetteConfig()  # off by default
    first = _change(res, on, 0, 1)
    res.fill_changes.append(-72e-6)
    assert _change(res, on, 0, 1) == pytest.approx(0.9 * first)
    assert _change(res, off, 0, 1) == pytest.approx(first)
    with pytest.raises(ConfigError, match="drops_per_size"):
        PipetteConfig(drops_per_size=(1, 3, 3))
    with pytest.raises(ConfigError, match="drops_per_size"):
        PipetteConfig(drops_per_size=(1, 3))


@pytest.mark.slow
def test_the_two_drop_size_gives_two_drops_on_a_soft_tube(monkeypatch):
    """On a tube 0.89 times the nominal stiffness (the softest of the reported trials) every
    command of the 2-drop size lets two drops fall. Before the sleeve's bulge followed the
    pad smoothly, the signal stood still for 0.1 mm just short of this aim (a bulge stepping
    from tile to tile) and the squeeze stopped there: one drop on most commands."""
    pytest.importorskip("mujoco")
    pytest.importorskip("franky_sim")
    from magsticker.repro.demos import pipette
    from magsticker.sim.mujoco.mjcf import objects
    from magsticker.tasks.pipette import PipetteConfig

    monkeypatch.setattr(objects, "PIPETTE_STIFFNESS_SPREAD", (0.89, 0.89))
    r = pipette.simulate_pipette(1, PipetteConfig(sizes=(30e-6,), drops_per_size=(2,), drops=3), rig_seed=1)
    assert r.status == "ok", r.reason
    assert r.drops_per_command == [2.0], r.drops_per_command
    assert r.drop_volume_cv_pct[0] < 15.0


def test_a_set_up_the_arm_cannot_reach_is_a_failed_trial_for_both_methods(monkeypatch):
    """Where the camera puts the pipette the hand may not fit (the arm would hit it): that
    trial fails, for ours and the baseline alike, and the run goes on (it used to end it)."""
    pytest.importorskip("mujoco")
    from magsticker.errors import RobotError
    from magsticker.repro.demos import pipette
    from magsticker.repro.demos.baselines import pipette as baseline

    def blocked(*_args, **_kwargs):
        raise RobotError("placing the pad at the seen pipette would put the arm into pipette")

    for module in (pipette, baseline):
        monkeypatch.setattr(module, "open_hand_around", blocked)
        r = module.run_trial(1, rig_seed=1)
        assert r.status == "failed" and not r.success and r.reason.startswith("set-up: placing the pad")


def test_the_table_under_the_pipette_is_fitted_not_read_once():
    """The pad's height comes from the table the camera fits (many depth points), within
    2 mm on every one of 200 views: the open hand's palm clears the pipette's top by about
    a millimetre, and one depth reading (sd 3 mm) put it into the pipette on many trials."""
    import numpy as np

    from magsticker.repro.demos.pipette import _table_height
    from magsticker.spec.perception import Perception

    camera = Perception()
    rng = np.random.default_rng(7)
    errors = [_table_height(camera, np.array([0.3, 0.12, 0.0]), rng) for _ in range(200)]
    assert max(abs(e) for e in errors) < 2e-3
