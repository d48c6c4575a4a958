"""Run the real firmware/code.py under CPython against emulated MLX90393 chips."""

from __future__ import annotations

import contextlib
import io
import runpy
import sys
import types
from dataclasses import dataclass
from pathlib import Path

STANDINS = Path(__file__).resolve().parent
FIRMWARE = STANDINS.parents[1] / "firmware"
_SHADOWED = ("time", "board", "busio", "usb_cdc", "supervisor")


class FirmwareStopped(Exception):
    """Raised by the stand-in `time.sleep` when the run's time budget is spent."""


def sim_time(clock, budget: float | None = None, long_ints: bool = True) -> types.ModuleType:
    """A `time` module on ``clock``; ``long_ints=False`` leaves out monotonic_ns, as on a
    Trinket M0. Sleeping past ``budget`` s raises FirmwareStopped."""
    m = types.ModuleType("time")

    def sleep(seconds):
        clock.sleep(seconds)
        if budget is not None and clock.now() > budget:
            raise FirmwareStopped(f"time budget of {budget} s spent")

    m.sleep, m.monotonic = sleep, clock.now
    if long_ints:
        m.monotonic_ns = lambda: int(round(clock.now() * 1e9))
    return m


def real_time(budget: float | None = None) -> types.ModuleType:
    """The real clock, with the same budget rule (for wall-time rate measurements)."""
    import time as _t

    m = types.ModuleType("time")
    t_end = None if budget is None else _t.monotonic() + budget

    def sleep(seconds):
        _t.sleep(seconds)
        if t_end is not None and _t.monotonic() > t_end:
            raise FirmwareStopped(f"time budget of {budget} s spent")

    m.sleep, m.monotonic, m.monotonic_ns = sleep, _t.monotonic, _t.monotonic_ns
    return m


@dataclass
class Run:
    data: bytes | None      #: bytes on usb_cdc.data (None: no data channel)
    console: bytes          #: bytes written to usb_cdc.console
    printed: str            #: what print() wrote
    stopped: bool           #: True if the time budget ended it (else it returned)
    opened: list            #: I2C buses opened: (scl, sda, frequency)
    channel: object = None  #: the usb_cdc.Serial frames went to (its reads, write times)


@contextlib.contextmanager
def circuitpython(time_module, clock, buses: dict, data_channel: bool = True):
    saved_modules = {k: v for k, v in sys.modules.items()
                     if k in _SHADOWED or k.startswith("magsticker_fw")}
    saved_path = list(sys.path)
    for k in saved_modules:
        del sys.modules[k]
    sys.path[:0] = [str(STANDINS), str(FIRMWARE)]
    sys.modules["time"] = time_module
    try:
        import busio
        import supervisor
        import usb_cdc

        busio.BUSES.clear()
        busio.BUSES.update(buses)
        busio.opened.clear()
        supervisor.clock = clock
        usb_cdc.clock = clock
        usb_cdc.reset(data_channel)
        yield types.SimpleNamespace(busio=busio, usb_cdc=usb_cdc)
    finally:
        for k in [k for k in sys.modules if k in _SHADOWED or k.startswith("magsticker_fw")]:
            del sys.modules[k]
        sys.modules.update(saved_modules)
        sys.path[:] = saved_path


def run_firmware(workdir: Path, time_module, clock=None, buses=None, config: dict | str | None = None,
                 data_channel: bool = True, host=()) -> Run:
    """Run firmware/code.py with ``config`` (dict -> config.json, str -> raw file text,
    None -> no file) in ``workdir``; ``buses`` maps (scl, sda) pin names to buses;
    ``host``: (time s, bytes) the host sends on the frames' channel."""
    import json
    import os

    path = Path(workdir) / "config.json"
    if config is not None:
        path.write_text(config if isinstance(config, str) else json.dumps(config))
    out = io.StringIO()
    stopped = False
    cwd = os.getcwd()
    with circuitpython(time_module, clock, buses or {}, data_channel) as cp:
        channel = cp.usb_cdc.data if data_channel else cp.usb_cdc.console
        for at, payload in host:
            channel.send(payload, at)
        os.chdir(workdir)
        try:
            with contextlib.redirect_stdout(out):
                runpy.run_path(str(FIRMWARE / "code.py"), run_name="__main__")
        except FirmwareStopped:
            stopped = True
        finally:
            os.chdir(cwd)
        data = None if cp.usb_cdc.data is None else bytes(cp.usb_cdc.data.written)
        return Run(data, bytes(cp.usb_cdc.console.written), out.getvalue(), stopped,
                   list(cp.busio.opened), channel)
