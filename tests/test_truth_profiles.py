"""Truth profiles: each source changes the field it should and nothing else; a rig is its seed."""

from dataclasses import replace

import numpy as np
import pytest

from magsticker.errors import ConfigError
from magsticker.sim.fast_world import FastWorld
from magsticker.sim.truth import pressed_disc
from magsticker.spec.scene import load_scene, parse_scene
from magsticker.spec.truth_profile import SOURCES, TruthProfile, mould_tolerance, truth_profile
from magsticker.units import MM, UT

SCENE = load_scene("paper-disc")
TYPICAL = truth_profile("typical")


def _world(profile, seed=1000, trial_seed=0, scene=SCENE):
    return FastWorld(replace(scene, seed=seed, profile=profile), trial_seed=trial_seed)


def _probe(w):
    """Points 4 to 12 mm above the target's face, and times over a minute."""
    c, n = w.scene.sticker().center, w.scene.sticker().normal
    g = np.linspace(-8, 8, 5) * MM
    pts = np.array([c + np.array([x, y, 0.0]) + n * h for x in g for y in g for h in (4 * MM, 12 * MM)])
    return pts, np.linspace(0.0, 60.0, len(pts))


def _parts(w):
    """Each part of a world's truth, evaluated where and when a localization looks."""
    pts, t = _probe(w)
    b = np.tile([10.0, -20.0, 30.0], (len(t), 1)) * UT
    return {"sticker": w.stickers["key"].field(pts),
            "ambient": w.ambient.field_base(pts, t),
            "chip": np.zeros((len(t), 3)) if w.drift is None else np.c_[w.drift.apply(b, t)[0], w.drift.temperature(t)],
            "interference": np.zeros((len(t), 3)) if w.interference is None else w.interference.field(t),
            "neighbours": np.array([n.face_center for n in w.neighbours]).reshape(-1, 3)}


#: the part of the truth each source belongs to
PART = {"mould": "sticker", "dome": "sticker", "density": "sticker", "placement": "sticker",
        "temperature": "chip", "flicker": "chip", "mains": "interference", "transients": "interference"}


def test_the_none_profile_is_the_scene_own_rig():
    a, b = FastWorld(SCENE, trial_seed=3), FastWorld(replace(SCENE, profile=TruthProfile()), trial_seed=3)
    pts, t = _probe(a)
    np.testing.assert_array_equal(a.field_base(pts, t), b.field_base(pts, t))
    assert b.drift is None and b.interference is None and not b.neighbours and b.stickers["key"].build is None


def test_a_profiled_rig_is_its_seed():
    a, b, c = _world(TYPICAL), _world(TYPICAL), _world(TYPICAL, seed=1001)
    for k, v in _parts(a).items():
        np.testing.assert_array_equal(v, _parts(b)[k])
    assert not np.array_equal(_parts(a)["sticker"], _parts(c)["sticker"])
    assert not np.array_equal(_parts(a)["chip"], _parts(c)["chip"])


@pytest.mark.parametrize("source", [s for s in SOURCES if s in PART])
def test_each_source_changes_its_part_of_the_truth_and_nothing_else(source):
    on, off = _parts(_world(TYPICAL)), _parts(_world(TYPICAL.without(source)))
    for part in on:
        same = np.array_equal(on[part], off[part])
        assert same == (part != PART[source]), (source, part)


def test_sizes_follow_the_moulding_class_and_a_thicker_part_raises_its_face():
    assert mould_tolerance(20 * MM, "M2") == pytest.approx(0.25 * MM)  # ISO 3302-1 M2, F, 16 to 25 mm
    assert mould_tolerance(2 * MM, "M3", closure=True) == pytest.approx(0.40 * MM)
    radii, rise = [], []
    for seed in range(200):
        w = _world(TruthProfile(name="custom", mould="M2"), seed=seed)
        st = w.stickers["key"]
        radii.append(st.built.radius)
        rise.append((st.face_center - st.spec.center) @ st.frame[:, 2] - (st.built.thickness - st.spec.thickness))
    assert np.std(2 * np.array(radii)) == pytest.approx(0.125 * MM, rel=0.2)  # half the tolerance
    assert np.allclose(rise, 0.0, atol=1e-12)  # the back stays on the object


def test_the_dome_adds_material_on_the_face_and_the_stand_still_sees_the_flat_body():
    w = _world(TruthProfile(name="custom", dome=0.2 * MM), seed=5)
    st = w.stickers["key"]
    assert st.build.dome > 0 and st.extra is not None
    above = st.face_center + st.frame[:, 2] * 3 * MM
    flat = _world(TruthProfile(name="custom", dome=0.0), seed=5).stickers["key"]
    assert np.linalg.norm(st.field(above)) > np.linalg.norm(flat.field(above))
    assert pressed_disc(st).radius == st.built.radius  # the stand model is built from the layers


