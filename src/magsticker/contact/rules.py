"""Stop rules: small composable conditions on a stream of field samples.

A rule reads one scalar channel of the field (a :class:`Channel`: Bz, |B|, a
projection; tesla) and says, sample by sample, whether its condition holds::

    rule = RiseAboveMin(ut(13)) | Settled(10, ut(1))
    rule.reset()
    for s in samples:
        if rule.update(s.t, s.field, s.saturated):
            break
    index = rule.evaluate(times, fields)   # the same on a recorded trace

``update`` costs O(1) per sample. Combinators ``&``, ``|``, ``~`` (and :class:`AllOf`,
:class:`AnyOf`, :class:`Not`) update every child on every sample, so each keeps its
own state consistent. A saturated or non-finite sample raises
:class:`~magsticker.errors.SaturationError` and leaves every state unchanged: a
reading that is not the field never triggers a stop.
"""

from __future__ import annotations

import abc
from collections import deque

import numpy as np

from ..errors import ConfigError, SaturationError


class Channel:
    """One scalar out of a field sample (3,) T: a projection, or the magnitude.

    Use the constructors :meth:`bz`, :meth:`axis`, :meth:`projection`, :meth:`norm`.
    """

    def __init__(self, name: str, direction=None):
        self.name = name
        self._u = None if direction is None else np.asarray(direction, float)
        if self._u is not None:
            n = np.linalg.norm(self._u)
            if self._u.shape != (3,) or not n > 0:
                raise ConfigError(f"Channel direction must be a nonzero (3,) vector; got {direction}")
            self._u = self._u / n

    @classmethod
    def bz(cls) -> Channel:
        return cls("Bz", (0.0, 0.0, 1.0))

    @classmethod
    def axis(cls, i: int) -> Channel:
        if i not in (0, 1, 2):
            raise ConfigError(f"Channel.axis takes 0, 1 or 2; got {i}")
        return cls("B" + "xyz"[i], np.eye(3)[i])

    @classmethod
    def projection(cls, direction, name: str | None = None) -> Channel:
        """The field along a unit ``direction`` (3,) in the chip frame."""
        return cls(name or f"B.{np.round(direction, 3).tolist()}", direction)

    @classmethod
    def norm(cls) -> Channel:
        return cls("|B|")

    def __call__(self, field) -> float:
        """The channel's value, T, of ``field``: (3,) T, or a scalar T taken as is."""
        f = np.asarray(field, float)
        if f.ndim == 0:
            return float(f)
        return float(np.linalg.norm(f)) if self._u is None else float(f @ self._u)

    def values(self, fields) -> np.ndarray:
        """Channel values (N,) T of fields (N, 3) or (N,) T."""
        f = np.asarray(fields, float)
        if f.ndim == 1:
            return f
        return np.linalg.norm(f, axis=1) if self._u is None else f @ self._u


def _ut(x) -> str:
    return f"{x * 1e6:.3g} uT"


class Rule(abc.ABC):
    """A condition on the stream of samples."""

    channel: Channel

    def reset(self) -> None:
        """Forget every sample seen."""
        self._reset()

    def update(self, t: float, field, saturated: bool = False) -> bool:
        """Take one sample (``t`` s, ``field`` (3,) or scalar T); True if the condition holds."""
        x = self._check(t, field, saturated)
        return self._step(t, x)

    def evaluate(self, times, fields, saturated=None) -> int | None:
        """Index of the first sample of a recorded trace where the rule holds, or None.

        Starts from a reset state and leaves the state after the trace's last sample read.
        """
        self.reset()
        sat = np.zeros(len(times), bool) if saturated is None else np.asarray(saturated, bool)
        fields = np.asarray(fields, float)
        for i, t in enumerate(np.asarray(times, float)):
            if self.update(t, fields[i], bool(sat[i])):
                return i
        return None

    def _check(self, t, field, saturated):
        if saturated:
            raise SaturationError(f"saturated sample at t = {t:.4f} s given to rule '{self.describe()}': "
                                  "a saturated reading is not the field; back off or lower the gain")
        x = self._value(field)
        if not (np.isfinite(x) and np.isfinite(t)):
            raise SaturationError(f"non-finite sample (t = {t}, value = {x}) given to rule '{self.describe()}'")
        return x

    def _value(self, field):
        return self.channel(field)

    @abc.abstractmethod
    def _reset(self) -> None: ...

    @abc.abstractmethod
    def _step(self, t: float, x: float) -> bool: ...

    @abc.abstractmethod
    def describe(self) -> str:
        """The rule in human units."""

    def __and__(self, other: Rule) -> AllOf:
        return AllOf(self, other)

    def __or__(self, other: Rule) -> AnyOf:
        return AnyOf(self, other)

    def __invert__(self) -> Not:
        return Not(self)

    def __repr__(self) -> str:
        return f"<{type(self).__name__}: {self.describe()}>"


