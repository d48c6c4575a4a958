"""The compliant insertion's search: offsets in the door's plane, sized by the estimate."""

from __future__ import annotations

import numpy as np

from magsticker.robots.pose import Pose
from magsticker.sensors.base import Sample
from magsticker.tasks import insertion
from magsticker.tasks.insertion import ARM_GAP, CLEARANCE, MAX_TRIES, MIN_REACH, search_offsets


def test_the_search_starts_on_the_estimate_and_reaches_further_along_the_uncertain_axis():
    default = search_offsets(None)
    assert np.allclose(default[0], 0.0) and len(default) == MAX_TRIES
    assert all(o[1] == 0.0 for o in default)  # in the door's plane only
    assert max(np.abs(o).max() for o in default) <= MIN_REACH + 1e-12
    # a ring estimate 0.2 mm sd across and 0.4 mm sd in height: the height is searched first and further
    cov = np.diag([0.2e-3, 0.1e-3, 0.4e-3]) ** 2
    tried = search_offsets(cov, max_tries=25)
    assert np.allclose(tried[1], [0, 0, -CLEARANCE]) or np.allclose(tried[1], [0, 0, CLEARANCE])
    assert max(abs(o[2]) for o in tried) >= 1.0e-3 and max(abs(o[0]) for o in tried) <= MIN_REACH + 1e-12
    # a 0.77 mm miss in height (the keyway's clearance 0.5 mm) is within the clearance of an offset tried
    miss = np.array([0.0, 0.0, 0.77e-3])
    assert min(np.abs(miss - o).max() for o in search_offsets(cov)) < CLEARANCE


class _Line:
    """A pad that runs along -y at its commanded speed, stopped by a wall at ``wall_y`` m
    (None: no wall), and a fingertip that reads ``jolt`` T more on x while the pad is
    between ``jolt_y`` (y0, y1) m (the held peg shifting in the grasp) and at the wall."""

    def __init__(self, y0, wall_y=None, jolt_y=(1.0, 1.0), jolt=15e-6):
        self.t, self.y, self.v, self.target = 0.0, y0, 0.0, y0
        self.wall_y, self.jolt_y, self.jolt = wall_y, jolt_y, jolt

    # the arm
    def now(self):
        return self.t

    def pose(self):
        return Pose(np.array([0.0, self.y, 0.0]), np.eye(3))

    def move(self, motion, asynchronous=False):
        self.target, self.v = float(motion.target.position[1]), motion.speed
        if not asynchronous:
            while self.is_moving:
                self.read()

    @property
    def is_moving(self):
        return self.v > 0 and self.y > self.target + 1e-9  # at the wall it keeps pushing

    def stop(self):
        self.v = 0.0

    def wait(self, timeout=None):
        return True

    def _at_wall(self):
        return self.wall_y is not None and self.y <= self.wall_y + 1e-9

    # the magnetometer
    def clear(self):
        pass

    def sleep(self, dt):  # the clock
        self.t += dt

    def read(self, timeout=1.0):
        self.t += 0.01
        if self.is_moving:
            self.y = max(self.y - self.v * 0.01, self.target, self.wall_y if self.wall_y is not None else -1.0)
        shifted = self.jolt_y[1] <= self.y <= self.jolt_y[0] or self._at_wall()
        return Sample(t=self.t, field=np.array([self.jolt if shifted else 0.0, 0.0, 0.0]))


def _target(y):
    return Pose(np.array([0.0, y, 0.0]), np.eye(3))


def test_a_field_change_before_the_tip_can_reach_the_door_is_not_a_contact():
    """The held key shifts in the grasp (15 uT) in the first 5 mm of a push whose tip is
    still 7 mm from the door: with the field test armed only within ARM_GAP of the surface
    the push runs on (before, it stopped there: 'touched 32 mm short', and the search ran
    out of offsets); a change at the door itself still stops it."""
    armed_y = 0.100 + ARM_GAP  # the pad's y where the tip is ARM_GAP from the surface (at 0.100)
    line = _Line(0.110, jolt_y=(0.109, 0.105))
    assert insertion._push(line, line, _target(0.080), 0.01, armed_y=armed_y)
    assert abs(line.y - 0.080) < 1e-6
    line = _Line(0.110, jolt_y=(0.109, 0.105))
    assert not insertion._push(line, line, _target(0.080), 0.01)  # unarmed: the shift reads as a contact
    assert line.y > 0.104
    line = _Line(0.110, wall_y=0.099)
    assert not insertion._push(line, line, _target(0.080), 0.01, armed_y=armed_y)
    assert line.y < 0.100


def test_the_slide_made_up_after_contacts_is_how_far_past_the_surface_the_last_contact_was():
    """Rig 1000's four contacts before an entry, 5.0, 6.2, 7.1 and 7.7 mm past the door (the
    key sliding back in the grasp, the first push at full speed the most): the push goes on
    by the last, 7.7 mm (the drift of the contacts, scaled, gave 3.6 mm and left the tip
    20.6 mm in, short of 22)."""
    line = _Line(0.080)
    slide = insertion._make_up_slide(line, line, line, _target(0.080), [5.0e-3, 6.2e-3, 7.1e-3, 7.7e-3], 0.005, 0.0)
    assert abs(slide - 7.7e-3) < 1e-12 and abs(line.y - (0.080 - 7.7e-3)) < 1e-6
    assert insertion._make_up_slide(line, line, line, _target(0.080), [], 0.005, 0.0) == 0.0
