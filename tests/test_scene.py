"""Scene files: the shipped scenes parse; every kind of error names file, key and what is allowed."""

import numpy as np
import pytest

from magsticker.cli import main
from magsticker.errors import ConfigError, SceneError
from magsticker.spec.scene import load_scene, parse_scene, shipped_scenes
from magsticker.spec.sticker import StickerSpec
from magsticker.units import MM, UT


def test_shipped_scenes_parse_with_paper_values():
    names = set(shipped_scenes())
    assert {"paper-disc", "rect-drawer", "ring-lock", "ring-pipette"} <= names
    disc = load_scene("paper-disc").sticker()
    assert disc.shape == "disc" and disc.radius == pytest.approx(10 * MM) and disc.thickness == pytest.approx(2 * MM)
    rect = load_scene("rect-drawer").sticker()
    assert (rect.length, rect.width, rect.thickness) == pytest.approx((25 * MM, 8 * MM, 3 * MM))
    ring = load_scene("ring-lock").sticker()
    assert (2 * ring.inner_radius, 2 * ring.outer_radius, ring.thickness) == pytest.approx((16 * MM, 26 * MM, 1.5 * MM))
    pip = load_scene("ring-pipette").sticker()
    assert (2 * pip.inner_radius, 2 * pip.outer_radius, pip.thickness) == pytest.approx((13 * MM, 17 * MM, 14 * MM))
    assert pip.magnetization == "radial"


def test_defaults_fill_omitted_keys():
    s = parse_scene({"sticker": [{"shape": "disc"}]})
    assert s.sensor.settings.gain_sel == 7 and s.sensor.settings.digital_filter == 4
    assert s.sticker().remanence == pytest.approx(4000 * UT)
    np.testing.assert_allclose(s.ambient.field, np.array([20, -5, 45]) * UT)


def test_frames_are_right_handed_and_follow_design():
    for name in shipped_scenes():
        F = load_scene(name).sticker().frame
        np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-12)
        assert np.linalg.det(F) == pytest.approx(1.0)
    # u is base x projected on the face; for a face normal to x it is base y
    F = parse_scene({"sticker": [{"normal": [-1, 0, 0]}]}).sticker().frame
    np.testing.assert_allclose(F[:, 0], [0, 1, 0], atol=1e-12)


def test_a_radial_ring_without_its_axis_is_refused():
    ring = StickerSpec(shape="ring", magnetization="radial")
    with pytest.raises(ConfigError, match="radially magnetized ring needs axis"):
        ring.frame  # noqa: B018 - the property raises


@pytest.mark.parametrize("data, key, words", [
    ({"sticker": [{"shape": "triangle"}]}, "sticker[0].shape", "must be one of"),
    ({"sticker": [{"radius_mm": -1.0}]}, "sticker[0].radius_mm", "must be > 0"),
    ({"sticker": [{"normal": [0, 0, 0]}]}, "sticker[0].normal", "non-zero"),
    ({"sticker": [{"shape": "ring", "inner_radius_mm": 14, "outer_radius_mm": 13}]},
     "sticker[0].inner_radius_mm", "smaller than outer_radius_mm"),
    ({"sticker": [{"colour": "red"}]}, "sticker[0]", "unknown key(s): colour"),
    ({"sensor": {"digital_filter": 0, "oversampling": 0}}, "sensor", "not allowed at HALLCONF 0xC"),
    ({"sensor": {"gain_sel": 9}}, "sensor.gain_sel", "must be <= 7"),
    ({"sensor": {"rate_hz": 1000, "digital_filter": 7}}, "sensor", "faster than one conversion"),
    ({"arm": {"speed_mm_s": "fast"}}, "arm.speed_mm_s", "must be a number"),
    ({"start": {"mode": "sometimes"}}, "start.mode", "must be one of"),
    ({"seed": 1.5}, "seed", "must be an integer"),
    ({"ambient": {"field_uT": [1, 2]}}, "ambient.field_uT", "list of 3 numbers"),
    ({"sticker": [{"center_mm": None}]}, "sticker[0].center_mm", "list of 3 numbers"),
    ({"flavour": 1}, "scene", "unknown key(s): flavour"),
])
def test_bad_scenes_say_file_key_and_what_is_allowed(data, key, words):
    with pytest.raises(SceneError) as e:
        parse_scene(data, "my.toml")
    msg = str(e.value)
    assert msg.startswith("my.toml: [" + key + "]"), msg
    assert words in msg


def test_malformed_toml_and_missing_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ConfigError, match=r"bad.toml: not valid TOML: .*line 1"):
        load_scene(bad)
    with pytest.raises(SceneError, match="cannot be read"):
        load_scene(tmp_path / "missing.toml")


def test_scene_check_command(tmp_path, capsys):
    assert main(["scene", "check", "paper-disc"]) == 0
    out = capsys.readouterr().out
    assert "disc R 10 mm" in out and "GAIN_SEL=7" in out
    bad = tmp_path / "bad.toml"
    bad.write_text('[[sticker]]\nshape = "disc"\nthickness_mm = 0\n')
    assert main(["scene", "check", str(bad)]) == 2
    assert "[sticker[0].thickness_mm] must be > 0" in capsys.readouterr().err


def test_arm_settle_offset_parses_defaults_to_zero_and_is_bounded():
    np.testing.assert_allclose(parse_scene({"sticker": [{}]}).arm.settle_offset, 0.0)
    s = parse_scene({"sticker": [{}], "arm": {"settle_offset_mm": [0, 0.5, -0.2]}})
    np.testing.assert_allclose(s.arm.settle_offset, np.array([0, 0.5, -0.2]) * MM)
    with pytest.raises(SceneError, match="settle_offset_mm"):
        parse_scene({"sticker": [{}], "arm": {"settle_offset_mm": [0, 9, 0]}})
