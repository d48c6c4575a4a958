"""magsticker: find and feel objects through soft magnetic stickers.

Layers (data flows upward): physics -> sensors, robots, world -> scan ->
localize, contact -> tasks -> bench, cli.
"""

__version__ = "0.1.0"
