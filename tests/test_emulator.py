"""The MLX90393 emulator: byte-level behaviour, timing, noise, and the unmodified
Adafruit CircuitPython driver reading it back at every gain and resolution."""

from __future__ import annotations

import itertools
import struct

import adafruit_mlx90393 as adafruit
import numpy as np
import pytest

from magsticker.clock import SimClock
from magsticker.errors import ConfigError
from magsticker.sensors.mlx90393 import MLX90393Settings, conversion_time_ms, counts_to_temperature, raw_word_to_counts
from magsticker.sim.live.emulator import (
    CMD_EX,
    CMD_HR,
    CMD_HS,
    CMD_RM,
    CMD_RR,
    CMD_RT,
    CMD_SB,
    CMD_SM,
    CMD_WR,
    D_NO_DATA,
    ST_BURST,
    ST_ERROR,
    ST_RS,
    ST_SM,
    EmulatedI2CBus,
    MLX90393Emulator,
    decode_conf,
    encode_conf3,
)

ALL = 0xF  # zyxt: T, X, Y, Z
XYZ = 0xE
TRUE_FIELD = np.array([1.2e-3, -0.8e-3, 2.5e-3])  # T; inside the range of every gain/RES


def transact(chip, out: bytes, n: int) -> bytes:
    chip.write(out)
    return chip.read(n)


def wr(chip, reg: int, value: int) -> int:
    return transact(chip, bytes([CMD_WR, value >> 8, value & 0xFF, reg << 2]), 1)[0]


def rr(chip, reg: int) -> tuple[int, int]:
    status, value = struct.unpack(">BH", transact(chip, bytes([CMD_RR, reg << 2]), 3))
    return status, value


def configured(field=lambda t: TRUE_FIELD, dig_filt=4, osr=0, res=(0, 0, 0), gain=7, seed=3,
               clock=None):
    clock = clock or SimClock()
    chip = MLX90393Emulator(field, clock=clock, seed=seed)
    wr(chip, 0, gain << 4 | 0xC)
    wr(chip, 2, encode_conf3(osr, dig_filt, res))
    return chip, clock


# --- the unmodified Adafruit driver -------------------------------------------------------
@pytest.mark.parametrize("gain", range(8))
def test_adafruit_driver_reads_true_field_at_every_gain_and_resolution(gain):
    """Real time (the driver sleeps 1.1 x the datasheet conversion time itself)."""
    chip = MLX90393Emulator(lambda t: TRUE_FIELD, seed=gain)
    bus = EmulatedI2CBus([chip])
    sensor = adafruit.MLX90393(bus, address=0x0C, gain=gain, filt=adafruit.FILTER_2,
                               oversampling=adafruit.OSR_0)
    for res in range(4):
        sensor.resolution_x = sensor.resolution_y = sensor.resolution_z = res
        f = decode_conf(chip.registers)
        assert (f["gain_sel"], f["res_xyz"], f["dig_filt"], f["osr"]) == (gain, (res,) * 3, 2, 0)
        s = chip.settings()
        for _ in range(3):
            reading = np.array(sensor.magnetic) * 1e-6
            assert chip.last_error == "" and sensor.last_status & ST_ERROR == 0
            tol = 0.5 * s.lsb + 5 * s.noise_sd + 0.002 * np.abs(TRUE_FIELD)  # driver's rounded table
            assert np.all(np.abs(reading - TRUE_FIELD) <= tol), (gain, res, reading, TRUE_FIELD)
            raw = np.array(sensor.read_data)
            assert np.all(np.abs(raw - TRUE_FIELD / s.lsb) <= 0.5 + 5 * s.noise_sd / s.lsb)


def test_adafruit_driver_filter_oversampling_and_temperature():
    chip = MLX90393Emulator(lambda t: TRUE_FIELD, temperature_C=31.5, seed=1)
    sensor = adafruit.MLX90393(EmulatedI2CBus([chip]), filt=adafruit.FILTER_4,
                               oversampling=adafruit.OSR_1)
    sensor.filter = adafruit.FILTER_5
    sensor.oversampling = adafruit.OSR_2
    f = decode_conf(chip.registers)
    assert (f["dig_filt"], f["osr"], f["gain_sel"], f["hallconf"]) == (5, 2, 7, 0xC)
    assert np.allclose(np.array(sensor.magnetic) * 1e-6, TRUE_FIELD, atol=3e-6)
    assert sensor.temperature == pytest.approx(31.5, abs=0.05)  # via T_REF = 0xB668


