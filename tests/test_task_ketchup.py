"""The ketchup task: the flow model alone, and one run in the MuJoCo world."""

from __future__ import annotations

import numpy as np
import pytest

from magsticker.errors import ConfigError
from magsticker.sim.fluids import (
    CONTENTS_RANGE,
    GRAM,
    PLASTIC_VISCOSITY_RANGE,
    YIELD_STRESS_RANGE,
    KetchupBottle,
    draw_ketchup,
)
from magsticker.tasks.ketchup import KetchupConfig

GRAMS_PER_SQUEEZE = 4.0  #: g, the paper's figure
GRAMS_TOL = 1.0  #: g, how near one squeeze must come to it
SPREAD_TARGET = 0.15  #: (max - min) / mean of the grams per squeeze (the task's target)
SETTLING_SEED, SETTLING_RIG = 4245214700, 1007  #: a trial of `demo ketchup --rigs 10`: the bottle settles
OUTSIDE_TOL_G = 0.1  #: g, ketchup allowed out of the bottle outside the squeezes (the regrasp too)


def test_nothing_flows_below_the_opening_pressure_and_flow_grows_above_it():
    b = KetchupBottle()
    light = 0.5e-3  # m: a minimum-contact hold deflects the walls about this much
    assert b.pressure([light, light]) < b.opening_pressure
    assert b.step([light, light], 1.0) == 0.0
    rates = [b.mass_flow(b.pressure([x, x])) for x in (4e-3, 5e-3, 6e-3)]
    assert rates[0] > 0 and np.all(np.diff(rates) > 0)
    # a 20 N grasp (5 mm per 4 N/mm wall) held 1 s: about the paper's 4 g
    assert b.step([5e-3, 5e-3], 1.0) / GRAM == pytest.approx(GRAMS_PER_SQUEEZE, abs=GRAMS_TOL)


def test_the_flow_falls_with_the_fill_and_rises_with_a_thinner_ketchup():
    """The contents' weight presses on the valve of a bottle standing on its cap: a fuller
    bottle gives more for the same squeeze, and one bottle a little less each squeeze."""
    full, low = KetchupBottle(contents=0.35), KetchupBottle(contents=0.15)
    assert full.head == pytest.approx(9.81 * 0.35 / full.bore) and full.head > low.head
    squeezes = [full.step([5e-3, 5e-3], 1.0) for _ in range(6)]
    assert np.all(np.diff(squeezes) < 0) and squeezes[-1] > 0.9 * squeezes[0]
    assert low.step([5e-3, 5e-3], 1.0) < 0.6 * squeezes[0]
    stiff = KetchupBottle(yield_stress=35.0)
    assert stiff.opening_pressure > KetchupBottle(yield_stress=15.0).opening_pressure
    thin = KetchupBottle(plastic_viscosity=0.35)
    assert thin.conductance == pytest.approx(KetchupBottle(plastic_viscosity=0.7).conductance * 2)


def test_a_trials_bottle_is_drawn_from_its_seed_within_the_ranges():
    a, b = (draw_ketchup(np.random.default_rng([7, 0xCA75])) for _ in range(2))
    assert (a.contents, a.yield_stress, a.plastic_viscosity) == (b.contents, b.yield_stress, b.plastic_viscosity)
    draws = [draw_ketchup(np.random.default_rng(s)) for s in range(50)]
    for name, (lo, hi) in (("contents", CONTENTS_RANGE), ("yield_stress", YIELD_STRESS_RANGE),
                           ("plastic_viscosity", PLASTIC_VISCOSITY_RANGE)):
        v = [getattr(d, name) for d in draws]
        assert lo <= min(v) and max(v) <= hi and max(v) - min(v) > 0.5 * (hi - lo)
    # even the fullest bottle holds at a minimum-contact grip (walls in 1.5 mm)
    full = KetchupBottle(contents=CONTENTS_RANGE[1], yield_stress=YIELD_STRESS_RANGE[0])
    assert full.step([1.5e-3, 1.5e-3], 5.0) == 0.0


