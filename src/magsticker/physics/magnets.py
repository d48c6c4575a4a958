"""Magnets as small validated objects over the compiled kernels.

Each magnet has a body centre ``position`` (3,) m in the base frame and a
``rotation`` (3, 3) mapping its local frame to the base frame. Discs, rings and
rectangles are magnetized along their local z axis (through their thickness);
``polarization`` is J = mu0 * M in tesla, which is the paper's remanence Br.
A negative polarization flips the polarity.

    >>> from magsticker.physics import Disc
    >>> sticker = Disc(radius=0.01, thickness=0.002, polarization=0.004)
    >>> bz = sticker.field([0.0, 0.0, 0.001 + 0.005])[2]  # 5 mm above the face, T

Bad input raises :class:`magsticker.errors.ConfigError` with one message shape:
``Disc.radius must be a positive number of metres; instead received -0.01``.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import NoReturn, TypeVar

import numpy as np
from numpy.typing import ArrayLike

from ..errors import ConfigError
from ..units import MU0
from . import kernels

_ROTATION_TOL = 1e-9


# ------------------------------------------------------------------------ validation
def _fail(where: str, allowed: str, value: object) -> NoReturn:
    """Raise the one validation message of this module."""
    if isinstance(value, np.ndarray) and value.size > 9:
        shown = f"an array of shape {value.shape}"
    elif isinstance(value, np.ndarray):
        shown = np.array2string(value, separator=", ")
    else:
        shown = repr(value)
    raise ConfigError(f"{where} must be {allowed}; instead received {shown}")


def _real(where: str, value: object, allowed: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not np.isfinite(np.asarray(value)):
        _fail(where, allowed, value)
    return float(value)


def _positive(where: str, value: object) -> float:
    """A positive length in metres."""
    x = _real(where, value, "a positive number of metres")
    if x <= 0.0:
        _fail(where, "a positive number of metres", value)
    return x


def _vector(where: str, value: ArrayLike, unit: str) -> np.ndarray:
    """A finite 3-vector in ``unit``."""
    allowed = f"a sequence of 3 finite numbers in {unit}"
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(where, allowed, value)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        _fail(where, allowed, value)
    return np.ascontiguousarray(v)


def _rotation(where: str, value: ArrayLike | None) -> np.ndarray:
    """A proper rotation matrix (3, 3); None means identity."""
    if value is None:
        return np.eye(3)
    allowed = "None or a (3, 3) rotation matrix (orthonormal, determinant +1)"
    try:
        r = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        _fail(where, allowed, value)
    if r.shape != (3, 3) or not np.all(np.isfinite(r)):
        _fail(where, allowed, value)
    if np.abs(r.T @ r - np.eye(3)).max() > _ROTATION_TOL or np.linalg.det(r) < 0.0:
        _fail(where, allowed, value)
    return np.ascontiguousarray(r)


def _points(where: str, points: ArrayLike) -> tuple[np.ndarray, bool]:
    """Observers as a C-contiguous (N, 3) float array, and whether one (3,) point was given."""
    allowed = "an array of shape (3,) or (N, 3) of finite positions in metres"
    try:
        p = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        _fail(where, allowed, points)
    if p.shape == (3,):
        return np.ascontiguousarray(p.reshape(1, 3)), True
    if p.ndim != 2 or p.shape[1] != 3:
        _fail(where, allowed, p)
    if not np.all(np.isfinite(p)):
        _fail(where, allowed, p)
    return np.ascontiguousarray(p), False


def _out(b: np.ndarray, single: bool) -> np.ndarray:
    return b[0] if single else b


# --------------------------------------------------------------------------- magnets
@dataclass(frozen=True, eq=False, init=False)
class Disc:
    """A uniformly, axially magnetized cylinder (the paper's disc sticker).

    Attributes:
        radius: m.
        thickness: height along the local z axis, m.
        polarization: J along local +z, T (the paper's remanence Br).
        position: (3,) body centre in the base frame, m.
        rotation: (3, 3) local-to-base rotation; None for identity.
    """

    radius: float
    thickness: float
    polarization: float
    position: np.ndarray
    rotation: np.ndarray

    def __init__(self, radius: float, thickness: float, polarization: float,
                 position: ArrayLike = (0.0, 0.0, 0.0), rotation: ArrayLike | None = None):
        _set(self, "radius", _positive("Disc.radius", radius))
        _set(self, "thickness", _positive("Disc.thickness", thickness))
        _set(self, "polarization", _real("Disc.polarization", polarization, "a finite number of tesla"))
        _set(self, "position", _vector("Disc.position", position, "metres"))
        _set(self, "rotation", _rotation("Disc.rotation", rotation))

    @property
    def volume(self) -> float:
        """m^3."""
        return np.pi * self.radius**2 * self.thickness

    @property
    def moment(self) -> np.ndarray:
        """(3,) magnetic moment in the base frame, A m^2."""
        return self.rotation[:, 2] * (self.polarization / MU0 * self.volume)

    def field(self, points: ArrayLike) -> np.ndarray:
        """B (T) at base-frame points (3,) or (N, 3), m; same leading shape back."""
        p, single = _points("Disc.field points", points)
        b = kernels.disc_B_pose(p, self.position, self.rotation, self.radius, self.thickness, self.polarization)
        return _out(b, single)


@dataclass(frozen=True, eq=False, init=False)
class Ring:
    """A uniformly, axially magnetized ring (a disc with a coaxial hole).

    Attributes:
        inner_radius: hole radius, m (0 <= inner_radius < outer_radius).
        outer_radius: m.
        thickness: height along the local z axis, m.
        polarization: J along local +z, T.
        position: (3,) body centre in the base frame, m.
        rotation: (3, 3) local-to-base rotation; None for identity.
    """

    inner_radius: float
    outer_radius: float
    thickness: float
    polarization: float
    position: np.ndarray
    rotation: np.ndarray

    def __init__(self, inner_radius: float, outer_radius: float, thickness: float, polarization: float,
                 position: ArrayLike = (0.0, 0.0, 0.0), rotation: ArrayLike | None = None):
        outer = _positive("Ring.outer_radius", outer_radius)
        allowed = f"a number of metres, at least 0 and below Ring.outer_radius ({outer!r})"
        inner = _real("Ring.inner_radius", inner_radius, allowed)
        if not 0.0 <= inner < outer:
            _fail("Ring.inner_radius", allowed, inner_radius)
        _set(self, "inner_radius", inner)
        _set(self, "outer_radius", outer)
        _set(self, "thickness", _positive("Ring.thickness", thickness))
        _set(self, "polarization", _real("Ring.polarization", polarization, "a finite number of tesla"))
        _set(self, "position", _vector("Ring.position", position, "metres"))
        _set(self, "rotation", _rotation("Ring.rotation", rotation))

    @property
    def volume(self) -> float:
        """m^3."""
        return np.pi * (self.outer_radius**2 - self.inner_radius**2) * self.thickness

    @property
    def moment(self) -> np.ndarray:
        """(3,) magnetic moment in the base frame, A m^2."""
        return self.rotation[:, 2] * (self.polarization / MU0 * self.volume)

    def field(self, points: ArrayLike) -> np.ndarray:
        """B (T) at base-frame points (3,) or (N, 3), m; same leading shape back."""
        p, single = _points("Ring.field points", points)
        b = kernels.ring_B_pose(
            p, self.position, self.rotation, self.inner_radius, self.outer_radius, self.thickness, self.polarization
        )
        return _out(b, single)


@dataclass(frozen=True, eq=False, init=False)
class Rect:
    """A uniformly magnetized rectangular block (the drawer's sticker).

    Attributes:
        length: side along local x, m.
        width: side along local y, m.
        thickness: side along local z, m.
        polarization: (3,) J in the local frame, T; given as a number, it is along local +z
            (through the thickness).
        position: (3,) body centre in the base frame, m.
        rotation: (3, 3) local-to-base rotation; None for identity.
    """

    length: float
    width: float
    thickness: float
    polarization: np.ndarray
    position: np.ndarray
    rotation: np.ndarray

    def __init__(self, length: float, width: float, thickness: float, polarization: ArrayLike,
                 position: ArrayLike = (0.0, 0.0, 0.0), rotation: ArrayLike | None = None):
        _set(self, "length", _positive("Rect.length", length))
        _set(self, "width", _positive("Rect.width", width))
        _set(self, "thickness", _positive("Rect.thickness", thickness))
        j = polarization
        if np.ndim(j) == 0:
            j = (0.0, 0.0, _real("Rect.polarization", j, "a finite number of tesla or 3 of them"))
        _set(self, "polarization", _vector("Rect.polarization", j, "tesla"))
        _set(self, "position", _vector("Rect.position", position, "metres"))
        _set(self, "rotation", _rotation("Rect.rotation", rotation))

    @property
    def volume(self) -> float:
        """m^3."""
        return self.length * self.width * self.thickness

    @property
    def moment(self) -> np.ndarray:
        """(3,) magnetic moment in the base frame, A m^2."""
        return self.rotation @ self.polarization * (self.volume / MU0)

    def field(self, points: ArrayLike) -> np.ndarray:
        """B (T) at base-frame points (3,) or (N, 3), m; same leading shape back."""
        p, single = _points("Rect.field points", points)
        b = kernels.cuboid_B_pose(
            p, self.position, self.rotation, self.length, self.width, self.thickness, self.polarization
        )
        return _out(b, single)


@dataclass(frozen=True, eq=False, init=False)
class Dipole:
    """A point dipole.

    Attributes:
        moment: (3,) magnetic moment in the base frame, A m^2.
        position: (3,) base frame, m.
    """

    moment: np.ndarray
    position: np.ndarray

    def __init__(self, moment: ArrayLike, position: ArrayLike = (0.0, 0.0, 0.0)):
        _set(self, "moment", _vector("Dipole.moment", moment, "A m^2"))
        _set(self, "position", _vector("Dipole.position", position, "metres"))

    volume = 0.0  #: m^3

    def field(self, points: ArrayLike) -> np.ndarray:
        """B (T) at base-frame points (3,) or (N, 3), m; infinite at the dipole."""
        p, single = _points("Dipole.field points", points)
        return _out(kernels.dipole_B(p - self.position, self.moment), single)


Magnet = Disc | Ring | Rect | Dipole


class MagnetGroup:
    """Several magnets whose fields add (a sticker made of layers and clumps).

    The members are packed once into arrays per kind (discs, with each ring as an
    outer disc plus an opposite inner one; cuboids; dipoles), so ``field`` makes
    at most three compiled calls however many members there are.
    """

    def __init__(self, magnets: Iterable[Magnet | MagnetGroup]):
        items = list(magnets)
        for i, m in enumerate(items):
            if not isinstance(m, (Disc, Ring, Rect, Dipole, MagnetGroup)):
                _fail(f"MagnetGroup item {i}", "a Disc, Ring, Rect, Dipole or MagnetGroup", m)
        self._magnets = tuple(items)
        self._packed = _pack(_flatten(self._magnets))

    @property
    def magnets(self) -> tuple[Magnet | MagnetGroup, ...]:
        """The members, as given."""
        return self._magnets

    def __len__(self) -> int:
        return len(self._magnets)

    def __iter__(self) -> Iterator[Magnet | MagnetGroup]:
        return iter(self._magnets)

    def __repr__(self) -> str:
        return f"MagnetGroup({list(self._magnets)!r})"

    @property
    def volume(self) -> float:
        """Summed volume, m^3."""
        return float(sum(m.volume for m in self._magnets))

    @property
    def moment(self) -> np.ndarray:
        """(3,) summed moment in the base frame, A m^2."""
        total = np.zeros(3)
        for m in self._magnets:
            total += m.moment
        return total

    def field(self, points: ArrayLike) -> np.ndarray:
        """Summed B (T) at base-frame points (3,) or (N, 3), m."""
        p, single = _points("MagnetGroup.field points", points)
        discs, cuboids, dipoles = self._packed
        total = np.zeros_like(p)
        if discs is not None:
            total += kernels.discs_B_pose(p, *discs)
        if cuboids is not None:
            total += kernels.cuboids_B_pose(p, *cuboids)
        if dipoles is not None:
            total += kernels.dipoles_B(p, *dipoles)
        return _out(total, single)


def _flatten(magnets: Iterable[Magnet | MagnetGroup]) -> Iterator[Magnet]:
    for m in magnets:
        if isinstance(m, MagnetGroup):
            yield from _flatten(m.magnets)
        else:
            yield m


_Columns = tuple[np.ndarray, ...] | None  #: kernel arguments of one kind, None if there is none


def _pack(magnets: Iterable[Magnet]) -> tuple[_Columns, _Columns, _Columns]:
    """Kernel arguments (or None) for the discs, cuboids and dipoles among ``magnets``."""
    discs: list[tuple[object, ...]] = []
    cuboids: list[tuple[object, ...]] = []
    dipoles: list[tuple[object, ...]] = []
    for m in magnets:
        if isinstance(m, Disc):
            discs.append((m.position, m.rotation, m.radius, m.thickness, m.polarization))
        elif isinstance(m, Ring):
            discs.append((m.position, m.rotation, m.outer_radius, m.thickness, m.polarization))
            if m.inner_radius > 0.0:
                discs.append((m.position, m.rotation, m.inner_radius, m.thickness, -m.polarization))
        elif isinstance(m, Rect):
            cuboids.append((m.position, m.rotation, (m.length, m.width, m.thickness), m.polarization))
        else:
            dipoles.append((m.position, m.moment))

    def columns(rows: list[tuple[object, ...]]) -> _Columns:
        if not rows:
            return None
        return tuple(np.ascontiguousarray(np.array(col, dtype=float)) for col in zip(*rows))

    return columns(discs), columns(cuboids), columns(dipoles)


def _set(obj: object, name: str, value: object) -> None:
    object.__setattr__(obj, name, value)


_Piece = TypeVar("_Piece", bound="Disc | Ring | Rect")


def trusted(cls: type[_Piece], **fields: object) -> _Piece:
    """A ``Disc``, ``Ring`` or ``Rect`` from fields already in its checked form (floats; a
    (3,) float position; a (3, 3) rotation; a Rect's polarization a (3,) vector), without
    the checks: for code that builds thousands of pieces a step from checked inputs (a
    deformed sticker). Give every field."""
    obj = object.__new__(cls)
    for name, value in fields.items():
        _set(obj, name, value)
    return obj
