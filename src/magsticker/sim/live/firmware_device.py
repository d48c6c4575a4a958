"""Virtual fingertip sensors on a pseudo-terminal, byte for byte as a board would send.

:class:`FirmwareSensorDevice` (the default) runs our real firmware (``firmware/magsticker_fw``)
under CPython against the register-level MLX90393 emulator; :func:`model_device` is the
fallback without the firmware folder (an installed wheel): the chip model quantizes the field
with the same noise. :func:`make_device` picks one by engine name.
"""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from ...errors import ConfigError
from ...sensors.mlx90393 import MLX90393Settings
from ...sensors.protocol import REPLY_SYNC, decode_reply, decode_settings
from .device_clock import FIRMWARE_TIME, PacedClock, Stopped
from .emulator import EmulatedI2CBus, MLX90393Emulator
from .virtual import VirtualSensorDevice
from .world import LiveWorld

#: where the firmware lives in a source checkout (outside the package)
FIRMWARE_DIR = Path(__file__).resolve().parents[4] / "firmware"


def load_firmware(firmware_dir: Path | None = None):
    """The firmware's ``magsticker_fw`` package from ``firmware_dir`` (the checkout's)."""
    d = Path(firmware_dir or FIRMWARE_DIR)
    init = d / "magsticker_fw" / "__init__.py"
    name = "magsticker_fw"
    mod = sys.modules.get(name)
    if mod is not None and Path(getattr(mod, "__file__", "")).resolve() == init.resolve():
        return _firmware_parts(name)
    if not init.is_file():
        raise ConfigError(f"firmware not found: {init} does not exist (a source checkout has it); "
                          "use the chip-model sensor (--engine model) instead")
    spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(init.parent)])
    if spec is None or spec.loader is None:
        raise ConfigError(f"firmware at {init} cannot be imported as a Python package")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return _firmware_parts(name)


def _firmware_parts(name):
    import importlib

    parts = (importlib.import_module(f"{name}.config"), importlib.import_module(f"{name}.chip"),
             importlib.import_module(f"{name}.main"))
    # the board's clock: a device thread's PacedClock (the firmware reads and waits on it)
    importlib.import_module(f"{name}.ticks").time = FIRMWARE_TIME
    parts[1].time = FIRMWARE_TIME
    return parts


def firmware_config(settings: MLX90393Settings, rate_hz: float | None = None) -> dict:
    """The firmware's config.json contents for ``settings`` (validated by the firmware)."""
    rate = settings.rate_hz if rate_hz is None else rate_hz
    return {"gain_sel": settings.gain_sel, "resolution": list(settings.res_xyz),
            "oversampling": settings.oversampling, "digital_filter": settings.digital_filter,
            "hallconf": settings.hallconf, "rate_hz": float(rate), "format": "binary"}


class _PtyChannel:
    """The firmware's ``usb_cdc.data``: frames go into the device's pty, and what the host
    writes to the pty comes back through ``in_waiting`` and ``read`` (the firmware's
    commands)."""

    def __init__(self, device: FirmwareSensorDevice):
        self.device = device
        self._rx = bytearray()
        self._seq: int | None = None  # the last frame's

    def write(self, buf) -> int:
        dev = self.device
        if dev._stop.is_set():
            raise Stopped
        data = bytes(buf)
        if data[:2] == REPLY_SYNC:  # the firmware answered a command
            dev.note_reply(data)
        else:  # a frame: the ticks the firmware skipped show as a gap in seq
            seq = int.from_bytes(data[4:8], "little")
            if self._seq is not None and seq > self._seq + 1:
                dev.frames_late += seq - self._seq - 1
            self._seq = seq
        dev.queue_frame(data)
        return len(buf)

    @property
    def in_waiting(self) -> int:
        self._rx += self.device.read_host()
        return len(self._rx)

    def read(self, n: int) -> bytes:
        out = bytes(self._rx[:n])
        del self._rx[:n]
        return out


