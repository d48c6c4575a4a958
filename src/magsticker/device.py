"""What every device (arm, gripper, magnetometer) shares: open, close, context manager."""

from __future__ import annotations

from typing import Literal, Self


class Device:
    """Use as ``with device: ...``; backends without a connection keep the no-op methods."""

    def connect(self) -> None:
        """Open the device."""

    def disconnect(self) -> None:
        """Close the device."""

    def __enter__(self) -> Self:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> Literal[False]:
        self.disconnect()
        return False
