"""A real rig, checked before it is trusted: the doctor's checks of the sensor and the arm.

Everything here reads a rig only through the ``Magnetometer`` and ``Arm`` interfaces, so
the same checks run on hardware and on ``magsticker sim serve``.
"""
