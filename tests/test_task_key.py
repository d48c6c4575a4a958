"""The key task's first half (localize the disc, grasp at 20 N, lift) once in the MuJoCo world."""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")
pytest.importorskip("franky_sim")

from magsticker.tasks import common, key  # noqa: E402

GRASP_TOL_MM = 0.5  #: the MuJoCo keyway's clearance per side


def test_one_trial_localizes_the_disc_grasps_and_lifts_the_key_where_vision_alone_misses():
    r = key.run_trial(common.trial_seed(1, 0))
    assert r.status == "ok", r.reason
    assert r.metrics["held"]
    assert r.metrics["grasp_error_mm"] < GRASP_TOL_MM
    assert r.baseline["grasp_error_mm"] > 5.0  # the vision stand-in's error is 5 to 20 mm
    assert not r.baseline["success"] and r.success
    assert len(r.trace.x) > 400  # the scans' samples, for the figure


def test_vision_error_is_within_its_stated_range_and_seeded():
    import numpy as np

    errs = [np.linalg.norm(key.vision_error(np.random.default_rng(s))) for s in range(200)]
    assert min(errs) >= key.VISION_ERROR[0] and max(errs) <= key.VISION_ERROR[1]
    a, b = (key.vision_error(np.random.default_rng(7)) for _ in range(2))
    assert np.allclose(a, b)
