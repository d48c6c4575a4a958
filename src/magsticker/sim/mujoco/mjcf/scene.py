"""Assemble the magsticker scene: franky-sim's FR3 with its Franka hand, the
magnetometer fingertip, the table and the paper's objects.

Two ways in, one scene:

- :func:`build_inprocess_scene` parses franky-sim's ``fr3.xml`` itself and adds
  in-process actuators (joint position servos with gravity compensation, and a
  position servo per finger), for `MujocoWorld` stepping without a network.
- :func:`extend_scene` adds the fingertip, table and objects to any FR3 scene
  tree, e.g. ``franky_sim.MujocoSimulator().scene`` after ``add_robot()`` and before
  ``start()`` (robot names there carry the prefix ``robot0_``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...._extras import require
from ....errors import ConfigError
from .builder import StickerSpec, sub
from .fingertip import add_fingertip
from .objects import BUILDERS, FLOOR_Z, add_table

ALL_OBJECTS = ("key", "lock", "glass_bottle", "squeeze_bottle", "toolbox", "ketchup", "pipette")
TIMESTEP = 0.001  #: s, as franky-sim
ARM_JOINTS = tuple(f"fr3_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("finger_joint1", "finger_joint2")
FINGER_KP = 20000.0  #: N/m, finger position servo (stiff, like the hand when it stalls)
FINGER_KV = 150.0  #: N s/m
#: a comfortable start: hand pointing down above the table (rad)
HOME_Q = (0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785)


@dataclass
class SceneSpec:
    """What was added to the scene: stickers, objects, initial joint positions."""

    objects: tuple[str, ...]
    stickers: dict[str, StickerSpec] = field(default_factory=dict)
    initial: dict[str, float] = field(default_factory=dict)  #: joint name -> m or rad
    seed: int = 0


def fr3_assets() -> Path:
    """franky-sim's asset folder (fr3.xml and meshes)."""
    franky_sim = require("franky_sim")
    if franky_sim.__file__ is None:
        raise ConfigError("franky_sim is installed without its files (a namespace package): cannot find "
                          "its assets; reinstall franky-sim")
    return Path(franky_sim.__file__).parent / "assets"


def _find(parent: ET.Element, path: str) -> ET.Element:
    """The element at ``path`` under ``parent``; :class:`ConfigError` if the scene has none."""
    found = parent.find(path)
    if found is None:
        raise ConfigError(f"the FR3 scene has no <{path}> under <{parent.tag}>: it is not franky-sim's fr3.xml")
    return found


#: every contact's solver reference (time constant s, damping ratio) and impedance
STIFF_SOLREF, STIFF_SOLIMP = "0.002 1", "0.95 0.99 0.0005 0.5 2"


def check_objects(objects: Iterable[str]) -> tuple[str, ...]:
    """The object names, validated."""
    objs = tuple(objects)
    unknown = [o for o in objs if o not in BUILDERS]
    if unknown:
        raise ConfigError(f"build_world objects: unknown {unknown}; allowed: {list(BUILDERS)}")
    if len(set(objs)) != len(objs):
        raise ConfigError(f"build_world objects: duplicates in {list(objs)}")
    return objs


def extend_scene(root: ET.Element, objects: Iterable[str] = ALL_OBJECTS, seed: int = 0, prefix: str = "") -> SceneSpec:
    """Add the fingertip, the table and ``objects`` to the FR3 scene ``root`` (in place).

    Args:
        root: the ``mujoco`` element holding an FR3 with its hand.
        objects: names from ``ALL_OBJECTS``.
        seed: seeds the random parts (drawer loads, how far drawers are open).
        prefix: the robot's name prefix (franky-sim: ``robot0_``).
    """
    objs = check_objects(objects)
    rng = np.random.default_rng(seed)
    wb = _find(root, "worldbody")
    for g in wb.findall("geom"):
        if g.get("name") == "ground":  # franky-sim's floor at z = 0 would fill the space under the table
            g.set("pos", f"0 0 {FLOOR_Z}")
    add_fingertip(root, prefix)
    spec = SceneSpec(objs, seed=seed)
    add_table(wb, rng, spec.initial)
    if root.find("worldbody/geom[@name='ground']") is not None:
        wb.remove(_find(wb, "geom[@name='floor']"))
    for name in objs:
        for s in BUILDERS[name](wb, rng, spec.initial):
            spec.stickers[s.name] = s
    _exclude_parent_contacts(root, wb)
    _stiff_contacts(root)
    return spec


