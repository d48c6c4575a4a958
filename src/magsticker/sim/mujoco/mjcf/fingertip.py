"""The magnetometer fingertip on the Franka hand's left finger.

The pad is a box on the finger's inner side, its surface flush with the stock
rubber ridges (finger y = 0), so with the stock geoms of that finger switched off
the gap between the pad and the other finger is the hand's width. Two sites:

- ``magsticker_pad``: centre of the pad surface; z the outward normal (finger -y,
  toward the other finger), x the finger's x, y toward the fingertip (finger z).
- ``magsticker_chip``: 2 mm inside the surface, centred; axes as
  ``magsticker.sensors.geometry`` puts them (x = pad x, y = -pad y, z = -pad z,
  into the finger).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from .builder import quat_from_matrix, sub

PAD_CENTRE = np.array([0.0, 0.0, 0.0445])  #: pad surface centre in the finger frame, m
PAD_HALF_SIZE = np.array([0.0085, 0.002, 0.0085])  #: m; the pad spans finger y in [0, 4 mm]
CHIP_DEPTH = 0.002  #: chip centre below the pad surface, m (the paper)
#: pad axes in the finger frame (columns): x = x_f, y = z_f, z = -y_f
PAD_IN_FINGER = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
#: chip axes in the pad frame, as sensors/geometry.py
CHIP_IN_PAD = np.diag([1.0, -1.0, -1.0])
PAD_GEOM = "magsticker_pad_geom"


def add_fingertip(root: ET.Element, prefix: str = "") -> None:
    """Add the pad, its geom and the two sites to ``{prefix}left_finger`` in ``root``.

    Args:
        root: the MJCF ``mujoco`` element (fr3.xml, or franky-sim's ``sim.scene``).
        prefix: name prefix of the robot (franky-sim: ``robot0_``).
    """
    finger = _find_body(root, f"{prefix}left_finger")
    for g in finger.findall("geom"):
        if "class" in g.attrib and g.attrib["class"].startswith("fingertip_pad_collision"):
            g.set("contype", "0")
            g.set("conaffinity", "0")
    sub(finger, "geom", name=PAD_GEOM, type="box", size=PAD_HALF_SIZE,
        pos=PAD_CENTRE + np.array([0.0, PAD_HALF_SIZE[1], 0.0]), mass="0.004",
        friction="1.0 0.01 0.0005", condim="4", rgba="0.15 0.15 0.15 1",
        contype="1", conaffinity="1", group="1")
    sub(finger, "site", name="magsticker_pad", pos=PAD_CENTRE, quat=quat_from_matrix(PAD_IN_FINGER),
        size="0.0015", rgba="0 1 0 1", group="4")
    chip_pos = PAD_CENTRE + PAD_IN_FINGER @ np.array([0.0, 0.0, -CHIP_DEPTH])
    sub(finger, "site", name="magsticker_chip", pos=chip_pos,
        quat=quat_from_matrix(PAD_IN_FINGER @ CHIP_IN_PAD), size="0.001", rgba="1 0 0 1", group="4")


def _find_body(root: ET.Element, name: str) -> ET.Element:
    for b in root.iter("body"):
        if b.get("name") == name:
            return b
    raise KeyError(f"body {name!r} not found in the MJCF tree")
