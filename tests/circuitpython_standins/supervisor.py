"""Stand-in for CircuitPython's `supervisor`: `ticks_ms` on the test's clock (wraps at 2**29)."""

clock = None


def ticks_ms():
    return int(clock.now() * 1000) & ((1 << 29) - 1)
