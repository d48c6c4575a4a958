"""magsticker firmware entry point (CircuitPython runs this file at boot).

Copy this folder's code.py, boot.py, magsticker_fw/ and optionally config.json to the
CIRCUITPY drive. See README.md.
"""

import time

from magsticker_fw import main
from magsticker_fw.chip import ChipError
from magsticker_fw.config import ConfigError

try:
    main.run("config.json")
except (ConfigError, ChipError, RuntimeError) as e:  # RuntimeError: busio finds no pull-ups
    # Nothing is streamed; repeat the reason on the console so a late terminal sees it.
    while True:
        print("magsticker-fw error:", e)
        time.sleep(2)
