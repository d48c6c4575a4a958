"""Exceptions. Every message says what, where, and what is allowed."""

from __future__ import annotations


class MagstickerError(Exception):
    """Base class of every error magsticker raises on purpose."""


class SceneError(MagstickerError, ValueError):
    """A scene file is malformed: names the file, the key and what is allowed."""

    def __init__(self, file: str, key: str, message: str):
        self.file, self.key = str(file), key
        super().__init__(f"{file}: [{key}] {message}")


class ConfigError(MagstickerError, ValueError):
    """A setting is impossible (a sensor setting the chip forbids, a negative size...)."""


class SensorError(MagstickerError):
    """The magnetometer failed: disconnected, silent, or its thread died."""


class SensorTimeout(SensorError):
    """No sample arrived within the time allowed; the sensor may still come back."""


class StaleDataError(SensorError):
    """The newest sample is older than the caller allows."""


class SaturationError(SensorError):
    """The sensor saturated: a reading is not the field, so nothing may be inferred from it."""


class CalibrationError(MagstickerError):
    """A calibration file is corrupt, of the wrong version, or for other hardware."""


class UnsafeMotionError(MagstickerError):
    """A commanded move was refused by the motion limits; the arm did not move."""


class RobotError(MagstickerError):
    """The arm or gripper reported an error or could not be reached."""


class EstimateError(MagstickerError):
    """An estimate cannot be trusted; `status` is 'not_found' or 'failed'."""

    def __init__(self, status: str, reason: str):
        self.status, self.reason = status, reason
        super().__init__(f"{status}: {reason}")


class MissingExtraError(MagstickerError, ImportError):
    """An optional dependency is missing; names the pip extra that brings it."""

    def __init__(self, module: str, extra: str):
        super().__init__(
            f"{module} is not installed; install it with: pip install 'magsticker[{extra}]'"
        )
