"""Sweeps: many sticker, sensor and plan designs, each over a population of rigs.

``spec`` reads a sweep spec (a base scene and the axes to vary), ``designs`` enumerates
its grid and seeded random designs, ``build`` makes each a scene and a method, ``run``
runs every (design, rig, trial) unit through the executor into a RunStore, ``metrics``
and ``limits`` give each design's figures, ``report`` writes ``summary.md`` and Pareto
plots, and ``design`` answers "which sticker for this object?". docs/sweeps.md.
"""
