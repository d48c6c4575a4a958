"""Stand-ins for the CircuitPython modules the firmware imports (board, busio, usb_cdc,
supervisor, time), backed by the MLX90393 emulator. Used only by tests: `harness`
puts this folder first on sys.path and runs the real firmware/code.py."""
