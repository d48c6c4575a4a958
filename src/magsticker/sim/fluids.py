"""Flow models for the ketchup and pipette tasks, driven by the physics world.

The world's side of the two tasks (simulation truth): from how far the grasp deforms an
object in the MuJoCo world, how much fluid left it. Task logic never reads them; only the
scoring does. :class:`KetchupBottle` is a Bingham plastic behind a slit valve, pressed by
the bottle's sprung walls and its own weight (a bottle standing on its cap), its fill and
rheology drawn per trial (:func:`draw_ketchup`); :class:`PipetteBulb` displaces volume linearly in its
squeeze and sheds drops from its tip (`drops.DropPhysics`: Tate's law, varying), a
held-back drop joining the next; opening in air draws the pendant back, then an air plug
that stays in the narrow tip and goes out first (so a wobbling squeeze pumps nothing).
:class:`Beaker` catches them. Volumes in m^3 inside; mL only in reports. The models, their
numbers and where they come from: docs/notes/2026-12-14-simulated-fluids.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from .drops import DropPhysics

ML = 1e-6  #: one millilitre in m^3
GRAM = 1e-3  #: one gram in kg

# -- ketchup ------------------------------------------------------------------------
KETCHUP_DENSITY = 1100.0  #: kg/m^3
KETCHUP_YIELD_STRESS = 25.0  #: Pa
KETCHUP_PLASTIC_VISCOSITY = 0.5  #: Pa s
YIELD_STRESS_RANGE = (15.0, 35.0)  #: Pa, a trial's ketchup
PLASTIC_VISCOSITY_RANGE = (0.35, 0.65)  #: Pa s, a trial's ketchup
CONTENTS_RANGE = (0.15, 0.35)  #: kg in the bottle at a trial's start
NOZZLE_RADIUS = 2.5e-3  #: m
NOZZLE_LENGTH = 10e-3  #: m
VALVE_PRESSURE = 2750.0  #: Pa, slit valve opening pressure
BOTTLE_BORE = math.pi * 0.028**2  #: m^2, the contents' cross-section above the valve
GRAVITY = 9.81  #: m/s^2

# -- pipette ------------------------------------------------------------------------
BULB_FULL_VOLUME = 1.0 * ML  #: m^3 displaced at the sleeve's full travel
DROP_RESIDUAL = 0.1  #: fraction of a drop volume left at the tip after it falls
SLEEVE_CONTACT_AREA = 0.017 * 0.014  #: m^2, the bulb's diameter (17 mm) times the sleeve's height (14 mm)
DENT_VOLUME_FACTOR = 1.0  #: displaced volume / (area * squeeze): a thin-walled tube pressed flat by
#: delta loses about its diameter times delta of cross-section (not only the dent under the pad)


def bulb_volume(travel: float, area: float = SLEEVE_CONTACT_AREA, factor: float = DENT_VOLUME_FACTOR) -> float:
    """Volume (m^3) the pipette's bulb displaces when the pad squeezes it by ``travel`` m:
    ``area`` (m^2; the bulb's diameter times the squeezed height) times the squeeze, times
    ``factor``. A thin-walled tube pressed flat by delta loses about diameter * delta of its
    cross-section. The MuJoCo pipette: 0.24 mL per mm of the sleeve's compression (the
    earlier 0.084 mL/mm, the dent under the pad alone, drew up at most 0.18 mL)."""
    return factor * _positive("bulb_volume area", area, "m^2") * _positive("bulb_volume travel", travel, "m")


def _positive(name: str, value: float, unit: str) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{name} must be a positive number ({unit}); got {value!r}")
    return v


@dataclass
class KetchupBottle:
    """A squeeze bottle of ketchup standing on its valve; see the module docstring.

    Args:
        wall_stiffness: each wall's spring, N/m (the MJCF's ``ketchup`` walls: 4000).
        wall_area: area the contents push on, m^2.
        contents: ketchup in the bottle, kg; its weight presses on the valve over ``bore``, m^2.
        density: kg/m^3. yield_stress: Pa. plastic_viscosity: Pa s.
        nozzle_radius, nozzle_length: m. valve_pressure: Pa.
    """

    wall_stiffness: float = 4000.0
    wall_area: float = 2 * 0.7 * 0.030 * (0.17 - 0.012)
    contents: float = 0.250
    bore: float = BOTTLE_BORE
    density: float = KETCHUP_DENSITY
    yield_stress: float = KETCHUP_YIELD_STRESS
    plastic_viscosity: float = KETCHUP_PLASTIC_VISCOSITY
    nozzle_radius: float = NOZZLE_RADIUS
    nozzle_length: float = NOZZLE_LENGTH
    valve_pressure: float = VALVE_PRESSURE
    dispensed: float = field(default=0.0, init=False)  #: kg since the start

    def __post_init__(self):
        for name, unit in (("wall_stiffness", "N/m"), ("wall_area", "m^2"), ("bore", "m^2"), ("density", "kg/m^3"),
                           ("plastic_viscosity", "Pa s"), ("nozzle_radius", "m"), ("nozzle_length", "m")):
            _positive(f"KetchupBottle.{name}", getattr(self, name), unit)
        if self.contents < 0 or self.yield_stress < 0 or self.valve_pressure < 0:
            raise ConfigError("KetchupBottle contents (kg), yield_stress (Pa) and valve_pressure (Pa) "
                              f"must be >= 0; got {self.contents}, {self.yield_stress}, {self.valve_pressure}")

    @property
    def opening_pressure(self) -> float:
        """Gauge pressure at the valve below which nothing flows, Pa."""
        return self.valve_pressure + 2 * self.yield_stress * self.nozzle_length / self.nozzle_radius

    @property
    def head(self) -> float:
        """The contents' own weight on the valve, Pa (it falls as the bottle empties)."""
        return GRAVITY * self.contents / self.bore

    @property
    def conductance(self) -> float:
        """Volume flow per pascal of excess pressure, m^3/(s Pa)."""
        return math.pi * self.nozzle_radius**4 / (8 * self.plastic_viscosity * self.nozzle_length)

    def pressure(self, wall_deflections) -> float:
        """Contents' gauge pressure, Pa, from the walls' deflections (m, inward positive)."""
        x = [max(float(v), 0.0) for v in wall_deflections]
        return self.wall_stiffness * sum(x) / len(x) / self.wall_area

    def mass_flow(self, pressure: float) -> float:
        """Mass flow out of the nozzle, kg/s, at the squeeze's gauge ``pressure`` Pa (the
        contents' head adds to it at the valve)."""
        excess = pressure + self.head - self.opening_pressure
        if excess <= 0 or self.contents <= 0:
            return 0.0
        return self.density * self.conductance * excess

    def step(self, wall_deflections, dt: float) -> float:
        """Advance ``dt`` s at the given wall deflections (m); mass dispensed, kg."""
        dm = min(self.mass_flow(self.pressure(wall_deflections)) * dt, self.contents)
        self.contents -= dm
        self.dispensed += dm
        return dm


