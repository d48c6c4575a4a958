"""The ``magsticker`` command: parse, dispatch to one command module, turn errors into
one line and exit status 2.

Each command group is a module of this package with ``register(sub)``, which adds its
argparse subcommands and sets ``func``. Modules import their layers lazily inside the
command functions, so a missing optional dependency names its extra instead of breaking
``magsticker --help``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .._extras import EXTRAS
from .._version import __version__
from ..errors import MagstickerError

#: command modules, in the order ``--help`` lists them
COMMANDS = ("scene", "localize", "bench", "calibrate", "register", "identify", "characterize", "contact", "grasp",
            "demo", "sweep", "design", "sim", "stream", "record", "ros2", "doctor", "rig")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="magsticker",
                                description="Find and feel objects through soft magnetic stickers.")
    p.add_argument("--version", action="version", version=f"magsticker {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        importlib.import_module(f"{__package__}.{name}").register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; returns its exit status (2 on bad input, after a one-line reason)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as e:  # argparse: --help, --version (0) or a usage error (2)
        return int(e.code or 0)
    try:
        return int(args.func(args) or 0)
    except MagstickerError as e:
        print(f"magsticker: error: {e}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:
        root = (e.name or "").split(".")[0]
        if root not in EXTRAS:
            raise
        dist, extra = EXTRAS[root]
        print(f"magsticker: error: {dist} is not installed; install it with: "
              f"pip install 'magsticker[{extra}]'", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("magsticker: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
