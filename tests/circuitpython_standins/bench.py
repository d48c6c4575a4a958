"""Figures for docs/notes/2026-12-14-emulator.md (informative; run by hand):

    PYTHONPATH=src:tests python -m circuitpython_standins.bench
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import adafruit_mlx90393 as adafruit
import numpy as np

from circuitpython_standins.harness import real_time, run_firmware
from magsticker.clock import MonotonicClock, SimClock
from magsticker.sim.live.emulator import (
    CMD_EX,
    CMD_RM,
    CMD_SM,
    ST_ERROR,
    EmulatedI2CBus,
    MLX90393Emulator,
    encode_conf3,
)

FIELD = np.array([50e-6, -30e-6, 400e-6])


def firmware_rate(cfg: dict, seconds: float) -> dict:
    """Wall-clock frames per second of the real firmware loop under CPython."""
    clock = MonotonicClock()
    chip = MLX90393Emulator(lambda t: FIELD, clock=clock)
    buses = {("D2", "D0"): EmulatedI2CBus([chip])}
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        run = run_firmware(Path(d), real_time(budget=seconds), clock, buses, config=cfg)
        wall = time.perf_counter() - t0
    n = len(run.data) // 27
    t_us = np.frombuffer(run.data, dtype=np.uint8).reshape(n, 27)[:, 8:12].copy().view("<u4").ravel()
    periods = np.diff(t_us.astype(np.int64)) / 1e3
    return {"frames": n, "wall_s": wall, "rate_hz": (n - 1) / (periods.sum() / 1e3),
            "period_ms_median": float(np.median(periods)), "period_ms_p99": float(np.percentile(periods, 99)),
            "period_ms_max": float(periods.max())}


def emulator_conversion_ms(df: int, osr: int) -> float:
    """Earliest RM success after SM on a SimClock (bisection to 1 us), or the model's
    value where the combination is forbidden."""
    clock = SimClock()
    chip = MLX90393Emulator(lambda t: FIELD, clock=clock)
    chip.write(bytes([0x60, 0, 0x7C, 0]))
    chip.write(bytes([0x60, *encode_conf3(osr, df).to_bytes(2, "big"), 2 << 2]))
    if df in (0, 1) and osr in (0, 1):
        return float("nan")
    lo, hi = 0.0, 0.25
    while hi - lo > 1e-6:
        mid = (lo + hi) / 2
        t0 = clock.now()
        chip.write(bytes([CMD_EX]))
        chip.write(bytes([CMD_SM | 0xF]))
        clock.advance_to(t0 + mid)
        chip.write(bytes([CMD_RM | 0xF]))
        ok = not chip.read(1)[0] & ST_ERROR
        lo, hi = (lo, mid) if ok else (mid, hi)
    return hi * 1e3


def emulator_transactions_per_s(n: int = 5000) -> float:
    clock = SimClock()
    chip = MLX90393Emulator(lambda t: FIELD, clock=clock)
    bus = EmulatedI2CBus([chip])
    bus.try_lock()
    bus.writeto(0x0C, bytes([0x60, *encode_conf3(0, 4).to_bytes(2, "big"), 2 << 2]))
    one, nine = bytearray(1), bytearray(9)
    t0 = time.perf_counter()
    for _ in range(n):
        bus.writeto_then_readfrom(0x0C, bytes([CMD_SM | 0xF]), one)
        clock.sleep(0.005)
        bus.writeto_then_readfrom(0x0C, bytes([CMD_RM | 0xF]), nine)
    return 2 * n / (time.perf_counter() - t0)


def main():
    print("## Firmware loop under CPython against the emulator (wall clock, 3 s each)")
    for name, cfg in [("defaults, 100 Hz", {}),
                      ("defaults, rate max", {"rate_hz": "max"}),
                      ("DIG_FILT 2, OSR 0, rate max", {"rate_hz": "max", "digital_filter": 2})]:
        r = firmware_rate(cfg, 3.0)
        print(f"- {name}: {r['frames']} frames, {r['rate_hz']:.1f} frames/s (device clock), "
              f"period median {r['period_ms_median']:.3f} ms, p99 {r['period_ms_p99']:.3f} ms, "
              f"max {r['period_ms_max']:.3f} ms")
    print()
    print(f"Emulator alone: {emulator_transactions_per_s():.0f} I2C transactions/s (SM + RM pairs, SimClock)")
    print()
    print("## Conversion time, ms: emulator (measured: first successful RM after SM) vs the "
          "datasheet table as the Adafruit driver quotes it (_TCONV_LOOKUP)")
    print("| DIG_FILT | OSR 0 | OSR 1 | OSR 2 | OSR 3 |")
    print("|---|---|---|---|---|")
    worst = 0.0
    for df in range(8):
        cells = []
        for osr in range(4):
            emu, table = emulator_conversion_ms(df, osr), adafruit._TCONV_LOOKUP[df][osr]
            if np.isnan(emu):
                cells.append(f"forbidden (table {table:.2f})")
            else:
                worst = max(worst, abs(emu - table))
                cells.append(f"{emu:.3f} / {table:.2f}")
        print(f"| {df} | " + " | ".join(cells) + " |")
    print(f"\nLargest |emulator - table| over allowed combinations: {worst * 1e3:.1f} us")


if __name__ == "__main__":
    main()