def test_an_empty_bottle_dispenses_nothing_and_bad_settings_are_refused():
    b = KetchupBottle(contents=1e-3)
    assert b.step([8e-3, 8e-3], 10.0) == pytest.approx(1e-3)
    assert b.step([8e-3, 8e-3], 1.0) == 0.0
    with pytest.raises(ConfigError, match="nozzle_radius"):
        KetchupBottle(nozzle_radius=0.0)


@pytest.fixture(scope="module")
def trial():
    pytest.importorskip("mujoco")
    pytest.importorskip("franky_sim")
    from magsticker.repro.demos.ketchup import simulate_ketchup

    # the fingertip MLX90393 of sim/mujoco/magnetometer.py; in this trial of `demo ketchup --seed 1
    # --rigs 10` (trial_seed(1, 7) on rig 1007) the bottle settles in the hand after a squeeze
    return simulate_ketchup(SETTLING_SEED, rig_seed=SETTLING_RIG)


def test_a_bottle_that_settles_in_the_hand_is_kept_and_squeezed_evenly(trial, tmp_path):
    """In this trial the signal at the hold falls 15 uT after the first squeeze (the bottle
    moves under a millimetre in the hand) and then stays: it is kept, not regrasped (a
    regrasp there used to leave the bottle sitting differently and the squeezes uneven);
    all six squeezes are made and even, nothing flows outside them."""
    assert trial.status == "ok", trial.reason
    grams = np.array(trial.dispensed_g)
    assert len(grams) == 6  # 1 + 2 + 3 squeezes
    assert np.all(np.abs(grams - GRAMS_PER_SQUEEZE) < GRAMS_TOL)
    assert (grams.max() - grams.min()) / grams.mean() <= SPREAD_TARGET
    res = trial.result
    assert trial.spilled_before_first_squeeze_g < 0.1  # minimum contact holds without squeezing
    assert trial.outside_squeezes_g < OUTSIDE_TOL_G
    assert not trial.dropped
    assert trial.regrasps == 0 and len(res.settled) >= 1  # the fall was seen, and it stopped
    assert all(-KetchupConfig().slip_step < change < 0 for _, change in res.settled)
    labels = [label for _, label in res.trace.events]
    assert any(x.startswith("settled") for x in labels) and not any(x.startswith("slip") for x in labels)
    assert np.allclose(trial.cup_g, [grams[0], grams[1:3].sum(), grams[3:].sum()])
    assert res.contact is not None and res.contact.width < 0.062 + 0.002  # the other finger met the bottle
    from magsticker.repro.demos.media import plot_signal_trace

    out = tmp_path / "ketchup.png"
    plot_signal_trace(res.trace, out, "ketchup", [(s.t_start, s.t_end) for s in res.squeezes], "squeeze")
    assert out.stat().st_size > 10_000


def test_slip_rule_fires_on_a_falling_baseline_only():
    from magsticker.contact.rules import ChangeFrom
    from magsticker.units import ut

    rule = ChangeFrom(ut(8), baseline=ut(400), direction=-1)
    assert not rule.update(0.0, np.array([0, 0, ut(410)]))  # hysteresis after a squeeze: no slip
    assert not rule.update(0.1, np.array([0, 0, ut(395)]))
    assert rule.update(0.2, np.array([0, 0, ut(391)]))


def test_a_fall_that_stops_is_kept_and_one_that_goes_on_or_is_large_is_a_slip():
    """Falls measured at the hold in the demo world: a bottle settling a millimetre after a
    squeeze (19 uT, then still), a creep of 0.1 mm/s (2.4 uT/s) are not slips; a bottle
    sliding down the fingers (90 uT/s) or pivoted 3 degrees (85 uT) is."""
    from magsticker.tasks.ketchup import KetchupConfig
    from magsticker.units import ut

    cfg = KetchupConfig()
    assert not cfg.is_slip(ut(19.4), ut(0.3))
    assert not cfg.is_slip(ut(24.0), ut(2.4))
    assert cfg.is_slip(ut(20.0), ut(90.0))
    assert cfg.is_slip(ut(85.0), ut(0.0))
    with pytest.raises(ConfigError, match="slip_rate"):
        KetchupConfig(slip_rate=0.0)