class FirmwareSensorDevice(VirtualSensorDevice):
    """The real firmware streaming an emulated MLX90393 on a pseudo-terminal.

    Args:
        world: the field source (``world.chip_field``) and the chip settings.
        rate_hz: frames per second, Hz (the scene's sensor rate if None).
        seed: seed of the chip's noise (the scene's seed if None).
        link: optional symlink to the pty (see :class:`VirtualSensorDevice`).
        firmware_dir: folder holding ``magsticker_fw`` (the checkout's ``firmware/``).

    :attr:`chip` is the emulator (its ``history`` holds every conversion). The firmware
    itself answers the host's commands; ``settings`` and ``rate_hz`` follow its replies.
    Firmware and chip run on :attr:`clock`, the board's own time on the host's timeline
    (see :class:`~magsticker.sim.live.device_clock.PacedClock`): when the host holds its
    thread back more than ``late_limit``, the board's clock jumps to the present and the
    firmware skips the ticks it missed, their seq numbers with them (:attr:`frames_late`).
    """

    @property
    def late_limit(self) -> float:
        """How late a frame may still go out, s; the board's clock follows it."""
        return self._late_limit

    @late_limit.setter
    def late_limit(self, value: float) -> None:
        self._late_limit = float(value)
        if hasattr(self, "clock"):
            self.clock.max_lag = self._late_limit

    def __init__(self, world: LiveWorld, rate_hz: float | None = None, seed: int | None = None,
                 link: str | None = None, firmware_dir: Path | None = None):
        rate = world.settings.rate_hz if rate_hz is None else float(rate_hz)
        super().__init__(lambda t: None, rate_hz=rate, settings=world.settings, link=link)
        self.world = world
        self._fw = load_firmware(firmware_dir)
        self.config = self._fw[0].validate(firmware_config(world.settings, rate), "sim sensor")
        seed = world.scene.seed if seed is None else seed
        self.clock = PacedClock(self._stop, max_lag=self.late_limit)
        self.chip = MLX90393Emulator(world.chip_field, 0x0C, clock=self.clock,
                                     temperature_C=world.temperature, seed=seed, history=1000)
        world.warm_up()  # before the stream: the first conversion must not be late

    def note_reply(self, data: bytes) -> None:
        """Keep the firmware's reply; applied settings become ``settings`` / ``rate_hz``."""
        reply = decode_reply(data)
        self.replies.append(data)
        if reply.applied:
            self.rate_hz = reply.rate_hz
            self.settings = replace(decode_settings(reply.settings_raw), rate_hz=self.rate_hz)

    def _run(self) -> None:
        _config, chip_mod, main = self._fw
        try:
            self.clock.start()
            chip = chip_mod.MLX90393(EmulatedI2CBus([self.chip]), self.config["address"], "fingertip")
            chip.configure(self.config)
            self.t0 = self.clock.now()  # the firmware's device clock starts with its stream
            main.stream(self.config, [chip], _PtyChannel(self))
        except Stopped:
            pass
        except BaseException as e:
            self.error = e


def model_device(world: LiveWorld, rate_hz: float | None = None, seed: int | None = None,
                 link: str | None = None) -> VirtualSensorDevice:
    """A chip-model virtual sensor (no firmware): the field plus the noise of the settings
    in effect (they change with the host's commands), quantized into protocol v1 frames by
    :class:`VirtualSensorDevice`."""
    s = world.settings
    rng = np.random.default_rng([world.scene.seed if seed is None else seed, 0x11FE])
    holder: dict[str, VirtualSensorDevice] = {}  # the device, once made: its source reads its clock

    def source(t_device: float):
        dev = holder["device"]
        t = dev.t0 + t_device
        return world.chip_field(t) + rng.standard_normal(3) * dev.settings.noise_sd, world.temperature

    world.warm_up()
    dev = VirtualSensorDevice(source, rate_hz=s.rate_hz if rate_hz is None else rate_hz,
                              settings=s, link=link)
    holder["device"] = dev
    return dev


ENGINES = ("firmware", "model")


def make_device(world: LiveWorld, engine: str = "firmware", **kw) -> VirtualSensorDevice:
    """The sensor device for ``engine``: 'firmware' (real firmware + emulator) or 'model'."""
    if engine == "firmware":
        return FirmwareSensorDevice(world, **kw)
    if engine == "model":
        return model_device(world, **kw)
    raise ConfigError(f"sensor engine must be one of {ENGINES}; instead received {engine!r}")
