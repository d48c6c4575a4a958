"""Identification tells registered stickers apart (by size and strength), recognizes one
lying upside down, and reports a sticker it does not know as unknown."""

import numpy as np
import pytest

from benchmarks.identify import flip_truth
from magsticker.calibrate.catalog import Catalog
from magsticker.calibrate.identify import LR_MAX, identify, localize_for_identification
from magsticker.calibrate.sticker import register_sticker
from magsticker.robots.pose import Pose, facing_rotation
from magsticker.sim.fast_world import FastWorld
from magsticker.spec.scene import parse_scene
from magsticker.spec.sticker import user_view

#: two registered (strength 12.5 % apart), one unknown 20 % stronger than the strongest. Not
#: closer: each sticker's own clumps and settling (this scene's seed) shift the strength a
#: localization sees by several percent; an X of 5050 uT (12 % stronger than B) is seen
#: only 6.8 % stronger than B is, below the 10 % the identification is specified to tell
#: (and it was answered B on trial seeds 4 and 5 by the old localizer too)
STICKERS = [("A", 4000.0, [400, -200, 20]), ("B", 4500.0, [400, 200, 20]), ("X", 5400.0, [650, 0, 20])]


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    sc = parse_scene({"seed": 2, "sticker": [
        {"name": n, "remanence_uT": br, "center_mm": c, "imperfection": {"remanence_spread": 0.0}}
        for n, br, c in STICKERS], "sensor": {"imperfection": {"mount_offset_mm": 0.0, "tilt_deg": 0.0}}})
    cat = Catalog(tmp_path_factory.mktemp("cat"))
    for i, name in enumerate(("A", "B")):
        w = _world(sc, name, 50 + i, np.array([3, -2, 10.0]) * 1e-3)
        cat.add(register_sticker(w.arm, w.magnetometer, name, user_view(sc.sticker(name))))
    return sc, cat


def _world(sc, name, seed, off):
    spec = sc.sticker(name)
    return FastWorld(sc, trial_seed=seed, start=Pose(spec.center + spec.frame @ off, facing_rotation(spec.normal)))


def _identify(sc, cat, name, seed, flipped=False):
    w = _world(sc, name, seed, np.r_[np.random.default_rng(seed).uniform(-0.015, 0.015, 2), 0.01])
    if flipped:
        flip_truth(w, name)
    told = user_view(sc.sticker("A"))  # the user only knows "a disc like these"
    seen = localize_for_identification(w.arm, w.magnetometer, told)
    return identify(seen.scans, told, cat.all())


@pytest.mark.parametrize("name", ["A", "B"])
def test_registered_stickers_are_identified(setup, name):
    sc, cat = setup
    for seed in (1, 2):
        ans = _identify(sc, cat, name, seed)
        assert (ans.name, ans.flipped) == (name, False), ans.reason
        assert ans.confidence > 0.9
        assert {(c.name, c.flipped) for c in ans.candidates} == {(n, f) for n in "AB" for f in (False, True)}


def test_upside_down_is_told_apart(setup):
    """The ordinary localization refuses a reversed sticker; the second one, with the polarity
    reversed, crosses over it, and identification names it and its polarity."""
    sc, cat = setup
    for seed in (1, 2):
        ans = _identify(sc, cat, "A", seed, flipped=True)
        assert (ans.name, ans.flipped) == ("A", True), ans.reason
        assert ans.label() == "A (upside down)"


def test_unknown_sticker_is_unknown(setup):
    sc, cat = setup
    for seed in (3, 4):
        ans = _identify(sc, cat, "X", seed)
        assert ans.name is None and "in strength" in ans.reason and ans.lr > LR_MAX, (ans.label(), ans.lr)
        assert ans.label() == "unknown"
        assert ans.free is not None and ans.free.strength_ratio > 1.10  # the free fit sees it stronger than B


def test_empty_catalog(tmp_path):
    assert identify([], user_view(parse_scene({"sticker": [{}]}).sticker()), Catalog(tmp_path).all()).reason \
        == "the catalog is empty"


def test_an_unknown_answer_says_what_it_rests_on():
    from magsticker.calibrate.identify import CandidateScore, Identification
    from magsticker.cli.identify import describe_answer

    best = CandidateScore("key", False, 1.0, 1.3, 9.0, 9e-6, 0.2, 12.0)
    unknown = Identification(None, False, 1.0, "no registered sticker explains the field", [best], lr=40.0)
    line = describe_answer(unknown)
    assert line.startswith("unknown: no registered sticker explains the field")
    assert "'key'" in line and "fails the goodness-of-fit test" in line and "40.0" in line
    assert describe_answer(Identification("key", True, 0.97, "", [best], lr=1.2)).startswith("key (upside down)")
