"""Calibrations a user does once, each written as a versioned file that estimators apply.

`fingertip`: where the chip really sits in the fingertip pad (`calibrate_fingertip`).
`sticker`: one sticker's own model (`register_sticker`), kept in a `catalog` of
`registered` stickers; `touch` finds a disc's face by pressing it. `identify`: which
registered sticker an ordinary localization sees. `quiet` runs the chip at its quietest
settings meanwhile, `files` is the file format, `localizer` the one module that reads the
model localizer's API. Calibrations never see the simulation: only the ``Arm`` and
``Magnetometer`` interfaces. Why so, and the measured figures:
docs/notes/design-calibrate.md.
"""