def _positive(name, x):
    if not (np.isfinite(x) and x > 0):
        raise ConfigError(f"{name} must be > 0; got {x}")
    return float(x)


class RiseAboveMin(Rule):
    """Holds once the channel rose ``delta`` T above its running minimum (the authors' rule)."""

    def __init__(self, delta: float, channel: Channel | None = None):
        self.delta = _positive("RiseAboveMin.delta (T)", delta)
        self.channel = channel or Channel.bz()
        self._reset()

    def _reset(self):
        self._min = np.inf

    def _step(self, t, x):
        self._min = min(self._min, x)
        return x - self._min >= self.delta

    def describe(self):
        return f"{self.channel.name} rose {_ut(self.delta)} above its running minimum"


class FallBelowMax(Rule):
    """Holds once the channel fell ``delta`` T below its running maximum."""

    def __init__(self, delta: float, channel: Channel | None = None):
        self.delta = _positive("FallBelowMax.delta (T)", delta)
        self.channel = channel or Channel.bz()
        self._reset()

    def _reset(self):
        self._max = -np.inf

    def _step(self, t, x):
        self._max = max(self._max, x)
        return self._max - x >= self.delta

    def describe(self):
        return f"{self.channel.name} fell {_ut(self.delta)} below its running maximum"


class ChangeFrom(Rule):
    """Holds once the channel moved ``delta`` T from a baseline (the first sample if None).

    ``direction`` +1 counts only rises, -1 only falls, 0 either.
    """

    def __init__(self, delta: float, baseline: float | None = None, direction: int = 0,
                 channel: Channel | None = None):
        self.delta = _positive("ChangeFrom.delta (T)", delta)
        if direction not in (-1, 0, 1):
            raise ConfigError(f"ChangeFrom.direction must be -1, 0 or +1; got {direction}")
        self.baseline, self.direction = baseline, direction
        self.channel = channel or Channel.bz()
        self._reset()

    def _reset(self):
        self._base = self.baseline

    def _step(self, t, x):
        if self._base is None:
            self._base = x
        d = x - self._base
        return (abs(d) if self.direction == 0 else d * self.direction) >= self.delta

    def describe(self):
        base = "the first sample" if self.baseline is None else _ut(self.baseline)
        way = {0: "moved", 1: "rose", -1: "fell"}[self.direction]
        return f"{self.channel.name} {way} {_ut(self.delta)} from {base}"


class Settled(Rule):
    """Holds once the channel stopped changing (the drawer rule).

    ``mode="abs"``: mean |change| over the last ``n`` sample-to-sample changes is under
    ``max_rate`` T per sample. ``mode="net"``: |net change over n samples| / n is under it
    (the mean of signed changes; robust to white noise, which the abs mean is not: white
    noise of sd s has a mean |change| of 1.13 s).
    """

    def __init__(self, n: int = 10, max_rate: float = 1e-6, mode: str = "abs",
                 channel: Channel | None = None):
        if int(n) < 1:
            raise ConfigError(f"Settled.n must be >= 1 sample; got {n}")
        if mode not in ("abs", "net"):
            raise ConfigError(f"Settled.mode must be 'abs' or 'net'; got {mode!r}")
        self.n, self.mode = int(n), mode
        self.max_rate = _positive("Settled.max_rate (T per sample)", max_rate)
        self.channel = channel or Channel.bz()
        self._reset()

    def _reset(self):
        self._last = None
        self._buf = deque()
        self._sum = 0.0

    def _step(self, t, x):
        if self._last is not None:
            c = x - self._last if self.mode == "net" else abs(x - self._last)
            self._buf.append(c)
            self._sum += c
            if len(self._buf) > self.n:
                self._sum -= self._buf.popleft()
        self._last = x
        if len(self._buf) < self.n:
            return False
        if self.mode == "net":
            return abs(self._sum) / self.n < self.max_rate
        return self._sum / self.n < self.max_rate

    def describe(self):
        what = "mean |change|" if self.mode == "abs" else "|mean change|"
        return f"{self.channel.name} settled: {what} over {self.n} samples under {_ut(self.max_rate)} per sample"


