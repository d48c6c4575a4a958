"""Objects between the fingers of the fast world's gripper (the paper's Figure 3 setup).

:class:`GraspWorld` is a :class:`~magsticker.sim.fast_world.FastWorld` whose arm pose is the
grasp centre (midway between the fingers) with the sensing pad's orientation, with a
:class:`~magsticker.sim.gripper.SimGripper` on the same clock closing on a
:class:`~.grasp_objects.GraspObject` (:class:`~.object_load.ObjectLoad`: sticker, body and hand
in series). The fingertip chip reads the truth sticker deformed by its compression
(:func:`deformed_truth`) plus the ambient field. Lifting with the arm checks friction (pads'
friction x grip force x 2 fingers) against weight: :class:`LiftOutcome`; from then on the
object slides down the pads or turns about the pinch axis as :mod:`.slip_motion` integrates
it, the sticker moving under the sensing pad (:meth:`GraspWorld.slip_onsets`). Nothing here
may be read by an estimator or detector; benchmarks read the outcome.
The objects, the load and their numbers: docs/notes/design-contact.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import ConfigError
from ..physics.magnets import Dipole, Disc, Magnet, MagnetGroup, Ring
from ..physics.mechanics import PAD_RADIUS, StickerMechanics, deformed_disc
from ..robots.pose import Pose, facing_rotation
from ..spec.scene import Scene, parse_scene
from ..units import MM
from .fast_world import FastWorld
from .grasp_objects import (
    FRICTION,
    GLASS_BOTTLE,
    GRAVITY,
    KEY,
    OBJECTS,
    PLACEMENT_HALF_WIDTH,
    SOLID_STIFFNESS,
    SQUEEZE_BOTTLE,
    TABLE_FRICTION,
    GraspObject,
    get_object,
    placement_offset,
)
from .gripper import SimGripper, interp_history, interp_one
from .object_load import ObjectLoad
from .slip_motion import HoldMotion, SlipOnset
from .truth import StickerTruth

__all__ = ["FRICTION", "GLASS_BOTTLE", "GRAVITY", "KEY", "LIFT_RISE", "OBJECTS", "PLACEMENT_HALF_WIDTH",
           "SOLID_STIFFNESS", "SQUEEZE_BOTTLE", "TABLE_FRICTION", "FieldTable", "GraspObject", "GraspWorld",
           "LiftOutcome", "ObjectLoad", "deformed_truth", "get_object", "grasp_scene", "placement_offset",
           "truth_mechanics"]

#: an arm move that rises more than this, m, lifts the object (a move along the table does not)
LIFT_RISE = 1e-3


def deformed_truth(truth: StickerTruth, mechanics: StickerMechanics, delta: float,
                   pad_radius: float = PAD_RADIUS) -> MagnetGroup:
    """The truth sticker compressed by ``delta`` m, in the base frame.

    Its layers are compressed as ``deformed_disc`` compresses them (the same settling
    gradient and dense face as the truth's layers); each clump moves with the material
    it sits in, keeping its moment.
    """
    spec, frame, c = truth.spec, truth.frame, truth.face_center
    layers = [m for m in truth.magnets if isinstance(m, Disc)]
    clumps = [m for m in truth.magnets if isinstance(m, Dipole)]
    br = float(np.mean([m.polarization for m in layers]))
    ds = deformed_disc(spec.radius, spec.thickness, br, delta, mechanics, pad_radius)
    out: list[Magnet] = []
    for p in ds.pieces:
        kw = p.kwargs()
        kw["position"] = c + frame @ kw["position"]
        kw["rotation"] = frame @ kw["rotation"]
        out.append(Disc(**kw) if p.shape == "disc" else Ring(**kw))
    T = spec.thickness
    strains = mechanics.layer_strains(delta) if delta > 0 else np.zeros(len(mechanics.layers.fraction))
    h0 = np.r_[0.0, np.cumsum(mechanics.layers.fraction * T)]
    h1 = np.r_[0.0, np.cumsum(mechanics.layers.fraction * T * (1.0 - strains))]
    for d in clumps:
        local = frame.T @ (d.position - c)
        if np.hypot(local[0], local[1]) < min(spec.radius, pad_radius):
            local[2] = np.interp(local[2] + T, h0, h1) - T
        out.append(Dipole(d.moment, c + frame @ local))
    return MagnetGroup(out)


def truth_mechanics(truth: StickerTruth) -> StickerMechanics:
    """The truth sticker's mechanics: its settling gradient and which face is dense."""
    spec = truth.spec
    layers = [m for m in truth.magnets if isinstance(m, Disc)]
    dense = "top" if layers[0].polarization > layers[-1].polarization else "bottom"
    return StickerMechanics.disc(spec.radius, spec.thickness, settling=truth.imperfection.settling,
                                 n_layers=len(layers), dense_face=dense)


def grasp_scene(obj: GraspObject, seed: int = 1, digital_filter: int = 4, oversampling: int = 0,
                rate_hz: float = 100.0, center_mm=(500.0, 0.0, 150.0)) -> Scene:
    """A scene with the object's sticker facing the sensing finger along +y of the base.

    The sticker's face sits ``obj.width / 2`` from the grasp centre. The arm is exact
    (it holds still while the fingers close; its errors do not enter a grasp).
    """
    c = np.asarray(center_mm, float)
    data = {"name": f"grasp-{obj.name}", "seed": int(seed),
            "sensor": {"digital_filter": digital_filter, "oversampling": oversampling, "rate_hz": rate_hz},
            "arm": {"repeatability_mm": 0.0, "accuracy_mm": 0.0},
            "sticker": []}
    if obj.sticker:
        data["sticker"] = [{"name": obj.name, "shape": "disc", "radius_mm": obj.radius / MM,
                            "thickness_mm": obj.thickness / MM, "remanence_uT": obj.remanence * 1e6,
                            "center_mm": (c + [0.0, obj.width / 2 / MM, 0.0]).tolist(),
                            "normal": [0.0, 1.0, 0.0]}]
    return parse_scene(data, f"<grasp scene {obj.name}>")


@dataclass(frozen=True)
class FieldTable:
    """The truth sticker's field at the chip against the pad's position, base frame.

    Attributes:
        q: (K,) pad position above the undeformed sticker face, m (> 0: the gap; < 0: minus
            the compression), increasing.
        b: (K, 3) sticker field at the chip, T.
    """

    q: np.ndarray
    b: np.ndarray


@dataclass
class LiftOutcome:
    """What happened when the arm lifted: held (friction >= weight) or slipped; crushed if the
    body deformed past its crush limit at any time. Forces N, lengths m."""

    lifted: bool
    held: bool
    crushed: bool
    grip_force: float
    friction: float
    weight: float
    max_deformation: float


class GraspWorld(FastWorld):
    """The fast world with a gripper and an object between its fingers.

    Args:
        obj: the object (or its name).
        seed: truth seed (the sticker, fingertip chip, ambient field).
        trial_seed: noise and latency seed.
        open_width: initial opening, m.
        digital_filter, oversampling, rate_hz: the chip's settings.
        offset: where the object stands off the grasp centre along the closing axis, m
            (> 0: toward the sensing finger; one finger then touches first and pushes it).
        table_friction: the object's friction coefficient with the table.
        empty: nothing between the fingers (no object, no sticker): the fingers close freely;
            ``object`` still names what the hand was sent for.

    Attributes (besides the fast world's): ``object``, ``gripper``, ``load`` (the
    :class:`~.object_load.ObjectLoad`), ``mechanics`` and ``field_table`` (None without a
    sticker), ``center`` and ``normal`` (the grasp centre, m, and the unit vector from it
    toward the sensing finger, base frame).
    """

    def __init__(self, obj: GraspObject | str, seed: int = 1, trial_seed: int | None = None,
                 open_width: float = 0.08, digital_filter: int = 4, oversampling: int = 0,
                 rate_hz: float = 100.0, offset: float = 0.0, table_friction: float = TABLE_FRICTION,
                 empty: bool = False):
        self.object = get_object(obj) if isinstance(obj, str) else obj
        if not empty and open_width < self.object.width + 2 * abs(offset):
            raise ConfigError(f"open_width {open_width / MM:.1f} mm is narrower than the "
                              f"{self.object.name} ({self.object.width / MM:.1f} mm)")
        scene = grasp_scene(replace(self.object, sticker=False) if empty else self.object, seed,
                            digital_filter, oversampling, rate_hz)
        self.center = np.array([0.5, 0.0, 0.15])
        self.normal = np.array([0.0, 1.0, 0.0])  # from the grasp centre toward the sensing finger
        super().__init__(scene, trial_seed, Pose(self.center, facing_rotation(self.normal)))
        st = next(iter(self.stickers.values()), None)
        self.sticker_truth = st
        self._still_shift: float | None = None  #: the hand's shift before the arm's first move
        self.mechanics = truth_mechanics(st) if st is not None else None
        self.load = ObjectLoad(self.object, self.mechanics, offset, table_friction,
                               hand_shift=self._hand_shift)
        self.load.settle(open_width, self.clock.now(), 0.0)
        self.gripper = SimGripper(self.clock, None if empty else self.load, open_width, limits=self.limits)
        self.field_table: FieldTable | None = None
        if st is not None and self.mechanics is not None:
            self.field_table = self._field_table(st, self.mechanics)
        self._lift: LiftOutcome | None = None
        #: the object's motion against the pads from the lift on (None before it)
        self.motion: HoldMotion | None = None
        self._moved: MagnetGroup | None = None  #: the sticker as compressed when it first moved

    # -- truth -------------------------------------------------------------------------
    def _hand_shift(self, t: float) -> float:
        """How far the arm has carried the grasp centre along the closing axis by time ``t``, m
        (before the arm's first move the same at every time: computed once)."""
        if self.arm.moves == 0 and self._still_shift is not None:
            return self._still_shift
        pos, _ = self.true_pad_poses(np.array([t]))
        shift = float((pos[0] - self.center) @ self.normal)
        if self.arm.moves == 0:
            self._still_shift = shift
        return shift

    def _chip_offset(self) -> np.ndarray:
        rot = facing_rotation(self.normal)
        return rot @ self.sensor_truth.chip_in_pad.position

    def _field_table(self, st: StickerTruth, mechanics: StickerMechanics) -> FieldTable:
        """Sticker field (base frame) at the chip against q: gap (> 0) or -compression."""
        face = st.spec.center
        off = self._chip_offset()
        gaps = np.r_[np.linspace(0.0, 2 * MM, 101)[1:], np.linspace(2 * MM, 60 * MM, 581)[1:]]
        b_gap = st.field(face + np.outer(gaps, self.normal) + off)
        deltas = np.linspace(0.0, self.load.delta_max, 91)
        b_delta = np.array([deformed_truth(st, mechanics, d).field(face - d * self.normal + off)
                            for d in deltas])
        q = np.r_[-deltas[::-1], gaps]
        return FieldTable(q, np.vstack([b_delta[::-1], b_gap]))

    def sticker_field_at(self, q) -> np.ndarray:
        """Sticker field (N, 3) T in the base frame at the chip for pad positions q (N,) m."""
        q = np.asarray(q, float)
        table = self.field_table
        if table is None:
            return np.zeros((len(q), 3))
        if len(q) == 1 and np.isfinite(q[0]):  # one sample: the three axes at once
            return np.array(interp_one(float(q[0]), table.q, table.b), float)[None]
        return np.stack([np.interp(q, table.q, table.b[:, k]) for k in range(3)], axis=1)

    def _measure(self, times: np.ndarray):
        times = np.asarray(times, float)
        w = self.gripper.width_at(times)
        pos, rot = self.arm.poses_at(times)
        c = self.sensor_truth.chip_in_pad
        chip = pos + self.normal * (w / 2)[:, None] + rot @ c.position
        q = self.load.q_at(times)
        b = self.ambient.field_base(chip, times) + self.sticker_field_at(q)
        if self.motion is not None and self.sticker_truth is not None:
            slide, turn = self.motion.at(times)
            moved = (slide != 0.0) | (turn != 0.0)
            if moved.any():
                b[moved] = self.ambient.field_base(chip[moved], times[moved]) + \
                    self._moved_field(q[moved], slide[moved], turn[moved], chip[moved])
        rc = rot @ c.rotation
        b_chip = np.einsum("nji,nj->ni", rc, b) + self.ambient.hand_field
        return b_chip, np.full(len(times), self.temperature0)

    # -- lifting -----------------------------------------------------------------------
    def _on_move(self, t0: float, t1: float) -> None:
        super()._on_move(t0, t1)
        seg = self.arm._segments[-1]  # the move just commanded
        rising = seg.end.position[2] - seg.start.position[2] > LIFT_RISE
        if self._lift is None and rising:
            self.gripper.advance(t0)
            f = self.load.force
            friction = 2.0 * FRICTION * f
            weight = self.object.mass * GRAVITY
            held = friction >= weight and self.load.pinched
            self._lift = LiftOutcome(True, bool(held), self.crushed, f, friction, weight,
                                     self.load.max_deformation)
            self._start_motion(t0, seg.start.position[2])

    def _start_motion(self, t0: float, z0: float) -> None:
        """From the lift at ``t0`` s (the pads at height ``z0`` m) on, integrate the object's
        motion against the pads; a one-finger push holds nothing."""
        pinched = 1.0 if self.load.pinched else 0.0
        g = self.gripper

        def rise(ts: np.ndarray) -> np.ndarray:
            return self.arm.poses_at(ts)[0][:, 2] - z0

        def grip(ts: np.ndarray) -> np.ndarray:
            g.advance(float(np.max(ts)))
            return pinched * interp_history(ts, g.history_t, g.history_f)

        self.motion = HoldMotion(self.object, t0, rise, grip, min(self.object.radius, PAD_RADIUS))

    def _moved_field(self, q: np.ndarray, slide: np.ndarray, turn: np.ndarray, chip: np.ndarray) -> np.ndarray:
        """Sticker field (N, 3) T, base frame, at the chip with the object slid ``slide`` m down
        the pads and turned ``turn`` rad about the pinch axis, at pad positions ``q`` m. On the
        sticker: the still field plus what the sticker's move changes (the compression as when
        it first moved); past its edge the pads hold nothing: the sticker stands where it is."""
        st, mech = self.sticker_truth, self.mechanics
        assert st is not None and mech is not None and self.motion is not None
        out = st.field(chip - self.normal * (self.load.offset + self.load.u))
        on = slide < self.motion.obj.radius
        if not on.any():
            return out
        if self._moved is None:
            self._moved = deformed_truth(st, mech, float(min(max(-q[on][0], 0.0), self.load.delta_max)))
        face = st.spec.center
        p0 = face + np.outer(q[on], self.normal) + self._chip_offset()
        local = p0 + np.outer(slide[on], [0.0, 0.0, 1.0]) - face  # the chip against the moved sticker
        moved = _turn(self._moved.field(face + _turn(local, -turn[on], self.normal)), turn[on], self.normal)
        out[on] = self.sticker_field_at(q[on]) + moved - self._moved.field(p0)
        return out

    def squeeze(self, force: float, speed: float = 10e-3) -> float:
        """Close the fingers from 2 mm above the object until they push ``force`` N (a
        simulated force-limited closing, below the real hand's 20 N floor), stand still
        there; the grip reached, N."""
        g = self.gripper
        g.move(min(self.load.contact_width + 2 * MM, g.width()), speed=0.05)
        floor, g.force_floor = g.force_floor, 0.0
        try:
            g.grasp(0.0, speed, force, epsilon_inner=1.0, epsilon_outer=1.0)
        finally:
            g.force_floor = floor
        return g.force()

    def relax(self, speed: float, by: float = 2 * MM) -> None:
        """Let the hand's width drift open by ``by`` m at ``speed`` m/s from now (a grip that
        relaxes while holding)."""
        self.gripper.move_async(self.gripper.width() + by, speed=speed)

    def slip_onsets(self, horizon: float = 1.0) -> list[SlipOnset]:
        """The slips so far (truth): onsets after which the object moved against the pads by
        more than creep within ``horizon`` s."""
        return [] if self.motion is None else self.motion.significant(horizon)

    @property
    def crushed(self) -> bool:
        lim = self.object.crush_limit
        return lim is not None and self.load.max_deformation > lim

    def outcome(self) -> LiftOutcome:
        """The lift's outcome (or, if the arm never moved, the state now, ``lifted`` False)."""
        if self._lift is not None:
            o = self._lift
            return LiftOutcome(o.lifted, o.held, self.crushed, o.grip_force, o.friction, o.weight,
                               self.load.max_deformation)
        f = self.gripper.force()
        return LiftOutcome(False, False, self.crushed, f, 2.0 * FRICTION * f,
                           self.object.mass * GRAVITY, self.load.max_deformation)

    def lift(self, height: float = 0.05, speed: float = 0.02) -> LiftOutcome:
        """Lift the hand ``height`` m straight up and return the outcome."""
        p = self.arm.pose().position
        self.arm.move_to(p + np.array([0.0, 0.0, height]), speed=speed)
        return self.outcome()


def _turn(v: np.ndarray, angle: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Vectors (N, 3) turned by ``angle`` (N,) rad about the unit ``axis`` (3,) (Rodrigues)."""
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    return v * c + np.cross(axis, v) * s + np.outer(v @ axis, axis) * (1.0 - c)
