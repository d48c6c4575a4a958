"""Stand-in for CircuitPython's `board` (pins of an Adafruit Trinket M0)."""


class Pin:
    def __init__(self, name):
        self.name = name

    def __repr__(self):
        return "board." + self.name


D0, D1, D2, D3, D4 = (Pin("D%d" % i) for i in range(5))
SDA, SCL = D0, D2  # the Trinket M0's I2C pins
A0, A1, A2, A3, A4 = (Pin("A%d" % i) for i in range(5))


def I2C():
    import busio
    return busio.I2C(SCL, SDA)