def test_the_density_field_keeps_the_sticker_moment_and_changes_its_pattern():
    w = _world(TruthProfile(name="custom", density=0.1), seed=7)
    st = w.stickers["key"]
    np.testing.assert_allclose(st.extra.moment, 0.0, atol=1e-9 * np.linalg.norm(st.magnets.moment))
    pts, _ = _probe(w)
    plain = _world(TruthProfile(name="custom", density=0.0), seed=7).stickers["key"].field(pts)
    change = np.linalg.norm(st.field(pts) - plain, axis=1) / np.linalg.norm(plain, axis=1)
    assert 0.002 < np.median(change) < 0.1


def test_flicker_has_its_rms_and_a_one_over_f_spectrum():
    d = _world(TruthProfile(name="custom", flicker=1.0 * UT)).drift
    t = np.arange(0, 2000.0, 0.02)
    x = d.flicker(t)[:, 0]
    assert np.sqrt(np.mean(x**2)) == pytest.approx(1.0 * UT, rel=0.3)
    f = np.fft.rfftfreq(len(t), 0.02)
    p = np.abs(np.fft.rfft(x)) ** 2
    low, high = p[(f > 0.01) & (f < 0.1)].sum(), p[(f > 1) & (f < 10)].sum()
    assert 0.33 < low / high < 3  # equal power per decade


def test_the_fingertip_warms_and_the_chip_drifts_with_it():
    d = _world(TruthProfile(name="custom", warm_up=8.0, offset_tc=0.5 * UT)).drift
    t = np.array([0.0, 3000.0])
    temp = d.temperature(t)
    assert temp[1] > temp[0]
    b, _ = d.apply(np.zeros((2, 3)), t)
    np.testing.assert_allclose(b[1] - b[0], d.offset_tc * (temp[1] - temp[0]))


def test_mains_is_at_the_grid_frequency_and_transients_decay():
    w = _world(TruthProfile(name="custom", mains=0.5 * UT, transient_rate=0.1, transient=2 * UT))
    it = w.interference
    assert min(abs(it.mains_hz - 50), abs(it.mains_hz - 60)) < 0.05
    t = np.arange(0, 1, 1e-4)
    mains = replace(it, times=np.zeros(0), peaks=np.zeros((0, 3)), decays=np.zeros(0)).field(t)
    assert np.max(np.linalg.norm(mains, axis=1)) == pytest.approx(0.5 * UT, rel=1e-3)
    assert len(it.times) > 0
    k = it.times[0]
    jump = it.field(np.array([k - 1e-6, k + 1e-6, k + 10.0 * it.decays[0]]))
    assert np.linalg.norm(jump[1] - jump[0]) == pytest.approx(np.linalg.norm(it.peaks[0]), rel=1e-3)


def test_conversion_averaging_matters_only_while_the_pad_moves():
    prof = TruthProfile(name="custom", conversion_averaging=True)
    worlds = [FastWorld(replace(SCENE, seed=3, profile=p), trial_seed=1) for p in (prof, TruthProfile())]
    c = SCENE.sticker().center
    for w in worlds:
        w.arm.move_to(c + np.array([-10 * MM, 0, 8 * MM]))
    still = [w._measure(np.array([w.clock.now()]))[0] for w in worlds]
    np.testing.assert_allclose(still[0], still[1], rtol=0, atol=1e-9)  # only the slow ambient drift
    for w in worlds:
        w.arm.move_to(c + np.array([10 * MM, 0, 8 * MM]))  # 10 mm/s over the sticker
    moving = [w._measure(np.array([w.clock.now() - 1.0]))[0] for w in worlds]
    assert np.linalg.norm(moving[0] - moving[1]) > 0.05 * UT


def test_a_neighbour_sits_beside_the_target_and_leaves_it_alone():
    w = _world(replace(TYPICAL, neighbour=1.0), seed=11)
    assert len(w.neighbours) == 1
    s = SCENE.sticker()
    d = w.neighbours[0].spec.center - s.center
    assert 30 * MM <= np.linalg.norm(d) <= 60 * MM and abs(d @ s.normal) < 1e-12
    np.testing.assert_array_equal(_parts(w)["sticker"], _parts(_world(TYPICAL, seed=11))["sticker"])


def test_profiles_by_name_in_a_scene_file_and_unknown_ones_refused():
    assert parse_scene({"profile": "hostile", "sticker": [{}]}).profile == truth_profile("hostile")
    with pytest.raises(ConfigError):
        truth_profile("gentle")
    with pytest.raises(ConfigError):
        TYPICAL.without("gravity")


def test_the_truth_is_not_the_model_the_fit_residual_rises_above_the_noise():
    """On an ideal world the model's residual is the noise; on typical rigs it is visibly above."""
    from benchmarks.truth_sources import ideal
    from magsticker.sim.population import MethodSpec, run_population

    def residual(scene):
        r = run_population(scene, MethodSpec("model"), rig_seeds=[1000, 1001, 1002], trials=1, seed=1, jobs=1)
        assert r["status_counts"]["ok"] == 3
        return np.mean([d["residual_rms_uT"] for d in r["trials_detail"]])

    noise, typical = residual(ideal(SCENE)), residual(replace(SCENE, profile=TYPICAL))
    assert typical > 1.2 * noise, (noise, typical)  # 1.53 and 2.11 uT when written