def test_adafruit_driver_default_filter_7_osr_3_is_slow_but_exact():
    """The driver's own defaults: one reading takes about 200 ms; noise is lowest."""
    chip = MLX90393Emulator(lambda t: TRUE_FIELD, seed=2)
    sensor = adafruit.MLX90393(EmulatedI2CBus([chip]))
    t0 = chip.now()
    reading = np.array(sensor.magnetic) * 1e-6
    assert chip.now() - t0 >= conversion_time_ms(7, 3, 0, axes=3, temperature=False) * 1e-3
    assert np.all(np.abs(reading - TRUE_FIELD) <= [0.2e-6, 0.2e-6, 0.4e-6 + 0.3e-6] + 5 * chip.settings().noise_sd)


# --- byte level ---------------------------------------------------------------------------
def test_read_before_conversion_done_is_an_error_then_data_arrives():
    chip, clock = configured()
    assert transact(chip, bytes([CMD_SM | ALL]), 1)[0] == ST_SM | D_NO_DATA
    tconv = conversion_time_ms(4, 0) * 1e-3
    clock.sleep(0.5 * tconv)
    early = transact(chip, bytes([CMD_RM | ALL]), 9)
    assert early[0] & ST_ERROR and early[0] & ST_SM, hex(early[0])
    assert "not finished" in chip.last_error
    clock.sleep(0.5 * tconv + 1e-9)
    reply = transact(chip, bytes([CMD_RM | ALL]), 9)
    assert reply[0] == 0b11  # no mode, no error, D = 3: eight bytes follow
    t, x, y, z = struct.unpack(">4H", reply[1:])
    s = chip.settings()
    counts = raw_word_to_counts([x, y, z], s)
    assert np.all(np.abs(counts * s.lsb - TRUE_FIELD) <= 0.5 * s.lsb + 5 * s.noise_sd)
    assert counts_to_temperature(t) == pytest.approx(25.0, abs=0.03)
    again = transact(chip, bytes([CMD_RM | ALL]), 9)
    assert again[0] & ST_ERROR and "no measurement" in chip.last_error  # data read once


def test_rm_returns_only_selected_words_in_t_x_y_z_order():
    chip, clock = configured()
    chip.write(bytes([CMD_SM | ALL]))
    clock.sleep(0.01)
    full = transact(chip, bytes([CMD_RM | ALL]), 9)
    chip.write(bytes([CMD_SM | ALL]))
    clock.sleep(0.01)
    zt = transact(chip, bytes([CMD_RM | 0x9]), 5)  # z and t
    assert zt[0] & 0x3 == 1  # D = 1: four bytes
    words_full = struct.unpack(">4H", full[1:])
    words_zt = struct.unpack(">2H", zt[1:])
    assert words_zt[0] == words_full[0]  # same temperature
    assert abs(words_zt[1] - words_full[3]) < 60  # z, within noise
    assert transact(chip, bytes([CMD_RR, 0]), 5)[3:] == b"\xff\xff"  # past the reply: idle bus


def test_field_is_sampled_at_the_middle_of_the_conversion():
    ramp = lambda t: np.array([0.0, 0.0, 1e-3 * t])  # 1 mT/s
    chip, clock = configured(field=ramp, dig_filt=7, osr=3)
    clock.advance_to(2.0)
    chip.write(bytes([CMD_SM | XYZ]))
    clock.sleep(0.3)
    chip.write(bytes([CMD_RM | XYZ]))
    m = chip.last_measurement
    assert m.t_start == 2.0 and m.t_end == pytest.approx(2.0 + chip.conversion_time(XYZ))
    assert m.field[2] == pytest.approx(1e-3 * (m.t_start + m.t_end) / 2)


def test_forbidden_filter_oversampling_is_flagged_and_measures_nothing():
    chip, clock = configured(dig_filt=1, osr=1)
    status = transact(chip, bytes([CMD_SM | ALL]), 1)[0]
    assert status & ST_ERROR and not status & ST_SM
    assert "DIG_FILT=1" in chip.last_error and "OSR=1" in chip.last_error
    with pytest.raises(ConfigError):
        chip.settings()
    for df, osr in itertools.product(range(8), range(4)):
        wr(chip, 2, encode_conf3(osr, df))
        forbidden = df in (0, 1) and osr in (0, 1)
        assert bool(transact(chip, bytes([CMD_SM | ALL]), 1)[0] & ST_ERROR) == forbidden
        chip.write(bytes([CMD_EX]))


