"""Stand-in for CircuitPython's `usb_cdc`: serial channels that collect what is written."""


class Serial:
    connected = True

    def __init__(self):
        self.written = bytearray()

    def write(self, buf):
        self.written += bytes(buf)
        return len(buf)


console = Serial()
data = None


def enable(*, console=True, data=False):
    globals()["data"] = Serial() if data else None


def reset(with_data):
    globals()["console"] = Serial()
    globals()["data"] = Serial() if with_data else None
