"""Commands that build on the optional layers (bench, characterize, sensors, sim, demo).

Kept apart from cli.py so the core command line stays small; each command imports its
layer lazily, so a missing optional dependency names its extra instead of breaking
``magsticker --help``.
"""

from __future__ import annotations


def add_commands(sub) -> None:
    """Register the commands whose layers exist."""
