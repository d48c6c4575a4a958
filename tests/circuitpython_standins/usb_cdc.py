"""Stand-in for CircuitPython's `usb_cdc`: serial channels that collect what is written
and deliver what the test sends, when the test's clock says it has arrived."""

clock = None  #: the run's clock (set by the harness); host bytes arrive on it


class Serial:
    connected = True

    def __init__(self):
        self.written = bytearray()
        self._incoming = []    # (arrival time s, bytes), in arrival order
        self._arrived = bytearray()
        self.reads = []        #: (time s, bytes) of every read the firmware made
        self.written_at = []   #: (time s, offset in ``written``) of every write

    def write(self, buf):
        self.written_at.append((clock.now() if clock else 0.0, len(self.written)))
        self.written += bytes(buf)
        return len(buf)

    def send(self, data, at=0.0):
        """The host writes ``data``; it arrives at time ``at`` s on the run's clock."""
        self._incoming.append((at, bytes(data)))
        self._incoming.sort(key=lambda x: x[0])

    def _arrive(self):
        now = clock.now() if clock else float("inf")
        while self._incoming and self._incoming[0][0] <= now:
            self._arrived += self._incoming.pop(0)[1]

    @property
    def in_waiting(self):
        self._arrive()
        return len(self._arrived)

    def read(self, n=None):
        """Like CircuitPython's read(n), which waits until n bytes came: a read of more than
        has arrived would block the measurement loop, so it fails the test here."""
        self._arrive()
        if n is None or n > len(self._arrived):
            raise AssertionError("usb_cdc read(%r) with %d bytes waiting would block"
                                 % (n, len(self._arrived)))
        out = bytes(self._arrived[:n])
        del self._arrived[:n]
        self.reads.append((clock.now() if clock else 0.0, out))
        return out


console = Serial()
data = None


def enable(*, console=True, data=False):
    globals()["data"] = Serial() if data else None


def reset(with_data):
    globals()["console"] = Serial()
    globals()["data"] = Serial() if with_data else None