def test_registers_read_write_store_recall_reset():
    chip, _ = configured()
    assert rr(chip, 0) == (0, 0x7C)
    assert wr(chip, 4, 0x1234) == D_NO_DATA  # non-zero: the Adafruit driver polls for it
    assert wr(chip, 0x1F, 0xBEEF) == D_NO_DATA
    assert rr(chip, 4)[1] == 0x1234
    assert wr(chip, 0x24, 1) & ST_ERROR and "read-only" in chip.last_error
    assert rr(chip, 0x24)[1] == 0xB668
    assert transact(chip, bytes([CMD_WR, 1, 2]), 1)[0] & ST_ERROR  # too short
    assert transact(chip, bytes([0x70]), 1)[0] & ST_ERROR  # no such command
    assert transact(chip, bytes([CMD_RT]), 1)[0] == ST_RS | D_NO_DATA
    assert rr(chip, 4) == (0, 0)  # RT reloads the non-volatile memory; RS is cleared
    wr(chip, 4, 0x1234)
    assert transact(chip, bytes([CMD_HS]), 1)[0] == D_NO_DATA
    wr(chip, 4, 0x0)
    chip.write(bytes([CMD_HR]))
    assert rr(chip, 4)[1] == 0x1234
    chip.write(bytes([CMD_RT]))
    assert rr(chip, 4)[1] == 0x1234  # stored, so it survives a reset


def test_burst_mode_paces_by_burst_data_rate_and_refuses_sm():
    chip, clock = configured()
    wr(chip, 1, (ALL << 6) | 5)  # BURST_SEL = zyxt all, BURST_DATA_RATE 5 -> 100 ms
    assert transact(chip, bytes([CMD_SB]), 1)[0] == ST_BURST | D_NO_DATA  # zyxt 0: BURST_SEL
    assert transact(chip, bytes([CMD_SM | ALL]), 1)[0] & ST_ERROR  # EX first
    fresh = []
    for _ in range(50):  # poll every 10 ms for 0.5 s
        clock.sleep(0.010)
        fresh.append(not transact(chip, bytes([CMD_RM | ALL]), 9)[0] & ST_ERROR)
    assert sum(fresh) == 5  # one conversion per 100 ms
    starts = [m.t_start for m in chip.history]
    assert np.allclose(np.diff(starts), 0.1)
    assert transact(chip, bytes([CMD_EX]), 1)[0] == D_NO_DATA
    assert chip.mode == "idle"


def test_burst_without_rate_runs_back_to_back():
    chip, clock = configured()
    chip.write(bytes([CMD_SB | XYZ]))
    clock.sleep(1.0)
    chip.write(bytes([CMD_RM | XYZ]))
    assert chip.last_error == ""
    tconv = chip.conversion_time(XYZ)
    assert chip.last_measurement.t_start == pytest.approx(np.floor(1.0 / tconv - 1) * tconv)


def test_saturation_keeps_end_of_range_words():
    chip, clock = configured(field=lambda t: np.array([0.0, -9e-3, 9e-3]))
    chip.write(bytes([CMD_SM | XYZ]))
    clock.sleep(0.01)
    _, x, y, z = struct.unpack(">B3H", transact(chip, bytes([CMD_RM | XYZ]), 7))
    assert (y, z) == (0x8000, 0x7FFF)  # two's complement ends
    assert chip.last_measurement.saturated.tolist() == [False, True, True]


@pytest.mark.parametrize("res, offset, limit", [(2, 32768, 22000), (3, 16384, 11000)])
def test_res_2_and_3_are_unsigned_with_offsets(res, offset, limit):
    chip, clock = configured(res=(res,) * 3, field=lambda t: np.array([0.0, 1e-3, -1.0]))
    chip.write(bytes([CMD_SM | XYZ]))
    clock.sleep(0.01)
    _, x, y, z = struct.unpack(">B3H", transact(chip, bytes([CMD_RM | XYZ]), 7))
    lsb, sd = chip.settings().lsb, chip.settings().noise_sd
    assert abs(x - offset) <= 5 * sd[0] / lsb[0] + 0.5
    assert y - offset == pytest.approx(1e-3 / lsb[1], abs=5 * sd[1] / lsb[1] + 0.5)
    assert z == offset - limit


