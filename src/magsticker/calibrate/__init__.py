"""Calibrations a user does once: the fingertip (where the chip really sits) and, later,
each sticker's own model. Each writes a versioned file that estimators apply."""