class Gradient(Rule):
    """Least-squares slope of the channel over the last ``window`` samples against a threshold.

    The slope is in T per sample, or T/s if ``per_second``. ``above``: holds when the
    slope is >= ``threshold``, else when it is <= it; ``absolute`` compares |slope|.
    """

    def __init__(self, threshold: float, window: int = 5, above: bool = True,
                 absolute: bool = False, per_second: bool = False, channel: Channel | None = None):
        if int(window) < 2:
            raise ConfigError(f"Gradient.window must be >= 2 samples; got {window}")
        self.threshold, self.window = float(threshold), int(window)
        self.above, self.absolute, self.per_second = above, absolute, per_second
        self.channel = channel or Channel.bz()
        self._reset()

    def _reset(self):
        self._buf = deque()
        self._k = 0
        self.slope = float("nan")

    def _step(self, t, x):
        self._buf.append((t if self.per_second else float(self._k), x))
        self._k += 1
        if len(self._buf) > self.window:
            self._buf.popleft()
        if len(self._buf) < self.window:
            return False
        a = np.array(self._buf)  # window is small and fixed: O(window) = O(1) per sample
        s = a[:, 0] - a[:, 0].mean()
        den = s @ s
        if den <= 0:
            return False
        self.slope = float(s @ (a[:, 1] - a[:, 1].mean()) / den)
        g = abs(self.slope) if self.absolute else self.slope
        return g >= self.threshold if self.above else g <= self.threshold

    def describe(self):
        unit = "uT/s" if self.per_second else "uT per sample"
        what = "|slope|" if self.absolute else "slope"
        op = ">=" if self.above else "<="
        return f"{self.channel.name} {what} over {self.window} samples {op} {self.threshold * 1e6:.3g} {unit}"


class _Combined(Rule):
    def __init__(self, *rules: Rule):
        if not rules or not all(isinstance(r, Rule) for r in rules):
            raise ConfigError(f"{type(self).__name__} takes one or more rules; got {rules}")
        self.rules = list(rules)

    def _check(self, t, field, saturated):
        if saturated:
            raise SaturationError(f"saturated sample at t = {t:.4f} s given to rule '{self.describe()}': "
                                  "a saturated reading is not the field; back off or lower the gain")
        f = np.asarray(field, float)
        if not (np.all(np.isfinite(f)) and np.isfinite(t)):
            raise SaturationError(f"non-finite sample (t = {t}) given to rule '{self.describe()}'")
        return f

    def _value(self, field):
        return np.asarray(field, float)

    def _reset(self):
        for r in self.rules:
            r.reset()

    def _step(self, t, f):
        return self._combine([r._step(t, r._value(f)) for r in self.rules])


class AllOf(_Combined):
    """Holds when every rule holds on the same sample."""

    _combine = staticmethod(all)

    def describe(self):
        return "(" + " and ".join(r.describe() for r in self.rules) + ")"


class AnyOf(_Combined):
    """Holds when at least one rule holds."""

    _combine = staticmethod(any)

    def describe(self):
        return "(" + " or ".join(r.describe() for r in self.rules) + ")"


class Not(_Combined):
    """Holds when its rule does not."""

    def __init__(self, rule: Rule):
        super().__init__(rule)

    @staticmethod
    def _combine(values):
        return not values[0]

    def describe(self):
        return f"not {self.rules[0].describe()}"