def draw_ketchup(rng: np.random.Generator) -> KetchupBottle:
    """One trial's bottle: its fill in ``CONTENTS_RANGE``, its ketchup's yield stress and
    plastic viscosity in ``YIELD_STRESS_RANGE`` and ``PLASTIC_VISCOSITY_RANGE``."""
    return KetchupBottle(contents=float(rng.uniform(*CONTENTS_RANGE)),
                         yield_stress=float(rng.uniform(*YIELD_STRESS_RANGE)),
                         plastic_viscosity=float(rng.uniform(*PLASTIC_VISCOSITY_RANGE)))


@dataclass
class PipetteBulb:
    """A 10 mL transfer pipette's bulb and tip; see the module docstring for the model.

    Args:
        max_compression: the sleeve's full travel, m (the MJCF sleeve's joint limit).
        full_volume: volume displaced at full travel, m^3.
        physics: the liquid and tip the drops fall from (`drops.DropPhysics`).
        residual: fraction of a drop's volume left at the tip after it falls.
        rng: draws each drop's variation and satellite (None: every drop the static one).
    """

    max_compression: float = 1.0e-3
    full_volume: float = BULB_FULL_VOLUME
    physics: DropPhysics = field(default_factory=DropPhysics)
    residual: float = DROP_RESIDUAL
    rng: np.random.Generator | None = None
    liquid: float = field(default=0.0, init=False)  #: m^3 inside (drawn up, not yet out)
    pendant: float = field(default=0.0, init=False)  #: m^3 hanging at the tip
    air: float = field(default=0.0, init=False)  #: m^3 of air drawn into the tip (pushed out first)
    drops: list = field(default_factory=list, init=False)  #: (t s, volume m^3) of each drop
    in_liquid: bool = field(default=False, init=False)  #: tip dipped in the beaker
    _last: float | None = field(default=None, init=False)
    _threshold: float = field(default=0.0, init=False)  #: m^3 at which the next drop starts to fall
    _falls_at: float | None = field(default=None, init=False)  #: s, when the falling drop's neck pinches off

    def __post_init__(self):
        _positive("PipetteBulb.max_compression", self.max_compression, "m")
        _positive("PipetteBulb.full_volume", self.full_volume, "m^3")
        if not 0 <= self.residual < 1:
            raise ConfigError(f"PipetteBulb.residual must be in [0, 1); got {self.residual}")
        self._threshold = self.physics.threshold(self.rng)

    @property
    def drop_volume(self) -> float:
        """The static drop volume (Tate's law, Harkins-Brown), m^3."""
        return self.physics.static_volume()

    def displaced(self, compression: float) -> float:
        """Volume the bulb displaces at sleeve ``compression`` m, m^3."""
        c = min(max(float(compression), 0.0), self.max_compression)
        return self.full_volume * c / self.max_compression

    def step(self, compression: float, t: float) -> None:
        """Follow the sleeve to ``compression`` m at time ``t`` s."""
        v = self.displaced(compression)
        if self._last is None:
            self._last = v
            return
        dv, self._last = v - self._last, v
        if self.in_liquid:
            if dv < 0:  # the bulb re-expands: liquid drawn in
                self.liquid += -dv
            else:  # squeezing in the liquid: air, then liquid, pushed back out
                self.liquid = max(self.liquid - max(dv - self.air, 0.0), 0.0)
            self.pendant, self.air, self._falls_at = 0.0, 0.0, None
            return
        if dv > 0:  # squeezing in air: the air plug in the tip goes out first, then liquid
            dv -= (a := min(dv, self.air))
            self.air -= a
            out = min(dv, self.liquid)
            self.liquid -= out
            self.pendant += out
        elif dv < 0:  # re-expanding draws the pendant back (unless it is falling), then air
            back = 0.0 if self._falls_at is not None else min(-dv, self.pendant)
            self.pendant -= back
            self.liquid += back
            self.air += -dv - back
        self._drip(float(t))

    def _drip(self, t: float) -> None:
        """A pendant past the threshold starts to fall; what is pushed out until its neck
        pinches off joins it. The drop takes what hung then, less the residual (a pendant
        that grew without falling adds its volume to the next drop)."""
        if self._falls_at is None and self.pendant >= self._threshold:
            self._falls_at = t + self.physics.neck_time()
        if self._falls_at is None or t < self._falls_at:
            return
        keep = self.residual * self._threshold
        body = max(self.pendant - keep, 0.0)
        satellite = min(self.physics.satellite_fraction(self.rng) * body, keep)
        self.drops.append((t, body + satellite))
        self.pendant = self.pendant - body - satellite
        self._falls_at = None
        self._threshold = self.physics.threshold(self.rng)

    def dispensed_since(self, t0: float, t1: float = math.inf) -> float:
        """Volume of the drops that fell in [t0, t1) s, m^3."""
        return sum(v for t, v in self.drops if t0 <= t < t1)


