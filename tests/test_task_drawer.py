"""The drawer task once in the MuJoCo world, its stop rule on traces, and the demo runner."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("franky_sim")

from magsticker.cli import main
from magsticker.contact.rules import Channel
from magsticker.errors import ConfigError
from magsticker.repro import demos
from magsticker.repro.demos import drawer as drawer_demo
from magsticker.tasks import drawer

UT = 1e-6
GAP_TOL_MM = 1.0  #: the target: drawer closed to within 1 mm ...
BOX_TOL_MM = 1.0  #: ... without moving the box 1 mm
BASELINE_MIN_BOX_MM = 3.0  #: the full 8 cm push shoves the box (paper: about 2 cm)


def _ramp_then_flat(n_ramp=200, n_flat=60, slope=0.6 * UT, sd=1.5 * UT, seed=0):
    rng = np.random.default_rng(seed)
    b = np.r_[np.zeros(100), np.arange(n_ramp) * slope, np.full(n_flat, n_ramp * slope)]
    return b + rng.normal(0, sd, len(b)), 100 + n_ramp


def _run(rule, values):
    for i, v in enumerate(values):
        if rule.update(i * 0.01, np.array([0.0, v, 0.0])):
            return i
    return None


def test_stop_rule_waits_for_the_steep_approach_then_fires_soon_after_it_flattens():
    ch = Channel.axis(1)
    for seed in range(5):
        b, flat_from = _ramp_then_flat(seed=seed)
        i = _run(drawer.DrawerStop(ch), b)
        assert i is not None and flat_from <= i <= flat_from + drawer.WINDOW  # within one window
    # noise alone, or a slow rise that never gets steep, never stops the push
    assert _run(drawer.DrawerStop(ch), np.random.default_rng(1).normal(0, 1.5 * UT, 2000)) is None
    slow, _ = _ramp_then_flat(n_ramp=600, slope=0.1 * UT)
    assert _run(drawer.DrawerStop(ch), slow) is None


def test_a_flat_stretch_soon_after_arming_does_not_stop_the_push():
    """Armed by a steep rise, then flat only 4 uT higher (a drawer still 7 mm open paused):
    no stop; the rise goes on by 20 uT and flattens (the drawer shut): it stops there."""
    ch = Channel.axis(1)
    rng = np.random.default_rng(3)
    ramp = np.arange(30) * 0.6 * UT  # armed at its end (15 uT risen, steep)
    top = ramp[-1]
    pause = np.full(120, top + 4 * UT)
    shut = np.r_[top + 4 * UT + np.arange(1, 41) * 0.5 * UT, np.full(80, top + 24 * UT)]
    b = np.r_[np.zeros(100), ramp, pause, shut] + rng.normal(0, 1.0 * UT, 100 + 30 + 120 + 120)
    i = _run(drawer.DrawerStop(ch), b)
    assert i is not None and i >= 100 + 30 + 120 + 40, i


def test_the_push_slows_once_armed_and_again_once_the_rise_is_steep():
    ch = Channel.axis(1)
    rule = drawer.DrawerStop(ch)
    assert drawer._next_speed(rule, drawer.SPEED) == drawer.SPEED  # not armed
    rule.armed = True
    assert drawer._next_speed(rule, drawer.SPEED) == drawer.APPROACH_SPEED
    rule.rearm(*drawer._FLAT_TEST[drawer.APPROACH_SPEED])
    assert drawer._next_speed(rule, drawer.APPROACH_SPEED) == drawer.APPROACH_SPEED  # no full window yet
    for i, v in enumerate(np.arange(drawer.APPROACH_WINDOW) * 1.2 * drawer.NEAR_SLOPE):
        rule.update(i * 0.01, np.array([0.0, v, 0.0]))
    assert drawer._next_speed(rule, drawer.APPROACH_SPEED) == drawer.FINAL_SPEED
    assert drawer._next_speed(rule, drawer.FINAL_SPEED) == drawer.FINAL_SPEED


def test_the_slow_final_stage_holds_through_its_slowest_approach_and_fires_within_a_window():
    """The final stage starts once the rise is ``NEAR_SLOPE`` at the approach speed, so at
    the final speed it rises at least that scaled by the speeds: 1.5 uT noise over it never
    stops the push; the rise flattening (the drawer shut, the box held) stops it within
    one final window."""
    from magsticker.contact.rules import ChangeFrom

    ch = Channel.axis(1)
    slowest = drawer.NEAR_SLOPE * drawer.FINAL_SPEED / drawer.APPROACH_SPEED
    for seed in range(6):
        rng = np.random.default_rng(seed)
        ramp = np.arange(300) * slowest  # 6 mm at the final speed: longer than its stage
        b = np.r_[ramp, np.full(150, ramp[-1])] + rng.normal(0, 1.5 * UT, 450)
        rule = drawer.DrawerStop(ch)
        rule.armed, rule.after_arm = True, ChangeFrom(drawer.RISE_AFTER_ARM, direction=+1, channel=ch)
        rule.rearm(*drawer._FLAT_TEST[drawer.FINAL_SPEED])
        i = _run(rule, b)
        assert i is not None and 300 <= i <= 300 + drawer.FINAL_WINDOW, (seed, i)


def test_a_trial_that_stopped_late_at_4_mm_s_now_stops_before_the_box_breaks_loose():
    """Tuning rig 2, its trial ``1220005862`` (drawer 2): the last stage at 4 mm/s stopped
    after the toolbox broke loose (moved 1.19 mm); the slower last stage stops first."""
    from magsticker.repro.demos.wiring import rig
    from magsticker.sim.perception import see_box

    seed, rig_seed = 1220005862, 2
    rng = np.random.default_rng([seed, 0xD2A])
    index = int(rng.integers(1, 4))
    w, arm, gripper, mag = drawer_demo.make_world(seed, rig_seed)
    box0 = w.object_pose("toolbox").position.copy()
    log = drawer_demo.push_from_vision(w, arm, gripper, mag, index, see_box(rig(rig_seed).perception, box0, rng),
                                       feedback=True)
    score = drawer_demo.score(w, index, box0)
    assert log.stop is not None and score["drawer_gap_mm"] <= GAP_TOL_MM
    assert score["box_displacement_mm"] < BOX_TOL_MM, score


def test_the_authors_rule_as_written_fires_on_noise_alone_at_the_papers_settings():
    # mean |change| of 1.5 uT noise is 2.4 uT, but 10-sample means dip under 1 uT within seconds
    still = np.random.default_rng(2).normal(0, 1.5 * UT, 1000)
    assert _run(drawer.authors_rule(Channel.axis(1)), still) is not None


def test_one_trial_closes_the_drawer_without_moving_the_box_and_the_baseline_shoves_it():
    r = drawer_demo.run_trial(demos.trial_seed(1, 0))
    assert r.status == "ok", r.reason
    assert r.metrics["stopped_on_signal"]
    assert r.metrics["drawer_gap_mm"] <= GAP_TOL_MM
    assert r.metrics["box_displacement_mm"] < BOX_TOL_MM
    assert r.baseline["box_displacement_mm"] > BASELINE_MIN_BOX_MM
    assert r.success


def test_the_light_toolbox_weighs_under_a_kilogram_and_reaches_each_trial_through_its_unit():
    import mujoco

    from magsticker.repro.demos.runner import DemoUnit, run_unit

    def mass(toolbox):
        w, *_ = drawer_demo.make_world(demos.trial_seed(1, 0), toolbox=toolbox)
        return w.model.body_subtreemass[mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_BODY, "toolbox")]

    assert mass("light") < 1.0 < 2.0 < mass("standard")
    with pytest.raises(ConfigError, match="toolbox must be one of standard, light"):
        drawer_demo.make_world(1, toolbox="paper")
    # the unit's options reach the trial: on the light box the full push shoves it further
    light = run_unit(DemoUnit("drawer", 1000, demos.trial_seed(1, 0), (("toolbox", "light"),)))
    assert light.status == "ok" and light.metrics["stopped_on_signal"], light.reason
    assert light.baseline["box_displacement_mm"] > 5.0, light.baseline


@pytest.mark.slow
def test_demo_command_writes_the_demo_json_figure_and_video(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    js, gif = tmp_path / "d.json", tmp_path / "d.gif"
    # a fresh process: MuJoCo picks its GL backend at its first import (egl renders headless)
    env = {**os.environ, "MUJOCO_GL": "egl", "PYTHONPATH": str(Path(__file__).parents[1] / "src")}
    subprocess.run([sys.executable, "-m", "magsticker.cli", "demo", "drawer", "--trials", "1", "--rigs", "2",
                    "--jobs", "2", "--seed", "3", "--json", str(js), "--video", str(gif), "--out", str(tmp_path)],
                   env=env, check=True, timeout=600)
    d = json.loads(js.read_text())
    for key in ("demo", "trials", "seed", "success_rate", "metrics", "baseline", "per_rig", "population",
                "trials_detail"):
        assert key in d
    assert d["demo"] == "drawer" and d["trials"] == 2 and d["rigs"] == [1000, 1001]
    assert "box_displacement_mm" in d["metrics"] and [t["rig"] for t in d["trials_detail"]] == [1000, 1001]
    assert d["population"]["rigs"] == 2 and "box_displacement_mm" in d["population"]["metrics"]
    assert (tmp_path / "drawer.png").stat().st_size > 10_000 and gif.stat().st_size > 10_000


def test_demo_refuses_bad_input_before_any_work(capsys):
    with pytest.raises(ConfigError):
        demos.load("sofa")
    with pytest.raises(ConfigError):
        demos.run_demo(demos.load("drawer"), trials=0)
    with pytest.raises(ConfigError):
        demos.run_demo(demos.load("drawer"), trials=1, video="x.avi")
    assert main(["demo", "drawer", "--trials", "0"]) == 2
    assert "trials" in capsys.readouterr().err
    assert main(["demo", "drawer", "--rigs", "0"]) == 2
    assert "rigs" in capsys.readouterr().err


def test_runner_summary_and_seeds():
    assert demos.trial_seed(1, 0) == demos.trial_seed(1, 0) != demos.trial_seed(1, 1)
    s = demos.summarize([{"a_mm": 1.0, "ok": True}, {"a_mm": 3.0, "ok": False}])
    assert s["a_mm"]["mean"] == pytest.approx(2.0) and s["a_mm"]["max"] == 3.0 and s["ok"]["rate"] == 0.5
    assert set(demos.available()) >= {"key", "drawer"}


def test_a_task_logs_its_phases_and_the_demo_progress_shows_the_latest(caplog):
    """The phase log (``magsticker.tasks``, INFO) names what a task is doing; the demo's
    progress line shows the latest phase with the trial it belongs to."""
    import logging

    from magsticker.cli.demo import _progress
    from magsticker.repro import demos
    from magsticker.tasks.grip import SignalTrace, phase_log

    with caplog.at_level(logging.INFO, logger="magsticker.tasks"):
        SignalTrace().mark(0.5, "lifted")
    assert [r.getMessage() for r in caplog.records] == ["lifted"]

    running, cb, prog = _progress(demos.load("drawer"), 4, 1)
    with running:
        cb(1, 4)
        phase_log.info("pushing the drawer %s", "with the magnetic stop")
        description = prog.tasks[0].description
    assert description == "demo drawer, trial 2 of 4: pushing the drawer with the magnetic stop"
    assert not phase_log.handlers  # the display's handler is gone with the run
