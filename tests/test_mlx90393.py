"""The MLX90393 model: the datasheet's LSB and timing tables, forbidden settings,
quantization and visible saturation."""

import numpy as np
import pytest

from magsticker.errors import ConfigError
from magsticker.sensors.mlx90393 import (
    MLX90393Settings,
    conversion_time_ms,
    counts_to_raw_word,
    counts_to_temperature,
    quantize,
    raw_word_to_counts,
    temperature_to_counts,
)
from magsticker.units import UT

DATASHEET_TCONV = {0: [1.27, 1.84, 3.00, 5.30], 2: [1.84, 3.00, 5.30, 9.91],
                   4: [4.15, 7.60, 14.52, 28.34], 7: [25.65, 50.61, 100.53, 200.37]}


@pytest.mark.parametrize("df", sorted(DATASHEET_TCONV))
def test_conversion_time_matches_datasheet_table(df):
    for osr, t in enumerate(DATASHEET_TCONV[df]):
        assert conversion_time_ms(df, osr) == pytest.approx(t, abs=0.015)


def test_lsb_table_and_resolution_doubling():
    s = MLX90393Settings(gain_sel=7)
    np.testing.assert_allclose(s.lsb / UT, [0.150, 0.150, 0.242])
    s0 = MLX90393Settings(gain_sel=0, resolution=1, digital_filter=2)
    np.testing.assert_allclose(s0.lsb / UT, [1.502, 1.502, 2.420])
    # the paper's settings saturate at about +-4.9 mT XY and +-7.9 mT Z
    np.testing.assert_allclose(s.field_range / 1e-3, [4.915, 4.915, 7.930], rtol=1e-3)


@pytest.mark.parametrize("kw, words", [
    (dict(digital_filter=0, oversampling=0), "not allowed"),
    (dict(digital_filter=1, oversampling=1), "not allowed"),
    (dict(gain_sel=8), "GAIN_SEL"),
    (dict(resolution=4), "RES_XYZ"),
    (dict(resolution=(1, 2)), "RES_XYZ"),
    (dict(resolution=(1, 1, 1, 1)), "RES_XYZ"),
    (dict(hallconf=0x0), "HALLCONF"),
    (dict(digital_filter=7, oversampling=3, rate_hz=10), "faster than one conversion"),
])
def test_forbidden_settings_are_refused(kw, words):
    with pytest.raises(ConfigError, match=words):
        MLX90393Settings(**kw)


def test_quantization_and_saturation_flag():
    s = MLX90393Settings()
    b = np.array([[1.0 * UT, -2.0 * UT, 3.0 * UT], [10e-3, 0.0, 0.0], [0.0, 0.0, -9e-3]])
    counts, sat = quantize(b, s)
    np.testing.assert_array_equal(counts[0], np.round(b[0] / s.lsb))
    assert not sat[0].any()
    assert sat[1, 0] and not sat[1, 1:].any()  # flagged, never silently clipped
    assert sat[2, 2]
    assert counts[1, 0] == 32767


@pytest.mark.parametrize("res", [0, 1, 2, 3])
def test_raw_words_round_trip_with_res_offsets(res):
    s = MLX90393Settings(resolution=res)
    lo, hi = s.count_range
    c = np.array([[lo[0], 0, hi[2]], [-5, 7, 1]])
    np.testing.assert_array_equal(raw_word_to_counts(counts_to_raw_word(c, s), s), c)


def test_temperature_channel():
    assert counts_to_temperature(46244) == pytest.approx(25.0)
    assert counts_to_temperature(temperature_to_counts(40.0)) == pytest.approx(40.0, abs=0.02)
