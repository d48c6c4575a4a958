"""What the tasks are given instead of the truth: the scene's camera, the arm's belief, the
import contract; and the demo population report."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from magsticker.errors import SceneError
from magsticker.sim.perception import see_box, see_cylinder, see_plane, see_point
from magsticker.spec.perception import Perception
from magsticker.spec.scene import parse_scene

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "magsticker"
SIM_SIDE = ("sim", "repro", "cli")  #: what tasks and contact code may never import


def _imports(path: Path) -> set[str]:
    """Absolute module names imported anywhere in ``path`` (inside functions too)."""
    pkg = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = pkg.rsplit(".", node.level - 1)[0] if node.level else ""
            mod = ".".join(x for x in (base, node.module or "") if x)
            out |= {mod} | {f"{mod}.{a.name}" for a in node.names}
    return out


@pytest.mark.parametrize("area", ["tasks", "contact"])
def test_no_task_or_contact_module_imports_the_simulation(area):
    files = sorted((PACKAGE / area).rglob("*.py"))
    assert files
    for f in files:
        bad = [m for m in _imports(f) if any(m == f"magsticker.{s}" or m.startswith(f"magsticker.{s}.")
                                              for s in SIM_SIDE)]
        assert not bad, f"{f.relative_to(PACKAGE)} imports {bad}"


def test_the_perception_table_is_parsed_in_mm_and_bad_input_is_refused():
    s = parse_scene({"perception": {"lateral_min_mm": 10, "lateral_max_mm": 20, "depth_sd_mm": 2,
                                    "plane_points": 30, "plane_patch_mm": 50, "cylinder_points": 40}})
    assert s.perception == Perception(0.010, 0.020, 0.002, 30, 0.050, 40)
    assert parse_scene({}).perception == Perception()
    with pytest.raises(SceneError, match="lateral_max_mm"):
        parse_scene({"perception": {"lateral_min_mm": 20, "lateral_max_mm": 10}})
    with pytest.raises(SceneError, match="plane_points"):
        parse_scene({"perception": {"plane_points": 2}})
    with pytest.raises(SceneError, match="unknown"):
        parse_scene({"perception": {"lateral_mm": 2}})


def test_a_seen_point_errs_in_its_face_plane_within_the_stated_range_and_is_seeded():
    p, n = Perception(), np.array([0.0, 1.0, 0.0])
    errs = np.array([see_point(p, np.zeros(3), n, np.random.default_rng(s), depth=False) for s in range(300)])
    size = np.linalg.norm(errs, axis=1)
    assert size.min() >= p.lateral_min - 1e-12 and size.max() <= p.lateral_max + 1e-12
    assert np.allclose(errs[:, 1], 0.0)  # no depth component when the depth comes from elsewhere
    depth = np.array([see_point(p, np.zeros(3), n, np.random.default_rng(s))[1] for s in range(300)])
    assert np.abs(depth).max() <= 2 * p.depth_sd + 1e-12 and depth.std() > 0.5 * p.depth_sd
    assert np.allclose(see_point(p, np.zeros(3), n, np.random.default_rng(7)),
                       see_point(p, np.zeros(3), n, np.random.default_rng(7)))


def test_fitted_planes_cylinders_and_boxes_err_by_the_fit_not_by_the_truth():
    p = Perception()
    door = np.array([0.45, 0.13, 0.25])
    depth = [see_plane(p, door, np.array([0, 1.0, 0]), np.random.default_rng(s)).project(door)[1] - door[1]
             for s in range(200)]
    assert 0.0 < np.std(depth) < 1.5e-3  # a 3 mm depth sd, averaged over 50 points
    axis = np.array([0.55, 0.05])
    err = [np.linalg.norm(see_cylinder(p, axis, 0.03, np.array([0, -1.0]), np.random.default_rng(s)) - axis)
           for s in range(200)]
    assert 0.0 < np.median(err) < 1.5e-3 and max(err) < 4e-3
    box = np.array([0.5, 0.0, 0.0])
    err3 = np.array([see_box(p, box, np.random.default_rng(s)) - box for s in range(100)])
    assert np.all(np.abs(err3) < 4e-3) and np.all(err3.std(axis=0) > 0)


def test_population_report_gives_each_rig_and_the_spread_over_rigs():
    from magsticker.repro.demos.population import over_rigs, rig_summary
    from magsticker.repro.demos.results import TrialResult

    def trial(ok: bool, err: float) -> TrialResult:
        return TrialResult("ok", ok, {"error_mm": err, "entered": ok, "name": "x"})

    rigs = [rig_summary(1000, [trial(True, 1.0), trial(False, 3.0)]),
            rig_summary(1001, [trial(True, 2.0), TrialResult("failed", False, {}, reason="not found")])]
    assert rigs[0]["success_rate"] == 0.5 and rigs[0]["means"] == {"error_mm": 2.0, "entered": 0.5}
    assert rigs[1]["ok"] == 1 and rigs[1]["means"]["error_mm"] == 2.0
    pop = over_rigs(rigs)
    assert pop["rigs"] == 2 and pop["success_rate"]["min"] == 0.5 and pop["metrics"]["error_mm"]["max"] == 2.0


def test_demo_units_run_trials_on_consecutive_rigs_with_distinct_seeds():
    from magsticker.repro import demos
    from magsticker.repro.demos.runner import demo_units

    units = demo_units(demos.Task("drawer", "", None, ""), trials=3, seed=1, rigs=2, first_rig=1000)  # type: ignore[arg-type]
    assert [u.rig_seed for u in units] == [1000] * 3 + [1001] * 3
    assert len({u.trial_seed for u in units}) == 6 and units[0].trial_seed == demos.trial_seed(1, 0)
