"""Stop rules on synthetic traces with known answers."""

import numpy as np
import pytest

from magsticker.contact.rules import AllOf, AnyOf, ChangeFrom, Channel, FallBelowMax, Gradient, RiseAboveMin, Settled
from magsticker.errors import ConfigError, SaturationError
from magsticker.units import UT

T = np.arange(200) * 0.01  # 100 Hz


def bz_trace(values):
    f = np.zeros((len(values), 3))
    f[:, 2] = values
    return f


def test_rise_above_running_min_fires_on_first_sample_13ut_above_the_dip():
    # falls to a minimum of -20 uT at sample 50, then rises 1 uT per sample
    v = np.where(np.arange(200) < 50, -0.4 * np.arange(200), -20 + (np.arange(200) - 50)) * UT
    i = RiseAboveMin(12.5 * UT).evaluate(T, bz_trace(v))  # -7.5 uT at 63
    assert i == 63


def test_fall_below_max_and_change_from_baseline():
    v = np.r_[np.linspace(0, 50, 51), np.linspace(50, 0, 51)] * UT
    assert FallBelowMax(10 * UT).evaluate(T[:102], bz_trace(v)) == 61  # max held at 50 and 51
    assert ChangeFrom(30 * UT).evaluate(T[:102], bz_trace(v)) == 30
    fall = ChangeFrom(30 * UT, baseline=50 * UT, direction=-1)
    assert fall.evaluate(T[:52], bz_trace(v[50:])) == 31  # 20 uT at 51 + 30
    assert ChangeFrom(60 * UT, direction=+1).evaluate(T[:102], bz_trace(v)) is None


def test_settled_is_the_drawer_rule_and_noise_defeats_its_abs_form():
    rng = np.random.default_rng(1)
    # a push: signal falls 3 uT per sample for 100 samples, then stays (drawer closed)
    v = np.r_[300 - 3 * np.arange(100), np.zeros(100)] * UT
    # last 3 uT change at 100: mean over changes 98..107 is 0.9 uT
    assert Settled(10, 1 * UT).evaluate(T, bz_trace(v)) == 107
    noisy = v + rng.normal(0, 2 * UT, v.shape)
    assert Settled(10, 1 * UT, mode="abs").evaluate(T, bz_trace(noisy)) is None  # 2.26 uT > 1 uT
    i = Settled(10, 1 * UT, mode="net").evaluate(T, bz_trace(noisy))
    assert i is not None and 105 <= i <= 115


def test_gradient_per_sample_and_per_second():
    v = np.r_[np.zeros(100), 2 * np.arange(100)] * UT
    assert Gradient(1.5 * UT, window=5).evaluate(T, bz_trace(v)) == 103
    assert Gradient(150 * UT, window=5, per_second=True).evaluate(T, bz_trace(v)) == 103
    near_zero = Gradient(0.1 * UT, window=5, above=False, absolute=True)
    assert near_zero.evaluate(T, bz_trace(v)) == 4


def test_combinators_need_both_or_either_and_keep_each_state():
    v = np.r_[np.zeros(50), np.arange(150)] * UT  # rises 1 uT/sample from 50
    rise = RiseAboveMin(20 * UT)
    steep = Gradient(0.5 * UT, window=3)
    assert (rise & steep).evaluate(T, bz_trace(v)) == 70
    assert isinstance(rise & steep, AllOf) and isinstance(rise | steep, AnyOf)
    assert (rise | steep).evaluate(T, bz_trace(v)) == 51  # slope of 0, 0, 1
    assert (~rise).evaluate(T, bz_trace(v)) == 0
    assert (~rise & ChangeFrom(5 * UT)).evaluate(T, bz_trace(v)) == 55


def test_channels_norm_projection_and_axis():
    f = np.tile([3e-6, 4e-6, 0.0], (5, 1)) * np.arange(1, 6)[:, None]
    assert np.allclose(Channel.norm().values(f), 5e-6 * np.arange(1, 6))
    assert np.isclose(Channel.projection([1, 1, 0])(f[0]), 7e-6 / np.sqrt(2))
    assert np.isclose(Channel.axis(1)(f[1]), 8e-6)
    assert ChangeFrom(9e-6, channel=Channel.norm()).evaluate(T[:5], f) == 2


def test_saturated_sample_raises_and_changes_nothing():
    rule = RiseAboveMin(10 * UT) | Settled(3, 1 * UT)
    rule.reset()
    assert not rule.update(0.0, [0, 0, 0.0])
    with pytest.raises(SaturationError, match="saturated"):
        rule.update(0.01, [0, 0, -1.0], saturated=True)  # would set a new minimum
    with pytest.raises(SaturationError):
        rule.update(0.02, [0, 0, np.nan])
    assert rule.update(0.03, [0, 0, 10 * UT])  # minimum is still 0
    with pytest.raises(SaturationError):
        RiseAboveMin(1 * UT).evaluate([0, 1], bz_trace([0, 1.0]), saturated=[False, True])


def test_describe_in_human_units_and_bad_settings_refused():
    assert RiseAboveMin(13 * UT).describe() == "Bz rose 13 uT above its running minimum"
    assert "10 samples under 1 uT" in Settled(10, 1 * UT).describe()
    with pytest.raises(ConfigError, match="delta"):
        RiseAboveMin(-1.0)
    with pytest.raises(ConfigError, match="window"):
        Gradient(1.0, window=1)


def test_incremental_update_matches_evaluate():
    rng = np.random.default_rng(3)
    v = np.cumsum(rng.normal(0, 1, 200)) * UT
    rule = (RiseAboveMin(8 * UT) & Gradient(0.5 * UT, 4)) | FallBelowMax(12 * UT)
    i = rule.evaluate(T, bz_trace(v))
    rule.reset()
    hits = [rule.update(t, [0, 0, x]) for t, x in zip(T, v)]
    assert i is not None and hits.index(True) == i
