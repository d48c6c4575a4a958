"""The paper's localization methods (Section V.C), as its authors ran them.

- ``scan-1d`` / ``scan-2d``: pass over the magnet and go to the pose of the largest Bz;
  per axis a 30 mm pass, then a 10 mm pass around the new position.
- ``gauss-1d`` / ``gauss-2d``: the same passes, each fitted with Eq. 4 (a Gaussian plus
  an offset, scipy's curve_fit from the paper's start values); go to its mu.
- ``gauss-3d``: gauss-2d, then short approach passes along n fitted with Eq. 2, each
  followed by a move of half the distance left, until the step is under 1 mm.
- ``gauss-3d-code``: gauss-3d with the authors' scripts' disc radius (7.5 mm) in Eq. 2.

The estimate is where the pad ends (lateral axes; gauss-3d also along n). A pass with no
signal is ``not_found``; a fit that does not converge, finds a dip, or puts its centre far
outside its pass is refused (``failed``), never followed. Where the paper is silent, what
we chose: docs/notes/design-localize.md.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import curve_fit

from ..errors import ConfigError
from ..physics.equations import bz_on_axis, distance_from_bz, gaussian
from ..spec.sticker import StickerSpec
from ..units import MM, UT
from .base import Localization, Localizer
from .common import Stopwatch, detect, line_scan, noise_sd

#: the authors' passes: 30 mm, then 10 mm, each a 3 s move
PASSES = ((30 * MM, 3.0), (10 * MM, 3.0))
#: Eq. 2 bounds on Br for a T = 2 mm sticker (paper), T
BR_BOUNDS = (3500 * UT, 4500 * UT)
#: the disc radius in the authors' approach-axis fit (their scripts), m
AUTHORS_CODE_RADIUS = 7.5 * MM


class _PaperMethod(Localizer):
    def __init__(self, *a, passes=PASSES, **kw):
        super().__init__(*a, **kw)
        self.passes = passes
        self.offsets: list[float] = []  # Be of the long passes' Gaussian fits, T
        self._last_offset = None

    def _axes_vectors(self, sticker: StickerSpec):
        F = sticker.frame
        return [F[:, 0], F[:, 1]][: len(self.axes)]

    def _finish(self, arm, sticker, sw, extras=None) -> Localization:
        pos = arm.pose().position
        # The pad sits over the sticker: its lateral position is the estimate. Along n the
        # 2D methods know nothing; report the pad's own n coordinate.
        return Localization("ok", pos.copy(), axes=self.axes, compute_s=sw.times, compute_cpu_s=sw.cpu_times,
                            extras=extras or {})

    def localize(self, arm, mag, sticker):
        sw = Stopwatch()
        self.offsets, self._last_offset = [], None
        dirs = self._axes_vectors(sticker)
        # Targets are built from the coordinates the method commanded (the authors'
        # correct_x / correct_z), not from the pose the arm reports: an arm that settles
        # off its targets would otherwise drift by that offset with every move.
        self._commanded = arm.pose().position.copy()
        for length, duration in self.passes:
            for axis_name, d in zip(self.axes, dirs):
                here = self._commanded
                scan = line_scan(arm, mag, here, d, length, length / duration, self.latency,
                                 reposition_speed=self.passes[0][0] / self.passes[0][1])
                if detect(scan, noise_sd(scan.field)) < 1.0:
                    return Localization.refuse(
                        "not_found", f"no sticker signal along {axis_name} (the field changed by no "
                        "more than the noise explains)", axes=self.axes)
                s = (scan.pad_position - here) @ d
                with sw:
                    target_s, why = self.peak(s, scan.bz, sticker, length)
                if target_s is None:
                    return Localization.refuse("failed", f"{axis_name} pass: {why}", axes=self.axes)
                if length == self.passes[0][0] and self._last_offset is not None:
                    self.offsets.append(self._last_offset)
                self._commanded = here + d * target_s
                arm.move_to(self._commanded, speed=self.passes[0][0] / self.passes[0][1])
        return self._finish(arm, sticker, sw)

    def peak(self, s, bz, sticker, length):
        raise NotImplementedError


class Scan1D(_PaperMethod):
    """Go to the pose of the largest Bz (paper: 1D scan)."""

    name = "scan-1d"
    axes: tuple[str, ...] = ("u",)

    def peak(self, s, bz, sticker, length):
        return float(s[np.argmax(bz)]), ""


class Scan2D(Scan1D):
    name = "scan-2d"
    axes: tuple[str, ...] = ("u", "v")


def fit_gaussian(s, bz, sticker: StickerSpec):
    """Eq. 4 fit with the paper's start values. Returns (mu m, params) or raises RuntimeError.

    Fits in mm and uT (as the authors did), so the optimizer's scales are sensible.
    """
    x = s / MM
    y = bz / UT
    radius = sticker.extent / MM
    p0 = [400.0, x[np.argmax(y)], radius, 80.0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p, _ = curve_fit(lambda x, a, mu, sig, be: gaussian(x, a, mu, sig, be), x, y, p0=p0, maxfev=2000)
    if not np.all(np.isfinite(p)) or p[2] == 0:
        raise RuntimeError("Gaussian fit did not converge")
    return p[1] * MM, p


class Gauss1D(_PaperMethod):
    """Fit Eq. 4 and go to mu (paper: Gauss)."""

    name = "gauss-1d"
    axes: tuple[str, ...] = ("u",)

    def peak(self, s, bz, sticker, length):
        try:
            mu, p = fit_gaussian(s, bz, sticker)
        except RuntimeError as e:
            return None, str(e)
        if abs(mu) > length / 2 + 15 * MM:
            return None, f"fitted centre {mu / MM:.1f} mm is far outside the {length / MM:.0f} mm pass"
        if not p[0] > 0:
            # Eq. 4 is the sticker's Bz peak; a negative amplitude is a dip of the noise (seen on
            # 10 mm passes: -13 uT, sigma 1.4 mm at the pass edge), not the sticker
            return None, f"the fit found a dip ({p[0]:.0f} uT at {mu / MM:.1f} mm), not the sticker's peak"
        self._last_offset = p[3] * UT
        return mu, ""


class Gauss2D(Gauss1D):
    name = "gauss-2d"
    axes: tuple[str, ...] = ("u", "v")


class Gauss3D(Gauss2D):
    """Gauss-2D, then approach the surface with Eq. 2 fits (paper: 3D Gauss)."""

    name = "gauss-3d"
    axes: tuple[str, ...] = ("u", "v", "n")
    approach_duration = 1.0  #: s per approach pass (the paper: "a short way")
    max_approach_pass = 5 * MM
    stop_step = 1 * MM
    max_rounds = 8

    def __init__(self, *a, approach_radius: float | None = None, **kw):
        """``approach_radius``: the disc radius of the approach-axis Eq. 2 fit, m; None
        for the sticker's own (the paper's text)."""
        super().__init__(*a, **kw)
        if approach_radius is not None and not approach_radius > 0:
            raise ConfigError(f"approach_radius must be positive (m); instead received {approach_radius!r}")
        self.approach_radius = approach_radius

    def localize(self, arm, mag, sticker):
        loc = super().localize(arm, mag, sticker)
        if not loc.ok:
            return loc
        sw = Stopwatch()
        sw.times, sw.cpu_times = list(loc.compute_s), list(loc.compute_cpu_s)
        n = sticker.frame[:, 2]
        R, T = (sticker.radius if sticker.shape == "disc" else sticker.extent), sticker.thickness
        if self.approach_radius is not None:
            R = self.approach_radius
        # a first guess of the distance from the Bz reading here and the nominal Br (Eq. 2)
        # The ambient offset: what the long passes' Gaussians saw far from the sticker (Be);
        # the paper's start value, 80 uT, if they saw none.
        be = float(np.median(self.offsets)) if self.offsets else 80 * UT
        mag.clear()
        bz_now = np.median([mag.read().field[2] for _ in range(10)])
        chip_dist = min(distance_from_bz(bz_now - be, sticker.remanence, R, T), 0.2)  # Eq. 2 inverted, 20 cm at most
        pad_dist = max(chip_dist - self.geometry.depth, 0.0)
        safe = pad_dist  # never step further than the nominal-Br reading implies
        rounds = 0
        while True:
            rounds += 1
            p0 = arm.pose().position  # measured: the samples' reference
            length = min(self.max_approach_pass, 0.5 * pad_dist)
            if length < 0.2 * MM:
                break
            c0 = self._commanded
            scan = line_scan(arm, mag, c0 - n * length / 2, -n, length, length / self.approach_duration, self.latency)
            self._commanded = c0 - n * length
            travelled = (p0 - scan.pad_position) @ n  # toward the sticker, m
            with sw:
                try:
                    d_start = _fit_eq2(travelled, scan.bz, R, T, self.geometry.depth, be)
                except RuntimeError as e:
                    return Localization.refuse("failed", f"approach fit: {e}", axes=self.axes)
            pad_dist = d_start - length  # pad to surface, after this pass
            if pad_dist < 0:
                return Localization.refuse("failed", "approach fit puts the surface behind the finger", axes=self.axes)
            safe -= length
            step = min(0.5 * pad_dist, 0.5 * max(safe, 0.0))
            if step < self.stop_step or rounds >= self.max_rounds:
                break
            safe -= step
            self._commanded = self._commanded - n * step
            arm.move_to(self._commanded, speed=length / self.approach_duration)
            pad_dist -= step
        pos = arm.pose().position
        center = pos - n * pad_dist
        return Localization("ok", center, axes=self.axes, compute_s=sw.times, compute_cpu_s=sw.cpu_times,
                            extras={"approach_rounds": rounds})


class Gauss3DCode(Gauss3D):
    """Gauss-3D as the authors' scripts run it: the approach fit with R = 7.5 mm."""

    name = "gauss-3d-code"

    def __init__(self, *a, approach_radius: float | None = AUTHORS_CODE_RADIUS, **kw):
        super().__init__(*a, approach_radius=approach_radius, **kw)


def _fit_eq2(travelled, bz, R, T, depth, offset) -> float:
    """Fit Eq. 2 to Bz along an approach pass; returns the pad's distance to the surface at
    the pass start, m. Unknowns: that distance (up to 40 mm, the signal's range), Br
    (bounded, paper) and an offset within 40 uT of the ambient ``offset`` (T) the lateral
    passes saw: a short pass alone cannot tell an offset from a distance."""
    def model(x, d0, br, off):
        z_mm = d0 + depth / MM - x  # chip to face, mm
        return bz_on_axis(z_mm * MM, br * UT, R, T) / UT + off

    x = travelled / MM
    y = bz / UT
    be = offset / UT
    p0 = [max(5.0, x.max() + 1.0), 4000.0, be]
    lo = [x.max(), BR_BOUNDS[0] / UT, be - 40.0]  # the pass did not go through the surface
    hi = [40.0, BR_BOUNDS[1] / UT, be + 40.0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            p, _ = curve_fit(model, x, y, p0=p0, bounds=(lo, hi), maxfev=4000)
        except (RuntimeError, ValueError) as e:
            raise RuntimeError(f"Eq. 2 fit did not converge ({e})") from None
    return p[0] * MM