def _stiff_contacts(root: ET.Element) -> None:
    """Stiff contacts everywhere (2 ms time constant, 0.5 mm impedance width), so what
    gives under a squeeze is the sticker's and the objects' own springs, not the
    contact solver's softness (MuJoCo's default, 20 ms, lets a pad sink in by mm).

    Set on every geom, not through MuJoCo's contact override: the override also replaces
    every geom's friction by ``o_friction`` (1.0), and the table, the objects and the
    drawers each have their own."""
    for geom in root.iter("geom"):
        geom.set("solref", STIFF_SOLREF)
        geom.set("solimp", STIFF_SOLIMP)


def _exclude_parent_contacts(root: ET.Element, wb: ET.Element) -> None:
    """Exclude contacts between each moving child and its static parent.

    MuJoCo filters parent-child contacts only when the parent moves; a body without
    joints is welded to the world, so a sticker or plug on a fixed door would collide
    with it.
    """
    contact = root.find("contact")
    if contact is None:
        contact = sub(root, "contact")
    for parent in wb.findall("body"):
        if parent.find("joint") is not None or parent.find("freejoint") is not None:
            continue
        name = parent.get("name", "")
        if not (name.startswith("lock") or name.startswith("pipette") or name == "table"):
            continue
        for child in parent.findall("body"):
            sub(contact, "exclude", body1=name, body2=child.get("name"))


def build_inprocess_scene(objects: Iterable[str] = ALL_OBJECTS, seed: int = 0) -> tuple[str, SceneSpec]:
    """The MJCF string of the whole scene with in-process actuators, and its spec."""
    assets = fr3_assets()
    root = ET.parse(assets / "fr3.xml").getroot()
    _find(root, "compiler").set("meshdir", str(assets / "meshes"))
    opt = _find(root, "option")
    opt.set("timestep", str(TIMESTEP))
    sub(root, "size", memory="20M")
    for b in _find(root, "worldbody").iter("body"):
        b.set("gravcomp", "1")  # the FR3 controller compensates gravity ...
    for j in _find(root, "worldbody").iter("joint"):
        if j.get("name") in ARM_JOINTS:
            j.set("frictionloss", "0")  # ... and its joint friction
    spec = extend_scene(root, objects, seed)
    flag = opt.find("flag")
    flag = sub(opt, "flag") if flag is None else flag
    flag.set("sleep", "enable")  # resting objects sleep until touched: 4x faster
    _no_self_collision(_find(root, "worldbody/body"))
    _replace_actuators(root)
    for key in root.findall("keyframe"):
        root.remove(key)
    return ET.tostring(root, encoding="unicode"), spec


def _no_self_collision(robot: ET.Element) -> None:
    """Robot geoms touch the world but not each other (saves a third of a step).

    contype 2 / conaffinity 1 on the robot, 1 / 1 elsewhere: robot-robot pairs match
    neither way, robot-object pairs match through the object's contype.
    """
    for g in robot.iter("geom"):
        if g.get("class") == "visual" or g.get("contype") == "0":
            continue
        g.set("contype", "2")
        g.set("conaffinity", "1")


def _replace_actuators(root: ET.Element) -> None:
    """Joint position servos for the arm (gains of fr3.xml) and one per finger."""
    old = _find(root, "actuator")
    gains = {a.get("joint"): (a.get("kp"), a.get("kv")) for a in old if a.get("joint")}
    root.remove(old)
    act = sub(root, "actuator")
    for j in ARM_JOINTS:
        kp, kv = gains[j]
        sub(act, "position", name=j, joint=j, kp=kp, kv=kv, ctrllimited="false")
    for j in FINGER_JOINTS:
        sub(act, "position", name=j, joint=j, kp=FINGER_KP, kv=FINGER_KV, ctrllimited="false",
            forcelimited="true", forcerange="-70 70")
