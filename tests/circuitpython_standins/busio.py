"""Stand-in for CircuitPython's `busio`: `I2C(scl, sda)` returns the EmulatedI2CBus the
test wired to those pins (`BUSES[(scl_name, sda_name)]`)."""

BUSES = {}
opened = []  #: (scl, sda, frequency) of every I2C the firmware opened


def I2C(scl, sda, *, frequency=100000, timeout=255):
    bus = BUSES.get((scl.name, sda.name))
    if bus is None:  # what CircuitPython says when nothing is wired to the pins
        raise RuntimeError("No pull up found on SDA or SCL; check your wiring")
    opened.append((scl.name, sda.name, frequency))
    return bus
