"""magsticker firmware: one fingertip MLX90393 (and an optional reference chip) streamed
as protocol v1 frames (docs/protocol.md) over USB serial. Runs on CircuitPython and,
for tests, on CPython against the register-level emulator."""

VERSION = "1.1"  # 1.1: SET-SETTINGS commands from the host
