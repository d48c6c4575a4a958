"""Runs before USB starts: give frames a serial port of their own (usb_cdc.data), so the
console (REPL, messages) can never corrupt the binary stream."""

import usb_cdc

usb_cdc.enable(console=True, data=True)
