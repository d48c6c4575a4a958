"""The paper's objects as MJCF bodies, each with its sticker(s).

Objects stand far enough apart that the open hand (about 200 mm across its
fingers' axis) reaches each without touching the next. Positions are in the robot
base frame, m; the table top is the plane z = 0 and
its left edge the line y = ``TABLE_EDGE_Y``. Every builder takes the worldbody and a
random generator and a dict it fills with initial joint positions (joint name to m or
rad), and returns the `StickerSpec` of its stickers.

Deformable objects are modelled as a core with spring-loaded walls: the squeeze and
ketchup bottles have two walls on slide joints across their local y axis (their
squeeze axis, world y as placed), softer than the sticker on them.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np

from .builder import StickerSpec, add_sticker, sub

TABLE_EDGE_Y = 0.25  #: the table's left edge, m (the key lies across it)
TABLE_X = (0.15, 0.85)  #: m
TABLE_Y_MIN = -0.45  #: m
TABLE_THICKNESS = 0.04  #: m
FLOOR_Z = -0.75  #: m, the floor under the table
TABLE_FRICTION = 0.35

KEY_BLADE = (0.008, 0.050, 0.002)  #: width, length, thickness of the blade, m
KEYWAY_CLEARANCE = 0.0005  #: m per side between the key blade and the keyway
#: keyhole centre on the door's front face (facing +y), m: 0.25 m above the table, so the hand
#: pointing at the door (its housing reaches 104 mm each side of the fingers' centre line along
#: the closing axis, here vertical) clears the table and the key while it localizes the ring
LOCK_CENTRE = np.array([0.45, 0.13, 0.25])
#: half width (x) and height (z) of the slotted panel round the keyhole, m (clears the pipette and ketchup)
LOCK_PANEL = (0.065, 0.025)
DOOR_THICKNESS = 0.02  #: m
PLUG_HALF = 0.0065  #: m, half side of the door's square bore that holds the turning plug
PLUG_BEHIND = 0.025  #: m, how far the plug (and its keyway) reaches behind the door
TOOLBOX_CENTRE = (0.68, -0.26)  #: x, y of the toolbox's bottom centre, m
DRAWER_OPEN_RANGE = (0.03, 0.06)  #: m, how far each drawer starts open (uniform)
DRAWER_MASS_RANGE = (0.1, 1.0)  #: kg, each drawer's load (uniform)
#: the light toolbox (``toolbox_light``), a desktop organiser of thin plastic, kg: its bottom,
#: each other panel, and each drawer's load (uniform); 0.62 to 0.93 kg in all over 20 worlds
LIGHT_BOTTOM_MASS, LIGHT_PANEL_MASS, LIGHT_LOAD_RANGE = 0.15, 0.02, (0.02, 0.2)
DRAWER_FRICTION = 0.3  #: runner friction coefficient (frictionloss = mu * m * g + 0.3 N)


def add_table(wb: ET.Element, rng, init: dict) -> list[StickerSpec]:
    """The table (static, top at z = 0) and a floor below it."""
    sub(wb, "geom", name="floor", type="plane", size="3 3 0.1", pos=(0, 0, FLOOR_Z), rgba="0.3 0.3 0.3 1")
    x0, x1 = TABLE_X
    size = ((x1 - x0) / 2, (TABLE_EDGE_Y - TABLE_Y_MIN) / 2, TABLE_THICKNESS / 2)
    centre = ((x0 + x1) / 2, (TABLE_EDGE_Y + TABLE_Y_MIN) / 2, -TABLE_THICKNESS / 2)
    body = sub(wb, "body", name="table", pos=centre)
    sub(body, "geom", name="table_top", type="box", size=size, rgba="0.6 0.45 0.3 1",
        friction=(TABLE_FRICTION, 0.005, 0.0001))
    return []


def add_key(wb: ET.Element, rng, init: dict) -> list[StickerSpec]:
    """A metal key lying across the table edge, its bow (with the disc sticker) overhanging.

    Origin on the table edge line; the blade lies on the table along -y, the bow
    overhangs along +y, so the lower finger can pass under the sticker. The bow is 2.3 mm
    thick and the disc (T 2 mm) sits on it: gripped at 20 N the disc compresses to its
    1.3 mm (the limit is soft) and the blade's mid-plane lies 4.0 mm from the chip (measured),
    the paper's offset.
    """
    w, length, t = KEY_BLADE
    body = sub(wb, "body", name="key", pos=(0.40, TABLE_EDGE_Y, 0.0))
    sub(body, "freejoint", name="key_free")
    sub(body, "geom", name="key_blade", type="box", size=(w / 2, length / 2, t / 2),
        pos=(0, -length / 2, t / 2), density="7800", rgba="0.8 0.75 0.5 1", friction="0.5 0.005 0.0001")
    bow_half = (0.015, 0.016, 0.00115)  # 2.3 mm: the grasped blade mid-plane 4.0 mm from the chip
    sub(body, "geom", name="key_bow", type="box", size=bow_half, pos=(0, bow_half[1] - 0.002, bow_half[2]),
        density="1200", rgba="0.2 0.3 0.7 1", friction="0.6 0.005 0.0001")
    face = (0.0, 0.018, 2 * bow_half[2] + 0.002)
    return [add_sticker(body, "key", "key", "disc", face, (0, 0, 1), (1, 0, 0), 0.002, radius=0.010)]


def add_lock(wb: ET.Element, rng, init: dict) -> list[StickerSpec]:
    """A vertical door panel on the table facing +y (the table's edge, where the key lies),
    with a keyway and a ring sticker (ID 16, OD 26, T 1.5 mm, the paper's) around it.

    The keyway is a horizontal slot, blade width + 2 * ``KEYWAY_CLEARANCE`` along x and
    blade thickness + 2 * ``KEYWAY_CLEARANCE`` along z, cut through the plug (the lock's
    cylinder), which fills a square bore of the door (half side ``PLUG_HALF``, wider than
    the turning blade's 4.1 mm radius) from the door's front face to 25 mm behind it and
    turns on a hinge about y. The key, gripped pad-down with the hand pointing -y, enters
    it along -y and turns it. (Before, the slot was cut through the door itself, which held
    the blade against any turn: the plug could not move and the key was pried out of the
    fingers.)
    """
    c = LOCK_CENTRE
    # the door body's frame: x = world -y (into the door), y = world x, z = world z
    door = sub(wb, "body", name="lock", pos=(c[0], c[1] - DOOR_THICKNESS / 2, c[2]), quat=(0.7071068, 0, 0, -0.7071068))
    slot = (KEY_BLADE[0] / 2 + KEYWAY_CLEARANCE, KEY_BLADE[2] / 2 + KEYWAY_CLEARANCE)
    hw, hh = LOCK_PANEL
    _slotted_plate(door, "lock_door", DOOR_THICKNESS / 2, (hw, hh), (PLUG_HALF, PLUG_HALF), "0.85 0.85 0.8 1")
    # a leg down to the table; nothing above the panel, so the hand (its housing 200 mm
    # along the fingers' axis, here the door's normal) clears the door while scanning
    leg = (c[2] - hh) / 2
    sub(door, "geom", name="lock_door_leg", type="box", size=(DOOR_THICKNESS / 2, hw, leg), pos=(0, 0, -hh - leg),
        rgba="0.85 0.85 0.8 1")
    depth = DOOR_THICKNESS + PLUG_BEHIND  # the plug's length, front face flush with the door's
    plug = sub(door, "body", name="lock_plug", pos=(-DOOR_THICKNESS / 2 + depth / 2, 0, 0))
    # the plug turns anticlockwise as the robot sees it (about world +y, the door's -x), the
    # way the arm can roll its hand from the insertion pose (its last joint has about 45
    # degrees left the other way); it stops after half a turn, unlocked
    sub(plug, "joint", name="lock_plug_turn", type="hinge", axis="-1 0 0", range=(0.0, math.pi),
        frictionloss="0.05", damping="0.01")
    inner = PLUG_HALF - 0.0001  # in the bore (door-plug contacts are excluded: a child of a static parent)
    _slotted_plate(plug, "lock_plug", depth / 2, (inner, inner), slot, "0.7 0.6 0.2 1", mass=0.05)
    sub(plug, "geom", name="lock_plug_back", type="box", size=(0.002, inner, inner), pos=(depth / 2 + 0.002, 0, 0),
        mass="0.01", rgba="0.7 0.6 0.2 1")
    face = (-DOOR_THICKNESS / 2 - 0.0015, 0, 0)
    return [add_sticker(door, "lock", "lock", "ring", face, (-1, 0, 0), (0, 1, 0), 0.0015,
                        inner_radius=0.008, outer_radius=0.013)]


def _slotted_plate(body, name, half_x, half_yz, slot, rgba, mass=None) -> None:
    """Four boxes around a centred slot of half sizes ``slot`` (y, z), m."""
    hy, hz = half_yz
    sy, sz = slot
    parts = [((half_x, (hy - sy) / 2, hz), (0, (hy + sy) / 2, 0)),
             ((half_x, (hy - sy) / 2, hz), (0, -(hy + sy) / 2, 0)),
             ((half_x, sy, (hz - sz) / 2), (0, 0, (hz + sz) / 2)),
             ((half_x, sy, (hz - sz) / 2), (0, 0, -(hz + sz) / 2))]
    for i, (size, pos) in enumerate(parts):
        sub(body, "geom", name=f"{name}_{i}", type="box", size=size, pos=pos, rgba=rgba,
            mass=None if mass is None else mass / 4)


def add_glass_bottle(wb: ET.Element, rng, init: dict) -> list[StickerSpec]:
    """A rigid glass bottle (0.3 kg), a disc sticker on its -y side 25 mm below its shoulder."""
    r, h = 0.030, 0.12
    body = sub(wb, "body", name="glass_bottle", pos=(0.42, -0.02, 0.0))
    sub(body, "freejoint", name="glass_bottle_free")
    glass = dict(rgba="0.7 0.9 0.9 0.5", friction="0.6 0.005 0.0001", condim="4")
    sub(body, "geom", name="glass_bottle_body", type="cylinder", size=(r, h / 2), pos=(0, 0, h / 2),
        mass="0.26", **glass)
    sub(body, "geom", name="glass_bottle_neck", type="cylinder", size=(0.012, 0.005), pos=(0, 0, h + 0.005),
        mass="0.04", **glass)
    face = (0, -r - 0.002, h - 0.025)  # high enough that the palm clears the neck
    return [add_sticker(body, "glass_bottle", "glass_bottle", "disc", face, (0, -1, 0), (1, 0, 0), 0.002,
                        radius=0.010)]


def add_squeeze_bottle(wb: ET.Element, rng, init: dict) -> list[StickerSpec]:
    """A soft squeeze bottle: walls on springs of 2.5 N/mm each, softer than its sticker."""
    return _soft_bottle(wb, "squeeze_bottle", (0.30, -0.12), radius=0.032, height=0.15, mass=0.12,
                        wall_stiffness=2500.0, friction=0.8, rgba="0.9 0.9 0.95 1")


def add_ketchup(wb: ET.Element, rng, init: dict) -> list[StickerSpec]:
    """A ketchup bottle: heavier, a little stiffer and more slippery than the squeeze bottle."""
    return _soft_bottle(wb, "ketchup", (0.55, 0.05), radius=0.030, height=0.17, mass=0.45,
                        wall_stiffness=4000.0, friction=0.35, rgba="0.8 0.1 0.1 1")


def _soft_bottle(wb, name, xy, radius, height, mass, wall_stiffness, friction, rgba) -> list[StickerSpec]:
    """A core cylinder and two walls on slide joints along local y (the squeeze axis)."""
    squeeze = 0.6 * radius  # travel of each wall, m
    body = sub(wb, "body", name=name, pos=(xy[0], xy[1], 0.0))
    sub(body, "freejoint", name=f"{name}_free")
    fr = (friction, 0.005, 0.0001)
    sub(body, "geom", name=f"{name}_core", type="cylinder", size=(radius - squeeze - 0.002, height / 2),
        pos=(0, 0, height / 2), mass=mass * 0.9, rgba=rgba, friction=fr)
    sub(body, "geom", name=f"{name}_base", type="cylinder", size=(radius, 0.003), pos=(0, 0, 0.003),
        mass=mass * 0.04, rgba=rgba, friction=fr)
    specs = []
    for side, sign in (("minus", -1.0), ("plus", 1.0)):
        wall = sub(body, "body", name=f"{name}_wall_{side}", pos=(0, sign * (radius - 0.0015), height / 2 + 0.004))
        sub(wall, "joint", name=f"{name}_wall_{side}_squeeze", type="slide", axis=(0, -sign, 0),
            range=(0.0, squeeze), stiffness=wall_stiffness, damping=wall_stiffness * 0.01, armature="0.02")
        sub(wall, "geom", name=f"{name}_wall_{side}_g", type="box", size=(0.7 * radius, 0.0015, height / 2 - 0.006),
            mass=mass * 0.03, rgba=rgba, friction=fr, condim="4")
        if sign < 0:
            face = (0, -0.0015 - 0.002, height / 2 - 0.025)  # near the top, so the palm clears it
            specs.append(add_sticker(wall, f"{name}_wall_{side}", name, "disc", face,
                                     (0, -1, 0), (1, 0, 0), 0.002, radius=0.010))
    return specs


def add_toolbox(wb: ET.Element, rng, init: dict, light: bool = False) -> list[StickerSpec]:
    """A toolbox sliding on the table; three drawers opening toward the robot (-x).

    Each drawer has a random load and runner friction, starts open by a random amount,
    and has a rect sticker on the rail above it (on the box, not the drawer). ``light``:
    the thin plastic one (``LIGHT_*_MASS``, ``LIGHT_LOAD_RANGE``; the same shape, names and draws).
    """
    hx, hy, wall = 0.08, 0.11, 0.006
    body = sub(wb, "body", name="toolbox", pos=(TOOLBOX_CENTRE[0], TOOLBOX_CENTRE[1], 0.0))
    sub(body, "freejoint", name="toolbox_free")
    panel, bottom = (LIGHT_PANEL_MASS, LIGHT_BOTTOM_MASS) if light else (0.05, 0.5)
    shell = dict(rgba="0.2 0.4 0.8 1", mass=f"{panel:g}", friction=(TABLE_FRICTION, 0.005, 0.0001))
    top = 0.204
    sub(body, "geom", name="toolbox_bottom", type="box", size=(hx, hy, wall / 2), pos=(0, 0, wall / 2),
        **{**shell, "mass": f"{bottom:g}"})
    sub(body, "geom", name="toolbox_top", type="box", size=(hx, hy, wall / 2), pos=(0, 0, top - wall / 2), **shell)
    for side, y in (("left", hy - wall / 2), ("right", -hy + wall / 2)):
        sub(body, "geom", name=f"toolbox_{side}", type="box", size=(hx, wall / 2, top / 2), pos=(0, y, top / 2),
            **shell)
    sub(body, "geom", name="toolbox_back", type="box", size=(wall / 2, hy, top / 2), pos=(hx - wall / 2, 0, top / 2),
        **shell)
    specs = []
    for i in range(3):
        z0 = wall + i * 0.064  # bottom of bay i
        specs.append(_drawer(body, i + 1, hx, hy - wall, z0, rng, shell, init,
                             LIGHT_LOAD_RANGE if light else DRAWER_MASS_RANGE))
    return specs


def add_light_toolbox(wb: ET.Element, rng, init: dict) -> list[StickerSpec]:
    """`add_toolbox` with ``light``: a box the arm's own force estimate can hardly feel."""
    return add_toolbox(wb, rng, init, light=True)


def _drawer(box, i, hx, inner_hy, z0, rng, shell, init, loads) -> StickerSpec:
    """Drawer ``i`` in the bay from ``z0`` (50 mm opening, then a 14 mm rail with its sticker),
    its load uniform in ``loads`` kg."""
    opening, rail = 0.050, 0.014
    mass = float(rng.uniform(*loads))
    open_by = float(rng.uniform(*DRAWER_OPEN_RANGE))
    zc = z0 + opening / 2
    sub(box, "geom", name=f"toolbox_rail{i}", type="box", size=(0.003, inner_hy, rail / 2),
        pos=(-hx + 0.003, 0, z0 + opening + rail / 2), **shell)
    sub(box, "geom", name=f"toolbox_shelf{i}", type="box", size=(hx - 0.006, inner_hy, 0.003),
        pos=(0, 0, z0 + opening + rail - 0.003), **shell)
    drawer = sub(box, "body", name=f"toolbox_drawer{i}", pos=(0, 0, zc))
    frictionloss = DRAWER_FRICTION * mass * 9.81 + 0.3
    sub(drawer, "joint", name=f"toolbox_drawer{i}_slide", type="slide", axis="-1 0 0", range=(0.0, 0.10),
        frictionloss=frictionloss, damping="2", armature="0.05", ref="0")
    sub(drawer, "geom", name=f"toolbox_drawer{i}_tray", type="box",
        size=(hx - 0.012, inner_hy - 0.002, opening / 2 - 0.003),
        pos=(-0.004, 0, 0), mass=mass, rgba="0.9 0.9 0.9 1")
    sub(drawer, "geom", name=f"toolbox_drawer{i}_front", type="box",
        size=(0.003, inner_hy + 0.004, opening / 2 - 0.001),
        pos=(-hx - 0.003, 0, 0), mass="0.02", rgba="0.95 0.6 0.1 1", friction="0.8 0.005 0.0001")
    init[f"toolbox_drawer{i}_slide"] = open_by
    face = (-hx - 0.003, 0, z0 + opening + rail / 2)
    return add_sticker(box, "toolbox", f"drawer{i}", "rect", face, (-1, 0, 0), (0, 1, 0), 0.003,
                       length=0.025, width=0.008)


#: m, how far the pad can flatten the bulb under the sleeve (the sleeve's box then stops 0.5 mm
#: short of the 3 mm core). It was 1.3 mm while the sensor's squeezed ring read mT past 1.4 mm
#: (a field-model bug, fixed in sim/mujoco/magnetometer.py): a 13 mm bulb gives far more.
PIPETTE_TRAVEL = 0.003
PIPETTE_STIFFNESS = 1500.0  #: N/m, the plastic tube's wall under the pad (about 1.5 N per mm)
#: each pipette's stiffness is PIPETTE_STIFFNESS times a draw in this range (a moulded part's
#: +-5 Shore A hardness tolerance is about -17 to +21 % in modulus)
PIPETTE_STIFFNESS_SPREAD = (0.83, 1.21)


def add_pipette(wb: ET.Element, rng, init: dict) -> list[StickerSpec]:
    """A 10 mL plastic pipette standing in a rack, a ring sticker (sleeve) around it.

    The sleeve (ID 13, OD 17, H 14 mm) compresses radially toward +y (the chip
    finger grasps it from the -y side); its site is the top face centre on the axis,
    z up the pipette, x toward -y.

    Only the chip-side half of the sleeve touches anything (``add_sticker(...,
    half_sleeve=True)``): the pad pushes it, with the tube's wall under it, in by up to
    ``PIPETTE_TRAVEL`` against ``PIPETTE_STIFFNESS``, while the far finger presses the
    tube's rigid far wall. Under the sleeve the tube is a thin core (so the pressed wall
    has room to move) and that far wall; above and below it the full tube. (One rigid
    sleeve squeezed by both fingers carried no net load on its joint.) Each world's pipette
    draws its own stiffness (``PIPETTE_STIFFNESS_SPREAD``) from a stream spawned off ``rng``,
    so the other objects' draws stay as they were.
    """
    stiffness = PIPETTE_STIFFNESS * float(rng.spawn(1)[0].uniform(*PIPETTE_STIFFNESS_SPREAD))
    x, y, r, length = 0.30, 0.12, 0.0065, 0.17
    rack = sub(wb, "body", name="pipette_rack", pos=(x, y, 0.0))
    for i, (sx, sy, px, py) in enumerate([(0.004, 0.012, 0.012, 0), (0.004, 0.012, -0.012, 0),
                                          (0.008, 0.004, 0, 0.012), (0.008, 0.004, 0, -0.012)]):
        sub(rack, "geom", name=f"pipette_rack_{i}", type="box", size=(sx, sy, 0.02), pos=(px, py, 0.02),
            rgba="0.4 0.4 0.4 1")
    body = sub(wb, "body", name="pipette", pos=(x, y, 0.001))
    sub(body, "freejoint", name="pipette_free")
    h, r_out, wall = 0.014, 0.0085, 0.002
    top = 0.155  # the sleeve's top face, high on the tube, so the palm clears the bulb
    look = dict(rgba="0.9 0.9 1 0.6", friction="0.5 0.005 0.0001")
    margin = 0.003  # the pad (17 mm) is taller than the sleeve (14 mm): the thin part spans it
    low, up, high = top - h - margin, top + margin, length
    sub(body, "geom", name="pipette_tube", type="cylinder", size=(r, low / 2), pos=(0, 0, low / 2),
        mass="0.006", **look)
    sub(body, "geom", name="pipette_tube_top", type="cylinder", size=(r, (high - up) / 2),
        pos=(0, 0, (up + high) / 2), mass="0.001", **look)
    sub(body, "geom", name="pipette_core", type="cylinder", size=(0.003, (up - low) / 2), pos=(0, 0, (up + low) / 2),
        mass="0.0005", **look)
    sub(body, "geom", name="pipette_far_wall", type="box", size=(0.006, 0.001, (up - low) / 2),
        pos=(0, r - 0.001, (up + low) / 2), mass="0.0005", **look)
    sub(body, "geom", name="pipette_bulb", type="sphere", size=(0.009,), pos=(0, 0, length + 0.006),
        mass="0.003", rgba="0.9 0.9 1 0.6")
    return [add_sticker(body, "pipette", "pipette", "ring", (0, 0, top), (0, 0, 1), (0, -1, 0), h,
                        inner_radius=0.0065, outer_radius=r_out, contact_area=0.012 * h, wall=wall,
                        compress_axis=(-1, 0, 0), travel=PIPETTE_TRAVEL, stiffness=stiffness,
                        half_sleeve=True)]


BUILDERS = {
    "key": add_key,
    "lock": add_lock,
    "glass_bottle": add_glass_bottle,
    "squeeze_bottle": add_squeeze_bottle,
    "toolbox": add_toolbox,
    "toolbox_light": add_light_toolbox,
    "ketchup": add_ketchup,
    "pipette": add_pipette,
}