def test_demo_trial_reports_the_demo_metrics_with_units():
    pytest.importorskip("mujoco")
    from magsticker.repro import demos
    from magsticker.repro.demos import ketchup

    assert demos.load("ketchup") is ketchup.TASK
    r = ketchup.run_trial(demos.trial_seed(1, 0))
    assert r.status == "ok", r.reason
    assert r.success and r.baseline is None
    assert r.metrics["grams_per_squeeze_g"] == pytest.approx(GRAMS_PER_SQUEEZE, abs=GRAMS_TOL)
    assert r.metrics["dispensed_g"] == pytest.approx(6 * r.metrics["grams_per_squeeze_g"], rel=1e-9)
    # even squeezes, all into the cups (the world's flow model; nothing outside the squeezes)
    assert r.metrics["grams_per_squeeze_range_pct"] <= SPREAD_TARGET * 100
    assert r.metrics["outside_squeezes_g"] < OUTSIDE_TOL_G and not r.metrics["dropped"]
    assert set(r.trace.signals) == {"Bx", "By", "Bz"} and len(r.trace.x) > 1000


def test_a_bottle_not_where_the_camera_says_is_reported_and_nothing_is_grasped():
    """The camera's bottle 80 mm from the real one: the sticker's localization before the
    grasp finds nothing, the task fails saying so, and the hand neither closes nor carries."""
    pytest.importorskip("mujoco")
    pytest.importorskip("franky_sim")
    from magsticker.repro.demos import wiring
    from magsticker.repro.demos.ketchup import STICKER_HEIGHT
    from magsticker.sim.mujoco.world import build_world
    from magsticker.tasks.ketchup import run_ketchup

    world = build_world(objects=("ketchup",), seed=5)
    wiring.grip_friction(world)
    arm, gripper, mag = wiring.robot(world, wiring.rig(), 5)
    axis = world.object_pose("ketchup").position.copy()
    seen = axis[:2] + [0.08, 0.0]
    wiring.open_hand_around(world, arm, gripper, mag, seen, STICKER_HEIGHT)
    width0, z0 = gripper.width(), arm.pose().position[2]
    res = run_ketchup(arm, gripper, mag, seen + np.array([[0.0, -0.12], [0.1, -0.12], [0.1, 0.0]]), seen)
    assert res.status == "failed" and res.reason.startswith("localize") and not res.squeezes
    assert abs(gripper.width() - width0) < 1e-3 and abs(arm.pose().position[2] - z0) < 2e-3
    assert np.linalg.norm(world.object_pose("ketchup").position - axis) < 1e-3


def test_a_bottle_sliding_out_of_the_hand_is_seen_and_nothing_is_squeezed():
    """With the scene's default friction cones a held bottle slides down the fingers at
    about 3 mm/s: the check over the first cup sees the fall (hundreds of uT), the task
    regrasps, and fails saying why when the bottle is no longer where the hand can reach;
    no squeeze is made on an empty hand."""
    pytest.importorskip("mujoco")
    pytest.importorskip("franky_sim")
    from magsticker.repro.demos import wiring
    from magsticker.repro.demos.ketchup import CUP_OFFSETS, STICKER_HEIGHT
    from magsticker.sim.mujoco.world import build_world
    from magsticker.tasks.ketchup import run_ketchup

    world = build_world(objects=("ketchup",), seed=5)  # no wiring.grip_friction: the bottle slides
    arm, gripper, mag = wiring.robot(world, wiring.rig(), 5)
    axis = world.object_pose("ketchup").position.copy()
    wiring.open_hand_around(world, arm, gripper, mag, axis[:2], axis[2] + STICKER_HEIGHT)
    res = run_ketchup(arm, gripper, mag, axis[:2] + CUP_OFFSETS, axis[:2])
    assert res.status == "failed" and res.reason and not res.squeezes
    assert len(res.regrasps) == 1 and res.regrasps[0][1] < -KetchupConfig().slip_step
    assert any(label.startswith("slip") for _, label in res.trace.events)
