"""Device-clock mapping: the chip's measurement instant recovered on the host clock."""

import numpy as np

from magsticker.sensors.clock_map import DeviceClockMapper


def test_jitter_removed_and_drift_followed():
    rng = np.random.default_rng(0)
    conv = 4.15e-3
    m = DeviceClockMapper(window=200)
    errs = []
    for k in range(3000):  # 30 s at 100 Hz
        t_dev = 0.01 * k  # device clock, s
        t_host_meas = 1000.0 + t_dev * (1 + 50e-6)  # host clock runs 50 ppm apart, big offset
        arrival = t_host_meas + conv + 0.0002 + rng.exponential(0.003)  # transport: 0.2 ms + jitter
        m.update(t_dev, arrival)
        if k > 200:
            errs.append(m.measured_at(t_dev, conv) - (t_host_meas + conv / 2))
    errs = np.abs(np.array(errs))
    assert np.percentile(errs, 99) < 1e-3  # the arrival stamp alone is off by 3 ms +- 3 ms
    assert np.median(errs) < 0.5e-3


def test_device_restart_resets_the_mapping():
    m = DeviceClockMapper()
    for k in range(50):
        m.update(100.0 + 0.01 * k, 5.0 + 0.01 * k + 0.005)
    m.update(0.0, 6.0)  # the device restarted: its clock is back at zero
    assert abs(m.offset - 6.0) < 1e-9