def test_conversion_time_matches_the_datasheet_table():
    table = {0: (1.27, 1.84, 3.00, 5.30), 2: (1.84, 3.00, 5.30, 9.91),
             4: (4.15, 7.60, 14.52, 28.34), 7: (25.65, 50.61, 100.53, 200.37)}
    for df, row in table.items():
        for osr, ms in enumerate(row):
            chip, clock = configured(dig_filt=df, osr=osr)
            if df in (0, 1) and osr in (0, 1):
                assert chip.conversion_time(ALL) * 1e3 == pytest.approx(ms, abs=0.011)
                continue
            assert measured_conversion_ms(chip, clock) == pytest.approx(ms, abs=0.011)


def measured_conversion_ms(chip, clock, step=1e-6) -> float:
    """Earliest time after SM at which RM succeeds, found by bisection on a SimClock."""
    lo, hi = 0.0, 0.25
    while hi - lo > step:
        mid = 0.5 * (lo + hi)
        t0 = clock.now()
        chip.write(bytes([CMD_EX]))
        chip.write(bytes([CMD_SM | ALL]))
        clock.advance_to(t0 + mid)
        ok = not transact(chip, bytes([CMD_RM | ALL]), 9)[0] & ST_ERROR
        lo, hi = (lo, mid) if ok else (mid, hi)
    return hi * 1e3


def test_noise_matches_the_model_and_the_seed_repeats():
    def run(seed):
        chip, clock = configured(seed=seed)
        out = []
        for _ in range(2000):
            chip.write(bytes([CMD_SM | XYZ]))
            clock.sleep(0.005)
            out.append(transact(chip, bytes([CMD_RM | XYZ]), 7))
        return chip, out

    chip, a = run(7)
    _, b = run(7)
    _, c = run(8)
    assert a == b and a != c
    s = chip.settings()
    counts = raw_word_to_counts(np.array([struct.unpack(">3H", r[1:]) for r in a]), s)
    sd = (counts * s.lsb).std(axis=0)
    expected = np.sqrt(s.noise_sd**2 + s.lsb**2 / 12)
    assert np.allclose(sd, expected, rtol=0.1)
    assert np.allclose((counts * s.lsb).mean(axis=0), TRUE_FIELD, atol=4 * expected / np.sqrt(2000) + 1e-9)


# --- the bus ------------------------------------------------------------------------------
def test_bus_routes_by_address_and_behaves_like_busio():
    a = MLX90393Emulator(lambda t: TRUE_FIELD, address=0x0C, clock=SimClock())
    b = MLX90393Emulator(lambda t: -TRUE_FIELD, address=0x0D, clock=SimClock())
    bus = EmulatedI2CBus([a, b])
    with pytest.raises(RuntimeError, match="lock"):
        bus.writeto(0x0C, b"\x80")
    assert bus.try_lock() and not bus.try_lock()
    assert bus.scan() == [0x0C, 0x0D]
    buf = bytearray(3)
    bus.writeto(0x0D, bytes([CMD_WR, 0, 0x42, 4 << 2]))
    bus.writeto_then_readfrom(0x0D, bytes([CMD_RR, 4 << 2]), buf)
    assert buf[1:] == b"\x00\x42" and a.registers[4] == 0
    big = bytearray(b"\x00" * 5)
    bus.readfrom_into(0x0D, big, start=1, end=4)
    assert big == bytearray(b"\x00" + bytes(buf) + b"\x00")
    with pytest.raises(OSError) as e:
        bus.writeto(0x0E, b"\x80")
    assert e.value.errno == 19
    bus.unlock()
    with pytest.raises(ConfigError, match="0x0C"):
        bus.attach(MLX90393Emulator(lambda t: TRUE_FIELD))


def test_bus_transfer_time_passes_on_the_clock():
    clock = SimClock()
    chip = MLX90393Emulator(lambda t: TRUE_FIELD, clock=clock)
    bus = EmulatedI2CBus([chip], frequency=400_000, transfer_clock=clock)
    bus.try_lock()
    bus.writeto_then_readfrom(0x0C, bytes([CMD_RM | ALL]), bytearray(9))
    assert clock.now() == pytest.approx((2 + 10) * 9 / 400_000)


def test_settings_from_registers_match_the_model():
    chip, _ = configured(dig_filt=5, osr=2, res=(1, 2, 3), gain=3)
    s = chip.settings()
    assert s == MLX90393Settings(gain_sel=3, resolution=(1, 2, 3), oversampling=2,
                                 digital_filter=5, rate_hz=1e-3)
