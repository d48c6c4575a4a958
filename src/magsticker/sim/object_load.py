"""Sticker, body and hand as series springs between the fingers of the simulated gripper.

:class:`ObjectLoad` is the :class:`~magsticker.sim.gripper.FingerLoad` of a grasp: past first
contact the squeeze of the hand's opening goes into the sticker's compression (with its
hysteresis and relaxation), the body's deformation and the hand's own deflection, one force
through all three. An object off the grasp centre is first pushed across the table by one
finger (against table friction) until the other touches (the pinch); the hand itself may move
along the closing axis while it closes (``hand_shift``). Simulation truth: no estimator reads
it. The model and why: docs/notes/design-contact.md.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Callable

import numpy as np

from ..errors import ConfigError
from ..physics.mechanics import StickerMechanics
from .grasp_objects import GRAVITY, SOLID_STIFFNESS, TABLE_FRICTION, GraspObject
from .gripper import HAND_STIFFNESS, interp_history, interp_one

MAX_STRAIN = 0.9  #: the sticker's compression is tabulated up to this fraction of its thickness
SLIDE_BRACKET = 1e-3  #: relative half-width of the sliding squeeze's first bracket, around the last one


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


def _first_true(n: int, past: Callable[[int], bool], hint: int = -1) -> int:
    """The first index in [0, n) where the monotone test ``past`` holds, ``n`` if none;
    ``hint`` (an earlier answer) is tried first, then bisection."""
    if 0 < hint <= n and not past(hint - 1) and (hint == n or past(hint)):
        return hint
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if past(mid):
            hi = mid
        else:
            lo = mid + 1
    return lo


def _linspace_at(lo: float, hi: float, n: int, i: int) -> float:
    """``np.linspace(lo, hi, n)[i]``, in its operations (``i * step + lo``, the last ``hi``)."""
    return hi if i == n - 1 else i * ((hi - lo) / (n - 1)) + lo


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
                 hand_shift: Callable[[float], float] | None = None):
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
            self._grid_list, self._fe_list = self._grid.tolist(), self._fe.tolist()
        #: the force at which a soft body's walls meet, N (None: a rigid body)
        self._f_walls = None if not np.isfinite(obj.stiffness) else obj.stiffness * obj.collapse
        self._cell = -1  #: the table cell of the last split (where the next one starts looking)
        self.delta = 0.0  #: sticker compression now, m
        self.deformation = 0.0  #: body deformation now, m
        self.max_deformation = 0.0  #: largest body deformation so far, m
        self.force = 0.0
        self.t_hist: list[float] = []
        self.q_hist: list[float] = []
        self._version = 0  #: counts the settles: a resolve depends on the state they leave
        self._memo: tuple | None = None  #: (width, shift, version) and that resolve's result
        self._trial_t: float | None = None  #: the time of the trials since the last settle, s
        self._slide_guess: float | None = None  #: the last sliding squeeze found, m

    def _rest(self, f):
        """Deformation, m, of everything in series with the sticker (body and hand) at ``f`` N."""
        return self.obj.body_deformation(f) + self.hand_compliance * np.maximum(f, 0.0)

    # -- one number at a time: the vectorized methods' operations, in plain floats ------
    def _fe_at(self, d: float) -> float:
        """``np.interp(d, grid, fe)``: the sticker's static force at compression ``d`` m, N."""
        v = interp_one(d, self._grid_list, self._fe_list)
        return v if v is not None and not math.isnan(v) else float(np.interp(d, self._grid, self._fe))

    def _force_at(self, d: float, fe: float, mult: float, visc: float) -> float:
        """The sticker's force, N, at compression ``d`` m whose static force is ``fe`` N, with
        the hysteresis factor ``mult`` and the viscous overstress ``visc`` N (past the table's
        end the solid's stiffness)."""
        return mult * fe + visc + SOLID_STIFFNESS * max(d - self.delta_max, 0.0)

    def _body_at(self, f: float) -> float:
        """``obj.body_deformation(f)``, m."""
        fp = max(f, 0.0)
        if self._f_walls is None:  # a rigid body
            return fp / SOLID_STIFFNESS
        return fp / self.obj.stiffness if fp <= self._f_walls else \
            self.obj.collapse + (fp - self._f_walls) / SOLID_STIFFNESS

    def _total_at(self, d: float, fe: float, mult: float, visc: float) -> float:
        """``d`` plus the body's and the hand's deformation (``_rest``) under the sticker's
        force at compression ``d`` m, whose static force there is ``fe`` N."""
        f = self._force_at(d, fe, mult, visc)
        return d + (self._body_at(f) + self.hand_compliance * max(f, 0.0))

    def _split(self, squeeze: float, mult: float, visc: float) -> float:
        """Sticker compression delta m at which delta plus the body's and the hand's
        deformation under the sticker's force makes up ``squeeze`` m."""
        if self.mech is None:
            return 0.0

        def total(d: float) -> float:  # squeeze taken up with the sticker at compression d (increasing in d)
            return self._total_at(d, self._fe_at(d), mult, visc)

        if squeeze <= 0 or total(0.0) > squeeze:  # none, or the body and hand alone take it all
            return 0.0
        # bracket on the sticker's table, then on 64 points of that cell (a bisection on each);
        # within the last cell (28 nm) the total is linear but where the body's walls meet
        lo, hi = 0.0, float(squeeze)
        grid, fe = self._grid_list, self._fe_list
        n = bisect_left(grid, hi)  # the table's points below hi
        j = _first_true(len(grid), lambda i: self._total_at(grid[i], fe[i], mult, visc) > squeeze,
                        self._cell) if n else 0
        self._cell = j
        if j < n:  # j > 0: total(0) <= squeeze
            lo, hi = grid[j - 1], grid[j]
        else:
            lo = grid[n - 1]
        a, b = lo, hi
        j = _first_true(65, lambda i: total(_linspace_at(a, b, 65, i)) > squeeze)
        if j < 65:
            lo, hi = _linspace_at(a, b, 65, j - 1), _linspace_at(a, b, 65, j)
        else:
            lo = _linspace_at(a, b, 65, 64)
        g_lo, g_hi = total(lo), total(hi)
        if not g_hi > g_lo:
            return 0.5 * (lo + hi)
        return lo + (squeeze - g_lo) * (hi - lo) / (g_hi - g_lo)

    def _bare_force(self, squeeze: float) -> float:
        """Force, N, of body and hand in series at ``squeeze`` m (no sticker)."""
        hi = float(self.obj.body_force(squeeze))  # the body alone is stiffer
        return _bisect(lambda f: self._rest(f) > squeeze, 0.0, hi, 60)

    def _force(self, squeeze: float) -> tuple[float, float, float]:
        if squeeze <= 0:
            return 0.0, 0.0, 0.0
        if self.mech is None:
            f = self._bare_force(squeeze)
            return 0.0, float(self.obj.body_deformation(f)), f
        # the hysteresis state depends on where the sticker goes, which depends on it: a
        # first split with the whole squeeze as the sticker's, then one with that split's
        mult, visc = map(float, self.mech.trial_state(min(squeeze, self.delta_max)))
        delta = self._split(squeeze, mult, visc)
        mult, visc = map(float, self.mech.trial_state(min(delta, self.delta_max)))
        delta = self._split(squeeze, mult, visc)
        f = float(self._force_at(delta, self._fe_at(delta), mult, visc))
        return delta, self._body_at(f), f

    def _slide_squeeze(self, hi: float) -> float:
        """Squeeze of the sticker side, m in [0, hi], whose force is the sliding force: the
        force is monotone in the squeeze, so a bracketing secant (Illinois) finds it in a
        few evaluations, to 1e-13 m (bisection if it does not), from a bracket around the
        last answer where that holds one."""
        f_of = lambda c: self._force(c)[2] - self.f_slide
        a, b = 0.0, float(hi)
        fa: float | None = None
        fb: float | None = None
        g = self._slide_guess  # the last answer: the squeeze changes little from one step to the next
        if g is not None and 0.0 < g < b:
            span = max(SLIDE_BRACKET * g, 1e-12)
            lo, up = max(g - span, 0.0), min(g + span, b)
            f_lo, f_up = f_of(lo), f_of(up)
            if f_lo > 0:  # below the bracket
                b, fb = lo, f_lo
            elif f_up <= 0:  # above it
                a, fa = up, f_up
            else:
                a, b, fa, fb = lo, up, f_lo, f_up
        if fa is None:
            fa = f_of(a)
            if fa > 0:
                return a
        if fb is None:
            fb = f_of(b)
            if fb <= 0:
                return b
        self._slide_guess = c = self._illinois(f_of, a, b, fa, fb)
        return c

    @staticmethod
    def _illinois(f_of, a: float, b: float, fa: float, fb: float) -> float:
        """The root of the increasing ``f_of`` in [a, b] (fa <= 0 < fb) to 1e-13 m."""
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
        q m) at finger opening ``width`` from the present state (the gripper tries a width,
        then settles there: the second resolve is the first's)."""
        key = (width, self._c, self._version)
        if self._memo is None or self._memo[0] != key:
            self._memo = (key, self._resolve_now(width))
        return self._memo[1]

    def _resolve_now(self, width: float):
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
        """The hand's shift at ``t`` s; trials and the settle that ends them at the same time
        share one (nothing moves the hand between them: they are one integration step)."""
        if self.hand_shift is not None and t is not None and t != self._trial_t:
            self._c = float(self.hand_shift(t))

    def trial_force(self, width: float, t: float | None = None) -> float:
        self._shift_to(t)
        self._trial_t = t
        return self._resolve(width)[2]

    def settle(self, width: float, t: float, dt: float) -> float:
        self._shift_to(t)
        self._trial_t = None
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
        self._version += 1
        self.t_hist.append(t)
        self.q_hist.append(q)
        return f

    def q_at(self, times) -> np.ndarray:
        """Pad position above the undeformed sticker face (N,) m at ``times``: the gap before
        contact, minus the compression in contact."""
        return interp_history(times, self.t_hist, self.q_hist)
