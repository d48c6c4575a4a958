"""Small helpers for writing MJCF trees, and the description of a sticker in one.

A sticker is a child body of the object it sits on, joined to it by a slide joint
along the face's inward normal. The joint's displacement is the sticker's
compression, m; its spring is the sticker's stiffness ``E * A / T`` (linear, a
first-order model of the silicone), its damping the viscous part, and its upper
limit half the thickness (the paper's limit before plastic damage; the limit
constraint stands for the silicone's incompressibility beyond it). A site on the
parent marks the uncompressed face: origin at the face centre, z the outward
normal, x the face's length axis (rect) or an arbitrary in-face axis (disc, ring).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

STICKER_YOUNGS_MODULUS = 100e3  #: Pa, Ecoflex 00-30 with NdFeB powder (the paper's figure)
STICKER_DENSITY = 2200.0  #: kg/m^3, silicone and NdFeB powder 1:1 by weight
STICKER_DAMPING_TIME = 0.02  #: s, viscous time constant (damping = stiffness * this)
STICKER_ARMATURE = 0.02  #: kg on the compression joint, keeps the stiff spring stable at 1 ms steps
MAX_COMPRESSION_FRACTION = 0.5  #: of the thickness


def fmt(*values) -> str:
    """Numbers as an MJCF attribute string."""
    flat = np.asarray(values, dtype=float).ravel()
    return " ".join(f"{v:.6g}" for v in flat)


def sub(parent: ET.Element, tag: str, **attrs) -> ET.Element:
    """A child element; numeric and sequence attributes are formatted."""
    clean = {}
    for k, v in attrs.items():
        if v is None:
            continue
        clean[k] = v if isinstance(v, str) else fmt(v)
    return ET.SubElement(parent, tag, clean)


def quat_from_matrix(r) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(np.asarray(r, float)).as_quat()
    return np.array([w, x, y, z])


def frame_quat(normal, x_axis) -> np.ndarray:
    """Quaternion (w, x, y, z) of a frame with z = ``normal`` and x = ``x_axis`` (orthogonalised)."""
    z = np.asarray(normal, float)
    z = z / np.linalg.norm(z)
    x = np.asarray(x_axis, float)
    x = x - z * (x @ z)
    x = x / np.linalg.norm(x)
    return quat_from_matrix(np.column_stack([x, np.cross(z, x), z]))


@dataclass(frozen=True)
class StickerSpec:
    """A sticker in the MJCF tree.

    Attributes:
        name: sticker name (``key``, ``drawer1``...).
        shape: ``disc``, ``ring`` or ``rect``.
        thickness: along the face normal, m (the ring's height H for the pipette).
        radius: disc radius, m (0 otherwise).
        inner_radius: ring inner radius, m.
        outer_radius: ring outer radius, m.
        length: rect length along the face x axis, m.
        width: rect width, m.
        stiffness: compression spring, N/m.
        site: name of the site marking the uncompressed face.
        body: name of the sticker body (its geoms are the sticker).
        joint: name of the compression slide joint.
        object: name of the object body it sits on.
        max_compression: upper limit of the compression joint, m.
    """

    name: str
    shape: str
    thickness: float
    stiffness: float
    site: str
    body: str
    joint: str
    object: str
    radius: float = 0.0
    inner_radius: float = 0.0
    outer_radius: float = 0.0
    length: float = 0.0
    width: float = 0.0
    max_compression: float = 0.0  #: m, the joint's upper limit


def face_area(shape: str, radius=0.0, inner_radius=0.0, outer_radius=0.0, length=0.0, width=0.0) -> float:
    """Area of the face, m^2."""
    if shape == "disc":
        return math.pi * radius**2
    if shape == "ring":
        return math.pi * (outer_radius**2 - inner_radius**2)
    return length * width


def add_sticker(parent: ET.Element, object_name: str, name: str, shape: str, face_pos, normal,
                x_axis, thickness: float, *, radius=0.0, inner_radius=0.0, outer_radius=0.0,
                length=0.0, width=0.0, contact_area: float | None = None, wall: float | None = None,
                compress_axis=(0.0, 0.0, -1.0), rgba="0.35 0.35 0.4 1", travel: float | None = None,
                stiffness: float | None = None, half_sleeve: bool = False) -> StickerSpec:
    """Attach a compressible sticker to the object body ``parent``.

    Args:
        parent: the object's body element.
        object_name: that body's name.
        name: sticker name; its site is ``sticker_<name>``.
        shape: ``disc``, ``ring`` (flat annulus) or ``rect``; a ``ring`` whose
            ``contact_area`` is given is a sleeve (the pipette's), drawn as a cylinder
            of ``outer_radius`` and height ``thickness`` around the face normal axis.
        face_pos: (3,) centre of the uncompressed face in the parent's frame, m.
        normal: (3,) outward normal of that face in the parent's frame.
        x_axis: (3,) in-face axis (rect: the length axis), parent frame.
        thickness: m.
        radius, inner_radius, outer_radius, length, width: shape sizes, m.
        contact_area: area the stiffness is computed over, m^2 (default: the face).
        wall: thickness the compression acts across, m (default ``thickness``; the
            pipette sleeve: its radial wall).
        compress_axis: (3,) direction the face moves when compressed, sticker frame
            (default -z, into the object).
        travel: the joint's upper limit, m (default ``MAX_COMPRESSION_FRACTION * wall``).
        stiffness: the joint's spring, N/m (default ``E * contact_area / wall``).
        half_sleeve: a sleeve's collision geom is only its half facing +x of the sticker
            frame (the chip's finger), a box of the wall's thickness and the contact
            area's width; the full sleeve is drawn, without contacts. So only the pad
            presses the sleeve's joint, and the far finger presses the tube.
    """
    wall = thickness if wall is None else wall
    area = contact_area if contact_area is not None else face_area(
        shape, radius, inner_radius, outer_radius, length, width)
    k = STICKER_YOUNGS_MODULUS * area / wall if stiffness is None else float(stiffness)
    limit = MAX_COMPRESSION_FRACTION * wall if travel is None else float(travel)
    site, body_name, joint = f"sticker_{name}", f"sticker_{name}_body", f"sticker_{name}_compression"
    quat = frame_quat(normal, x_axis)
    sub(parent, "site", name=site, pos=face_pos, quat=quat, size="0.002", rgba="1 0 1 0.5", group="4")
    body = sub(parent, "body", name=body_name, pos=face_pos, quat=quat)
    vol = area * thickness
    sub(body, "inertial", pos=(0, 0, -thickness / 2), mass=max(vol * STICKER_DENSITY, 1e-4),
        diaginertia="1e-7 1e-7 1e-7")
    sub(body, "joint", name=joint, type="slide", axis=compress_axis, range=(0.0, limit),
        limited="true", stiffness=k, damping=k * STICKER_DAMPING_TIME, armature=STICKER_ARMATURE,
        frictionloss="0", solreflimit="0.004 1")
    gkw = dict(rgba=rgba, friction="1.0 0.01 0.0005", condim="4", mass="0", contype="1", conaffinity="1")
    _sticker_geoms(body, body_name, shape, thickness, radius, inner_radius, outer_radius, length, width,
                   contact_area, half_sleeve, rgba, gkw)
    return StickerSpec(name, shape, thickness, k, site, body_name, joint, object_name, radius,
                       inner_radius, outer_radius, length, width, limit)


def _sticker_geoms(body: ET.Element, body_name: str, shape: str, thickness: float, radius: float,
                   inner_radius: float, outer_radius: float, length: float, width: float,
                   contact_area: float | None, half_sleeve: bool, rgba: str, gkw: dict) -> None:
    """The sticker body's collision (and, for a half sleeve, its look-only) geoms."""
    if shape == "disc":
        sub(body, "geom", name=f"{body_name}_g0", type="cylinder", size=(radius, thickness / 2),
            pos=(0, 0, -thickness / 2), **gkw)
    elif shape == "rect":
        sub(body, "geom", name=f"{body_name}_g0", type="box", size=(length / 2, width / 2, thickness / 2),
            pos=(0, 0, -thickness / 2), **gkw)
    elif contact_area is not None and half_sleeve:  # the chip-side half of a sleeve presses its joint
        half_w = contact_area / thickness / 2
        sub(body, "geom", name=f"{body_name}_g0", type="box",
            size=((outer_radius - inner_radius) / 2, half_w, thickness / 2),
            pos=((inner_radius + outer_radius) / 2, 0, -thickness / 2), **gkw)
        sub(body, "geom", name=f"{body_name}_look", type="cylinder", size=(outer_radius, thickness / 2),
            pos=(0, 0, -thickness / 2), rgba=rgba, mass="0", contype="0", conaffinity="0", group="1")
    elif contact_area is not None:  # sleeve around a tube: axis along the face normal
        sub(body, "geom", name=f"{body_name}_g0", type="cylinder", size=(outer_radius, thickness / 2),
            pos=(0, 0, -thickness / 2), **gkw)
    else:
        _ring_segments(body, body_name, inner_radius, outer_radius, thickness, gkw)


def _ring_segments(body, body_name, r_in, r_out, thickness, gkw, n=12) -> None:
    """A flat annulus as ``n`` boxes, so a key passes through its hole."""
    r_mid, half_w = (r_in + r_out) / 2, (r_out - r_in) / 2
    half_len = r_out * math.tan(math.pi / n)
    for i in range(n):
        a = 2 * math.pi * i / n
        quat = (math.cos(a / 2), 0, 0, math.sin(a / 2))
        sub(body, "geom", name=f"{body_name}_g{i}", type="box", size=(half_w, half_len, thickness / 2),
            pos=(r_mid * math.cos(a), r_mid * math.sin(a), -thickness / 2), quat=quat, **gkw)
