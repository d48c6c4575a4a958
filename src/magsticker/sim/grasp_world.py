"""Objects between the fingers of the fast world's gripper (the paper's Figure 3 setup).

An object (:class:`GraspObject`) has a body of some width and stiffness and, on the
side facing the fingertip with the magnetometer, a disc sticker. The gripper closes
symmetrically about the object's centre. Past first contact the finger squeeze
``s = contact_width - width`` goes into two springs in series (:class:`ObjectLoad`):
the sticker's compression ``delta`` (physics.mechanics.StickerMechanics, with its
hysteresis and relaxation) and the body's deformation ``d``; one force runs through
both. The fingertip chip reads the truth sticker (settling gradient, clumps, remanence
spread, tilt) deformed by ``delta`` (physics.mechanics.deformed_disc; the clumps ride
with the material they sit in), plus the ambient field.

:class:`GraspWorld` is a :class:`~magsticker.sim.fast_world.FastWorld` whose arm pose is the
grasp centre (the point midway between the fingers) with the sensing pad's orientation,
and which has a :class:`~magsticker.sim.gripper.SimGripper` on the same clock.
Lifting with the arm checks friction (``mu`` x grip force x 2 fingers) against weight.
Nothing here may be read by an estimator or detector; benchmarks read the outcome.

An object need not sit centred between the fingers (``offset``, along the closing axis,
> 0 toward the sensing finger). The hand closes symmetrically, so one finger touches
first and pushes the object across the table, which holds it with friction
``TABLE_FRICTION`` x weight, until the other finger touches (the pinch). While the
sensing finger pushes, the sticker and body are loaded by that friction force only;
while the bare finger pushes, the body slides at once (its deformation under that
small force is neglected). With ``offset`` 0 (the default) both fingers touch at once.

The hand itself may move along the closing axis while it closes (``hand_shift``: the arm
carrying it; :func:`contact.minimum_contact.minimum_contact_grasp` with ``lead`` moves it
toward the object's side at half the closing speed, so that the bare finger stands still
and the sensing finger closes at the full rate). The object stands on the table and only
the fingers move it; once pinched it moves with the hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..physics.magnets import Dipole, Disc, MagnetGroup
from ..physics.mechanics import PAD_RADIUS, StickerMechanics, deformed_disc
from ..robots.pose import Pose, facing_rotation
from ..spec.scene import Scene, parse_scene
from ..units import MM
from .fast_world import FastWorld
from .gripper import HAND_STIFFNESS, SimGripper, interp_history
from .truth import StickerTruth

GRAVITY = 9.81  #: m/s^2
FRICTION = 0.8  #: friction coefficient of the finger pads on the object and sticker
SOLID_STIFFNESS = 1e7  #: N/m, what a fully compressed sticker or a rigid body pushes back with
MAX_STRAIN = 0.9  #: the sticker's compression is tabulated up to this fraction of its thickness
TABLE_FRICTION = 0.5  #: friction coefficient between an object and the table it stands on
#: half-width, m, of where an object stands along the closing axis relative to the grasp
#: centre (uniform in +- this; sd = half-width / sqrt(3) = 1.01 mm). Why: the hand is
#: aimed at the object's centre as vision or a placement gives it, and along the closing
#: axis that is known only to millimetres: an RGB-D camera at ~0.5 m gives the centre of
#: a small object to about +- 1 mm, the arm's absolute accuracy adds about +- 0.5 mm, and a
#: hand- or robot-placed object stands within its placement tolerance. Uniform: a bounded
#: tolerance, no preferred side. The sticker is on the object's side facing the sensing
#: finger (the chip's side), as in the paper's Fig. 3B.
PLACEMENT_HALF_WIDTH = 1.75e-3
#: an arm move that rises more than this, m, lifts the object (a move along the table does not)
LIFT_RISE = 1e-3


def placement_offset(seed: int, trial: int, half_width: float = PLACEMENT_HALF_WIDTH) -> float:
    """The object's offset off the grasp centre, m, for one trial: uniform in
    +- ``half_width`` from a generator seeded by (seed, trial), so the same seed gives the
    same placement. ``half_width`` 0: centred."""
    if not (np.isfinite(half_width) and 0 <= half_width < 0.02):
        raise ConfigError(f"placement half-width must be in [0, 20) mm; got {half_width} m")
    if half_width == 0:
        return 0.0
    rng = np.random.default_rng([int(seed), int(trial), 0x9A5])
    return float(rng.uniform(-half_width, half_width))


@dataclass(frozen=True)
class GraspObject:
    """An object to grasp. SI units.

    Attributes:
        name: as in the contact JSON (``key``, ``glass_bottle``, ``squeeze_bottle``).
        body_width: width of the object between the fingers without its sticker, m.
        stiffness: body stiffness against the two fingers, N/m; ``inf`` for a rigid body.
        mass: kg.
        crush_limit: body deformation beyond which it counts as crushed, m (None: never).
        collapse: body deformation at which its walls meet and it turns rigid, m.
        sticker: True if the disc sticker is on it (False: a missing sticker).
        radius, thickness, remanence: the disc sticker, m, m, T.
    """

    name: str
    body_width: float
    stiffness: float
    mass: float
    crush_limit: float | None = None
    collapse: float = np.inf
    sticker: bool = True
    radius: float = 10 * MM
    thickness: float = 2 * MM
    remanence: float = 4000e-6

    @property
    def width(self) -> float:
        """Opening at first contact, m: body plus sticker."""
        return self.body_width + (self.thickness if self.sticker else 0.0)

    def body_force(self, d):
        """Force, N, of the body deformed by ``d`` m (>= 0)."""
        d = np.maximum(np.asarray(d, float), 0.0)
        if not np.isfinite(self.stiffness):
            return SOLID_STIFFNESS * d
        soft = self.stiffness * np.minimum(d, self.collapse)
        return soft + SOLID_STIFFNESS * np.maximum(d - self.collapse, 0.0)

    def body_deformation(self, f):
        """Deformation, m, of the body under force ``f`` N (>= 0): the inverse of
        :meth:`body_force`."""
        f = np.maximum(np.asarray(f, float), 0.0)
        if not np.isfinite(self.stiffness):
            return f / SOLID_STIFFNESS
        f_walls = self.stiffness * self.collapse  # force at which the walls meet
        return np.where(f <= f_walls, f / self.stiffness, self.collapse + (f - f_walls) / SOLID_STIFFNESS)


#: the paper's three objects (Fig. 3B). The squeeze bottle: a 50 mm PE bottle whose wall
#: gives 1.2 N/mm (about a third of a T = 2 mm sticker's small-strain stiffness of
#: ~3.6 N/mm), crushed (a permanent dent, contents pushed out) past 10 mm.
KEY = GraspObject("key", 2 * MM, np.inf, 0.010)
GLASS_BOTTLE = GraspObject("glass_bottle", 60 * MM, np.inf, 0.300)
SQUEEZE_BOTTLE = GraspObject("squeeze_bottle", 50 * MM, 1200.0, 0.150, crush_limit=10 * MM,
                             collapse=46 * MM)
OBJECTS = {o.name: o for o in (KEY, GLASS_BOTTLE, SQUEEZE_BOTTLE)}


def get_object(name: str) -> GraspObject:
    if name not in OBJECTS:
        raise ConfigError(f"unknown object {name!r}; allowed: {', '.join(OBJECTS)}")
    return OBJECTS[name]


def _bisect(past, lo: float, hi: float, rounds: int) -> float:
    """The point in [lo, hi] where the monotone test ``past(x)`` turns True, by ``rounds``
    halvings (the midpoint of the last bracket)."""
    for _ in range(rounds):
        mid = 0.5 * (lo + hi)
        if past(mid):
            hi = mid
        else:
            lo = mid
    return 0.5 * (lo + hi)


class ObjectLoad:
    """Sticker, body and hand as series springs between the fingers (a ``FingerLoad``).

    The squeeze of the hand's opening (``contact_width`` less the width the hand reports)
    goes into the sticker's compression, the body's deformation and the hand's own
    deflection (fingers, fingertip, drive: ``hand_stiffness``, see
    :data:`~magsticker.sim.gripper.HAND_STIFFNESS`), one force through all three.

    Args:
        obj: the object.
        mechanics: the sticker's mechanics (None if it has no sticker).
        offset: the object's centre off the grasp centre along the closing axis, m
            (> 0: toward the sensing finger).
        table_friction: friction coefficient with the table (sets the pushing force).
        hand_stiffness: N/m of the two fingers together (``inf``: a rigid hand).
        hand_shift: optional callable, time s -> how far the hand (the grasp centre) has
            moved along the closing axis since the start, m (> 0: toward the sensing
            finger's side); None: the hand stands still.
    """

    def __init__(self, obj: GraspObject, mechanics: StickerMechanics | None, offset: float = 0.0,
                 table_friction: float = TABLE_FRICTION, hand_stiffness: float = HAND_STIFFNESS,
                 hand_shift=None):
        if not (np.isfinite(offset) and abs(offset) < 0.02):
            raise ConfigError(f"object offset must be finite and within 20 mm of the grasp centre; got {offset} m")
        if not table_friction >= 0:
            raise ConfigError(f"table_friction must be >= 0; got {table_friction}")
        if not hand_stiffness > 0:
            raise ConfigError(f"hand_stiffness must be > 0 N/m (inf: rigid); got {hand_stiffness}")
        self.obj, self.mech = obj, mechanics
        self.hand_compliance = 1.0 / float(hand_stiffness)  #: m/N
        self.offset = float(offset)
        self.hand_shift = hand_shift
        self._c = 0.0  #: the hand's shift at the time being resolved, m
        self._held_at = 0.0  #: the object's centre off the grasp centre while pinched, m
        self.u = 0.0  #: how far the fingers pushed the object along +y (sensing side), m
        self.f_slide = float(table_friction) * obj.mass * GRAVITY  #: N, to slide it on the table
        self.contact_width = obj.width + 2.0 * abs(self.offset)  #: first contact, either finger, hand still
        self.touched_width = np.nan  #: opening at which a finger first touched the object, m (NaN: not yet)
        self.pinched = False  #: both fingers on the object now
        self.delta_max = MAX_STRAIN * obj.thickness
        if mechanics is not None:
            self._grid = np.linspace(0.0, self.delta_max, 361)
            self._fe = np.asarray(mechanics.force_static(self._grid), float)
        self.delta = 0.0  #: sticker compression now, m
        self.deformation = 0.0  #: body deformation now, m
        self.max_deformation = 0.0  #: largest body deformation so far, m
        self.force = 0.0
        self.t_hist: list[float] = []
        self.q_hist: list[float] = []

    def _sticker_force(self, delta, mult, visc):
        fe = np.interp(delta, self._grid, self._fe)
        over = np.maximum(delta - self.delta_max, 0.0)
        return mult * fe + visc + SOLID_STIFFNESS * over

    def _rest(self, f):
        """Deformation, m, of everything in series with the sticker (body and hand) at ``f`` N."""
        return self.obj.body_deformation(f) + self.hand_compliance * np.maximum(f, 0.0)

    def _split(self, squeeze: float, mult: float, visc: float) -> float:
        """Sticker compression delta m at which delta plus the body's and the hand's
        deformation under the sticker's force makes up ``squeeze`` m."""
        if self.mech is None:
            return 0.0

        def total(d):  # squeeze taken up with the sticker at compression d (increasing in d)
            return d + self._rest(self._sticker_force(d, mult, visc))

        if squeeze <= 0 or total(0.0) > squeeze:  # none, or the body and hand alone take it all
            return 0.0
        # bracket on the sticker's table, then on 64 points of that cell, at once (numpy);
        # within the last cell (28 nm) the total is linear but where the body's walls meet
        lo, hi = 0.0, float(squeeze)
        for d in (self._grid[self._grid < hi], None):
            d = np.linspace(lo, hi, 65) if d is None else d
            past = np.flatnonzero(total(d) > squeeze)
            if len(past):  # past[0] > 0: total(d[0]) <= squeeze
                lo, hi = float(d[past[0] - 1]), float(d[past[0]])
            else:
                lo = float(d[-1])
        g_lo, g_hi = float(total(lo)), float(total(hi))
        if not g_hi > g_lo:
            return 0.5 * (lo + hi)
        return lo + (squeeze - g_lo) * (hi - lo) / (g_hi - g_lo)

    def _bare_force(self, squeeze: float) -> float:
        """Force, N, of body and hand in series at ``squeeze`` m (no sticker)."""
        hi = float(self.obj.body_force(squeeze))  # the body alone is stiffer
        return _bisect(lambda f: self._rest(f) > squeeze, 0.0, hi, 60)

    def _multiplier(self, delta: float) -> tuple[float, float]:
        """(hysteresis factor, viscous overstress N) after moving the sticker to ``delta``."""
        m = self.mech
        dd = delta - max(m.delta, 0.0)
        z = m._z
        if dd != 0.0:
            target = np.sign(dd)
            z = target + (z - target) * np.exp(-abs(dd) / (m.hysteresis_travel * m.thickness))
        return 1.0 + m.hysteresis * z, float(m._g @ m._q)

    def _force(self, squeeze: float) -> tuple[float, float, float]:
        if squeeze <= 0:
            return 0.0, 0.0, 0.0
        if self.mech is None:
            f = self._bare_force(squeeze)
            return 0.0, float(self.obj.body_deformation(f)), f
        # the hysteresis state depends on where the sticker goes, which depends on it: a
        # first split with the whole squeeze as the sticker's, then one with that split's
        mult, visc = self._multiplier(min(squeeze, self.delta_max))
        delta = self._split(squeeze, mult, visc)
        mult, visc = self._multiplier(min(delta, self.delta_max))
        delta = self._split(squeeze, mult, visc)
        f = float(self._sticker_force(delta, mult, visc))
        return delta, float(self.obj.body_deformation(f)), f

    def _slide_squeeze(self, hi: float) -> float:
        """Squeeze of the sticker side, m in [0, hi], whose force is the sliding force: the
        force is monotone in the squeeze, so a bracketing secant (Illinois) finds it in a
        few evaluations, to 1e-13 m (bisection if it does not)."""
        f_of = lambda c: self._force(c)[2] - self.f_slide
        a, b = 0.0, float(hi)
        fa, fb = f_of(a), f_of(b)
        if fa > 0:
            return a
        if fb <= 0:
            return b
        side = 0
        for _ in range(60):
            if b - a <= 1e-13:
                return 0.5 * (a + b)
            c = (a * fb - b * fa) / (fb - fa)
            if not a < c < b:
                c = 0.5 * (a + b)
            fc = f_of(c)
            if fc > 0:
                b, fb = c, fc
                if side == -1:
                    fa *= 0.5
                side = -1
            else:
                a, fa = c, fc
                if side == 1:
                    fb *= 0.5
                side = 1
        return _bisect(lambda c: f_of(c) > 0, a, b, 40)

    @staticmethod
    def _overlaps(s: float, e: float, u: float) -> tuple[float, float]:
        """(sensing, bare) finger's overlap with a rigid object, m (> 0: touching), at squeeze
        ``s`` m of the opening, the object resting ``e`` m off the grasp centre and pushed ``u`` m."""
        return s / 2 + e + u, s / 2 - e - u

    def _resolve(self, width: float):
        """(sticker compression m, body deformation m, force N, object push u m, pinched,
        q m) at finger opening ``width`` from the present state."""
        s = self.obj.width - width
        e, u = self.offset - self._c, self.u  # the object's place off the grasp centre, at rest
        if self.pinched:  # held between the fingers: it moves with the hand
            u = self._held_at - e
        ps, pb = self._overlaps(s, e, u)
        if ps > 0 and pb > 0:
            delta, d, f = self._force(s)
            return delta, d, f, u, True, -delta
        if ps > 0:  # the sensing finger alone pushes on the sticker
            delta, d, f = self._force(ps)
            if f > self.f_slide:
                c = self._slide_squeeze(ps)
                u = c - s / 2 - e
                if s - c > 0:  # slid into the bare finger
                    delta, d, f = self._force(s)
                    return delta, d, f, u, True, -delta
                delta, d, f = self._force(c)
            return delta, d, f, u, False, -delta
        if pb > 0:  # the bare finger alone pushes the body: it slides at once
            u = s / 2 - e
            if s > 0:
                delta, d, f = self._force(s)
                return delta, d, f, u, True, -delta
            return 0.0, 0.0, (self.f_slide if self.f_slide > 0 else 0.0), u, False, -s
        return 0.0, 0.0, 0.0, u, False, -ps

    def _shift_to(self, t: float | None) -> None:
        if self.hand_shift is not None and t is not None:
            self._c = float(self.hand_shift(t))

    def trial_force(self, width: float, t: float | None = None) -> float:
        self._shift_to(t)
        return self._resolve(width)[2]

    def settle(self, width: float, t: float, dt: float) -> float:
        self._shift_to(t)
        delta, d, f, u, pinched, q = self._resolve(width)
        if pinched:
            self._held_at = self.offset - self._c + u
        if not np.isfinite(self.touched_width) and \
                max(self._overlaps(self.obj.width - width, self.offset - self._c, u)) > 0:
            self.touched_width = float(width)  # either finger's first touch
        if self.mech is not None:
            self.mech.step(min(delta, self.delta_max * 0.999) if q < 0 else -1.0, dt)
        self.delta, self.deformation, self.force, self.u, self.pinched = delta, d, f, u, pinched
        self.max_deformation = max(self.max_deformation, d)
        self.t_hist.append(t)
        self.q_hist.append(q)
        return f

    def q_at(self, times) -> np.ndarray:
        """Pad position above the undeformed sticker face (N,) m at ``times``: the gap before
        contact, minus the compression in contact."""
        return interp_history(times, self.t_hist, self.q_hist)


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
    out = []
    for p in ds.pieces:
        kw = p.kwargs()
        kw["position"] = c + frame @ kw["position"]
        kw["rotation"] = frame @ kw["rotation"]
        out.append(Disc(**kw) if p.shape == "disc" else _ring(**kw))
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


def _ring(**kw):
    from ..physics.magnets import Ring

    return Ring(**kw)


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
        offset, table_friction: where the object stands off the grasp centre, m, and its
            friction with the table (see the module docstring).
    """

    def __init__(self, obj: GraspObject | str, seed: int = 1, trial_seed: int | None = None,
                 open_width: float = 0.08, digital_filter: int = 4, oversampling: int = 0,
                 rate_hz: float = 100.0, offset: float = 0.0, table_friction: float = TABLE_FRICTION):
        self.object = get_object(obj) if isinstance(obj, str) else obj
        if open_width < self.object.width + 2 * abs(offset):
            raise ConfigError(f"open_width {open_width / MM:.1f} mm is narrower than the "
                              f"{self.object.name} ({self.object.width / MM:.1f} mm)")
        scene = grasp_scene(self.object, seed, digital_filter, oversampling, rate_hz)
        self.center = np.array([0.5, 0.0, 0.15])
        self.normal = np.array([0.0, 1.0, 0.0])  # from the grasp centre toward the sensing finger
        super().__init__(scene, trial_seed, Pose(self.center, facing_rotation(self.normal)))
        st = next(iter(self.stickers.values()), None)
        self.sticker_truth = st
        self.mechanics = truth_mechanics(st) if st is not None else None
        self.load = ObjectLoad(self.object, self.mechanics, offset, table_friction,
                               hand_shift=self._hand_shift)
        self.load.settle(open_width, self.clock.now(), 0.0)
        self.gripper = SimGripper(self.clock, self.load, open_width, limits=self.limits)
        self._q_grid, self._b_grid = self._field_table() if st is not None else (None, None)
        self._lift: LiftOutcome | None = None
        self._lift_t = np.inf

    # -- truth -------------------------------------------------------------------------
    def _hand_shift(self, t: float) -> float:
        """How far the arm has carried the grasp centre along the closing axis by time ``t``, m."""
        pos, _ = self.true_pad_poses(np.array([t]))
        return float((pos[0] - self.center) @ self.normal)

    def _chip_offset(self) -> np.ndarray:
        rot = facing_rotation(self.normal)
        return rot @ self.sensor_truth.chip_in_pad.position

    def _field_table(self):
        """Sticker field (base frame) at the chip against q: gap (> 0) or -compression."""
        st = self.sticker_truth
        face = st.spec.center
        off = self._chip_offset()
        gaps = np.r_[np.linspace(0.0, 2 * MM, 101)[1:], np.linspace(2 * MM, 60 * MM, 581)[1:]]
        b_gap = st.field(face + np.outer(gaps, self.normal) + off)
        deltas = np.linspace(0.0, self.load.delta_max, 91)
        b_delta = np.array([deformed_truth(st, self.mechanics, d).field(face - d * self.normal + off)
                            for d in deltas])
        q = np.r_[-deltas[::-1], gaps]
        return q, np.vstack([b_delta[::-1], b_gap])

    def sticker_field_at(self, q) -> np.ndarray:
        """Sticker field (N, 3) T in the base frame at the chip for pad positions q (N,) m."""
        q = np.asarray(q, float)
        if self._q_grid is None:
            return np.zeros((len(q), 3))
        return np.stack([np.interp(q, self._q_grid, self._b_grid[:, k]) for k in range(3)], axis=1)

    def _measure(self, times: np.ndarray):
        times = np.asarray(times, float)
        w = self.gripper.width_at(times)
        pos, rot = self.arm.poses_at(times)
        c = self.sensor_truth.chip_in_pad
        chip = pos + self.normal * (w / 2)[:, None] + rot @ c.position
        q = self.load.q_at(times)
        b = self.ambient.field_base(chip, times) + self.sticker_field_at(q)
        slipped = times >= self._lift_t
        if slipped.any() and self.sticker_truth is not None:  # the object stayed on the table
            b[slipped] = self.ambient.field_base(chip[slipped], times[slipped]) + \
                self.sticker_truth.field(chip[slipped] - self.normal * (self.load.offset + self.load.u))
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
            if not held:
                self._lift_t = t0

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
