"""Subcommands beyond the core (scene, localize): one module per layer, each with
``register(sub)`` adding its argparse subcommands. Modules import their layer lazily
inside the command functions, so a missing optional dependency names its extra instead
of breaking ``magsticker --help``.

To add a command: write ``commands/<name>.py`` with ``register(sub)`` and add its name
to ``MODULES``.
"""

from __future__ import annotations

import importlib

MODULES = ["bench", "calibrate", "stand", "live", "contact", "demo", "register"]


def register_all(sub) -> None:
    for name in MODULES:
        importlib.import_module(f"{__package__}.{name}").register(sub)