# -- hooks into the MuJoCo world (simulation truth) -------------------------------------
KETCHUP_WALLS = ("ketchup_wall_minus_squeeze", "ketchup_wall_plus_squeeze")
MJCF_CONTENTS = 0.300  #: kg of ketchup the MJCF's bottle core weighs with
PIPETTE_JOINT = "sticker_pipette_compression"


@dataclass(frozen=True)
class Beaker:
    """Where the pipette's tip is in the liquid: a vertical cylinder of liquid.

    Attributes:
        centre: (x, y) of the beaker's axis, m, base frame.
        radius: m. level: z of the liquid surface, m. bottom: z of its bottom, m.
    """

    centre: tuple
    radius: float = 0.04
    level: float = 0.05
    bottom: float = 0.0

    def contains(self, point) -> bool:
        dx, dy = point[0] - self.centre[0], point[1] - self.centre[1]
        return dx * dx + dy * dy <= self.radius**2 and self.bottom <= point[2] <= self.level


def attach_ketchup(world, bottle: KetchupBottle, body: str = "ketchup_core") -> KetchupBottle:
    """Run ``bottle`` after every physics step of a ``MujocoWorld`` from its wall joints;
    the bottle's core weighs what ``bottle`` holds and loses the dispensed mass. Returns ``bottle``."""
    import mujoco

    m = world.model
    geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, body)
    if geom < 0:
        raise ConfigError(f"attach_ketchup: no geom {body!r} in the world; build it with 'ketchup'")
    bid = int(m.geom_bodyid[geom])
    mjcf_mass = float(m.body_mass[bid])
    mass0 = max(mjcf_mass + bottle.contents - MJCF_CONTENTS, 0.2 * mjcf_mass)  # this bottle's fill
    m.body_mass[bid] = mass0
    m.body_inertia[bid] *= mass0 / mjcf_mass
    start = bottle.dispensed
    dt = world.timestep
    adr = [_qpos_adr(world, j) for j in KETCHUP_WALLS]
    qpos = world.data.qpos

    def hook(t: float) -> None:
        x = [qpos[a] for a in adr]
        if bottle.step(x, dt) > 0:
            m.body_mass[bid] = max(mass0 - (bottle.dispensed - start), 0.2 * mass0)

    world.add_post_step(hook)
    return bottle


def attach_pipette(world, bulb: PipetteBulb, beaker: Beaker, body: str = "pipette") -> PipetteBulb:
    """Run ``bulb`` after every physics step of a ``MujocoWorld``: its sleeve compression
    drives the bulb; the tip (the pipette body's origin, its lower end) is in the liquid
    while inside ``beaker``. Returns ``bulb``."""
    import mujoco

    adr = _qpos_adr(world, PIPETTE_JOINT)
    bid = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_BODY, body)
    if bid < 0:
        raise ConfigError(f"attach_pipette: no body {body!r} in the world; build it with 'pipette'")
    d = world.data

    def hook(t: float) -> None:
        bulb.in_liquid = beaker.contains(d.xpos[bid])
        bulb.step(d.qpos[adr], t)

    world.add_post_step(hook)
    return bulb


def _qpos_adr(world, joint: str) -> int:
    import mujoco

    j = mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    if j < 0:
        raise ConfigError(f"no joint {joint!r} in the world; build it with the object that has it")
    return int(world.model.jnt_qposadr[j])
