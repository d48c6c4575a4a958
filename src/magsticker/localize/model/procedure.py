"""``model``: our estimator (`ModelLocalizer`): scans, then the fit, then the trust gate.

It records a pass through the start (and, seeing nothing clearly, search lines), fits the
sticker's exact field to every sample of every pass (`fit.fit_model`), then adds crossing
passes, each refitted, until the position and the latency are well determined. It returns
the estimate with its covariance if the trust gate passes it (`gate.judge`: the fit, and
no second sticker where the start allows the sticker, `neighbour`), else ``not_found``
(no sticker signal above the noise, even after a search) or ``failed``.
The arm is never sent to an estimate: a pass is planned from a fit only where that fit is
trusted, and always at a safe standoff. The scan design and its numbers:
docs/notes/design-localize.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from ...errors import UnsafeMotionError
from ...robots.base import Arm
from ...sensors.base import Magnetometer
from ...sensors.geometry import FingertipGeometry
from ...spec.sticker import StickerSpec
from ...units import MM
from ..base import Localization, Localizer
from ..common import Stopwatch, detect, line_scan, noise_sd
from ..scan import Scan
from .config import ModelConfig
from .field import FieldProfile, StickerFieldModel
from .fit import ModelFit, fit_model
from .gate import doubt, explains, judge
from .neighbour import SecondSources, leftover, second_sources
from .samples import BinCache

#: lateral offsets (along v) of the search lines, in units of ``search_spacing``
SEARCH_ORDER = (0, 1, -1, 2, -2)  # 0: the start's own line, longer than the first pass


class RegisteredModel(Protocol):
    """A registered sticker (`calibrate.sticker.RegisteredSticker`): its own remanence and
    field profile replace the uniform magnet of the nominal remanence."""

    def applied_to(self, spec: StickerSpec) -> StickerSpec:
        """``spec`` with the registered remanence (raises ConfigError for another sticker)."""

    def profile(self) -> FieldProfile:
        """The registered field profile."""

    def strength_sd(self) -> float:
        """Relative sd of the registered remanence: the prior on its scale."""

    def model_floor(self, default: tuple[float, float, float]) -> tuple[float, float, float]:
        """The (u, v, n) sd, m, for the model's own error, given the uniform model's ``default``."""


@dataclass
class _Run:
    """One localization's state: the devices, the sticker, the passes recorded so far."""

    arm: Arm
    mag: Magnetometer
    sticker: StickerSpec
    model: StickerFieldModel
    start: np.ndarray  #: (3,) pad position at the start, m
    scans: list[Scan] = field(default_factory=list)
    stopwatch: Stopwatch = field(default_factory=Stopwatch)

    def refuse(self, status: str, reason: str, axes: tuple[str, ...]) -> Localization:
        return Localization.refuse(status, reason, axes=axes, scans=self.scans, compute_s=self.stopwatch.times,
                                   compute_cpu_s=self.stopwatch.cpu_times)


class ModelLocalizer(Localizer):
    """The physics-model estimator (``--method model``).

    Args:
        config: its settings (`ModelConfig`; the defaults if None).
        geometry: the fingertip's chip (a fingertip calibration's, or the nominal).
        latency: believed sensor latency, s: the scans pair samples with poses by it, and
            the fitted latency starts from it.
        registered: a registered sticker (`RegisteredModel`) to use instead of the nominal.
    """

    name = "model"
    axes: tuple[str, ...] = ("u", "v", "n")

    def __init__(self, config: ModelConfig | None = None, *, geometry: FingertipGeometry | None = None,
                 latency: float = 0.0, registered: RegisteredModel | None = None):
        super().__init__(geometry=geometry, latency=latency)
        self.config = config or ModelConfig()
        self.registered = registered
        self._bins = BinCache(self.config.bin_size)

    def localize(self, arm: Arm, mag: Magnetometer, sticker: StickerSpec) -> Localization:
        """Localize ``sticker`` from the arm's pose; the result carries the passes it fitted."""
        self._bins.clear()
        if self.registered is not None:
            sticker = self.registered.applied_to(sticker)  # refuses another shape or size
        model = StickerFieldModel(sticker, self.registered.profile() if self.registered is not None else None)
        run = _Run(arm, mag, sticker, model, arm.pose().position.copy())
        sigma, anchor = self._find(run)
        if anchor is None:
            return run.refuse("not_found", "no sticker signal above the noise at the start or in a search of "
                              f"+-{max(SEARCH_ORDER) * self.config.search_spacing / MM:.0f} mm", self.axes)
        with run.stopwatch:
            fit = self.fit(run.scans, sticker, model, sticker.frame, sigma, fit_latency=False)
        if fit is None:
            return run.refuse("failed", "first pass: the fit failed numerically (singular or not finite)", self.axes)
        fit = self._cross(run, fit, anchor)
        if fit is None:
            return run.refuse("failed", "joint fit: it failed numerically (singular or not finite)", self.axes)
        second, looked = None, None
        if fit.converged and not doubt(fit, self.config):
            second, looked = self._second_look(run, fit)
        config = replace(self.config, model_floor=self.config.floor_for(run.sticker.shape))
        if self.registered is not None:
            config = replace(config, model_floor=self.registered.model_floor(config.model_floor))
        loc = judge(fit, config, self.axes, run.stopwatch, run.scans, self.geometry, start=run.start,
                    second=second)
        loc.scans = run.scans + ([looked] if looked is not None else [])
        loc.extras["second_look"] = looked is not None
        return loc

    def fit(self, scans: list[Scan], sticker: StickerSpec, model: StickerFieldModel, frame: np.ndarray,
            sigma: np.ndarray, fit_latency: bool, init: ModelFit | None = None) -> ModelFit | None:
        """`fit.fit_model` of ``model`` to ``scans`` with this localizer's settings, geometry,
        latency and remanence prior (a registered sticker's own, else ``remanence_prior_sd``).

        Args:
            scans: the passes. sticker: the sticker to fit (its nominal remanence).
            model: its field. frame: (3, 3) the nominal frame the tilts are about.
            sigma: (3,) noise sd of one sample per axis, T.
            fit_latency: fit the latency (else none beyond the scans' pairing).
            init: continue from this fit (None: from a grid start).
        Returns None when the solver fails numerically."""
        cfg = self.config
        prior_sd = self.registered.strength_sd() if self.registered is not None else cfg.remanence_prior_sd
        fit = fit_model([self._bins(s) for s in scans], sticker, model, frame, sigma, config=cfg,
                        geometry=self.geometry, latency=self.latency, fit_latency=fit_latency, prior_sd=prior_sd,
                        init=init)
        if fit is not None and self.observer is not None:
            self.observer.on_fit(fit.center, fit.covariance, fit.frame, len(scans))
        return fit

    def _second_look(self, run: _Run, fit: ModelFit) -> tuple[SecondSources, Scan | None]:
        """The best second stickers beside ``fit`` (`neighbour.second_sources`); when one
        near the start explains more than ``neighbour_suspect``, a pass over it at the
        start's height (always safe), and the test again with that pass. Returns the
        stickers and the extra pass (None if none was flown)."""
        cfg = self.config
        sigma = noise_sd(np.concatenate([s.field for s in run.scans]))
        with run.stopwatch:
            second = self._second(run, fit, run.scans, sigma)
        if second.near is None or second.near.chi2_drop < cfg.neighbour_suspect:
            return second, None
        n = run.sticker.frame[:, 2]
        over = second.near.center + n * ((run.start - second.near.center) @ n)
        try:
            look = line_scan(run.arm, run.mag, over, run.sticker.frame[:, 0], cfg.pass_length, cfg.scan_speed,
                             self.latency)
        except UnsafeMotionError:
            return second, None
        with run.stopwatch:
            again = self._second(run, fit, [*run.scans, look], sigma)
        return again, look

    def _second(self, run: _Run, fit: ModelFit, scans: list[Scan], sigma: np.ndarray) -> SecondSources:
        """The best second stickers in what ``fit`` left at ``scans``; ``sigma`` (3,) T its noise."""
        cfg = self.config
        left = leftover(fit, [self._bins(s) for s in scans], run.sticker, run.model, sigma, cfg, self.geometry)
        away = float(np.linalg.norm(run.sticker.frame[:, :2].T @ (fit.center - run.start)))
        return second_sources(left, run.sticker, run.sticker.frame, fit.center, run.start,
                              exclusion=run.sticker.extent + cfg.neighbour_gap, radius=max(cfg.near_radius, away),
                              reach=cfg.neighbour_reach)

    # ------------------------------------------------------------------ finding the sticker
    def _find(self, run: _Run) -> tuple[np.ndarray, np.ndarray | None]:
        """The first pass through the start; if it does not see the sticker clearly, a
        search (`_search`). ``run.scans`` gets the passes to fit. Returns the first pass's
        noise sd (3,) T and where to cross while no fit is trusted (the start, or the
        strongest signal the search saw); None there: no sticker seen."""
        cfg = self.config
        first = line_scan(run.arm, run.mag, run.start, run.sticker.frame[:, 0], cfg.pass_length, cfg.scan_speed,
                          self.latency)
        run.scans.append(first)
        sigma = noise_sd(first.field)
        d0 = detect(first, sigma)
        if d0 >= cfg.clear_detect:
            return sigma, run.start
        seen = self._search(run, sigma, [(d0, first)] if d0 >= 1.0 else [])
        if not seen:
            return sigma, None
        run.scans[:] = seen
        return sigma, _strongest_point(seen[0])

    def _search(self, run: _Run, sigma: np.ndarray, seen: list[tuple[float, Scan]]) -> list[Scan]:
        """Search lines along u at the start's height (`SEARCH_ORDER`) until one sees the
        sticker clearly (or the pattern ends). Returns the scans of ``seen`` (score, scan) and
        of every line that saw the sticker at all, the clearest first."""
        cfg = self.config
        u, v, _ = run.sticker.frame.T
        for k in SEARCH_ORDER:
            c = run.start + v * k * cfg.search_spacing
            s = line_scan(run.arm, run.mag, c, u, cfg.search_length, cfg.scan_speed * 2, self.latency)
            d = detect(s, sigma)
            if d >= 1.0:
                seen.append((d, s))
            if d >= cfg.clear_detect:
                break
        seen.sort(key=lambda ds: -ds[0])
        return [s for _, s in seen]

    # ------------------------------------------------------------------ crossing passes
    def _cross(self, run: _Run, fit: ModelFit, anchor: np.ndarray) -> ModelFit | None:
        """Crossing passes, alternating v and u, each refitted, until the estimate is well
        determined (`_settled`) or ``max_extra_passes`` ran. Returns the last fit; None if a
        refit failed numerically."""
        cfg = self.config
        u, v, _ = run.sticker.frame.T
        for k in range(cfg.max_extra_passes):
            # v, -u, -v, u, ...: the later passes run against the earlier ones, so the
            # latency (which shifts every sample back along its own motion) separates from
            # the position instead of trading against it
            direction = (v, -u, -v, u)[k % 4] if cfg.reverse_passes else (v, u)[k % 2]
            self._fly_cross(run, fit, anchor, direction, first=k == 0)
            sigma = noise_sd(np.concatenate([s.field for s in run.scans]))
            refit = self._refit(run, fit, sigma)
            if refit is None:
                return None
            fit = refit
            if self._settled(run, fit):
                break
        return fit

    def _fly_cross(self, run: _Run, fit: ModelFit, anchor: np.ndarray, direction: np.ndarray, first: bool) -> None:
        """One crossing pass along ``direction``: over the estimate and closer when the fit
        is trusted (`_plan_cross`), else over ``anchor`` at its own height (always safe)."""
        cfg = self.config
        center = self._plan_cross(fit, run.arm.pose().position, run.start, run.sticker.frame[:, 2])
        if first and center is not None and self._weak(fit):
            # One pass of a weak field has more than one explanation: complete the cross
            # over the strongest signal first, and plan from the fit of both passes.
            center = None
        if center is None:
            run.scans.append(line_scan(run.arm, run.mag, anchor, direction, cfg.pass_length, cfg.scan_speed,
                                       self.latency))
            return
        try:
            run.scans.append(line_scan(run.arm, run.mag, center, direction, cfg.pass_length, cfg.scan_speed,
                                       self.latency))
        except UnsafeMotionError:
            # the motion limits refused the planned pass (say, under the table plane): the
            # fit was wrong, so cross at the start's height instead
            run.scans.append(line_scan(run.arm, run.mag, anchor, direction, cfg.pass_length, cfg.scan_speed,
                                       self.latency))

    def _refit(self, run: _Run, fit: ModelFit, sigma: np.ndarray) -> ModelFit | None:
        """The fit of every pass so far, from ``fit``; and, unless that explains the data
        with a well-determined position, from a fresh grid too (the lower cost is kept)."""
        with run.stopwatch:
            fits = [self.fit(run.scans, run.sticker, run.model, run.sticker.frame, sigma, fit_latency=True,
                             init=fit)]
            if fits[0] is None or not (explains(fits[0], self.config) and np.all(fits[0].sd < 1 * MM)):
                fits.append(self.fit(run.scans, run.sticker, run.model, run.sticker.frame, sigma, fit_latency=True))
        done = [f for f in fits if f is not None]
        return min(done, key=lambda f: f.cost) if done else None

    def _settled(self, run: _Run, fit: ModelFit) -> bool:
        """Is the estimate done: explained, every position sd under ``refine_sd``, the
        latency's under ``refine_latency_sd``, after two close crossing passes?"""
        cfg = self.config
        return bool(explains(fit, cfg) and np.all(fit.sd < cfg.refine_sd)
                    and self._crossed_close(run.scans, fit, run.sticker.frame[:, 2])
                    and fit.latency_sd < cfg.refine_latency_sd)

    # ------------------------------------------------------------------ planning from a fit
    def _crossed_close(self, scans: list[Scan], fit: ModelFit, n: np.ndarray) -> bool:
        """Did two passes in different directions run within ``strong_standoff`` of the
        estimated face?"""
        dirs = []
        for s in scans:
            p = s.pad_position
            if len(p) < 2 or np.mean((p - fit.center) @ n) > self.config.strong_standoff:
                continue
            d = p[-1] - p[0]
            dirs.append(d / max(np.linalg.norm(d), 1e-12))
        return any(abs(a @ b) < 0.5 for i, a in enumerate(dirs) for b in dirs[i + 1:])

    def _weak(self, fit: ModelFit) -> bool:
        """Is the fitted sticker signal below ``min_descent_snr`` noise sds (RMS)?"""
        noise = fit.residual_rms / max(fit.normalized_rms, 1e-12)
        return fit.signal_rms < self.config.min_descent_snr * noise

    def _plan_cross(self, fit: ModelFit, here: np.ndarray, start: np.ndarray, n: np.ndarray) -> np.ndarray | None:
        """Centre of the next crossing pass planned from a fit, or None (cross at the start)
        if the fit does not explain the data. The pass goes over the estimate; it descends
        only as far as three sds (plus 1 mm) of the estimated face allow, never closer than
        ``close_standoff``, never up, and not at all while the depth is unknown (sd over
        10 mm): then it moves across at its own height, which is always safe."""
        cfg = self.config
        if not explains(fit, cfg):
            return None
        c_est, sd = fit.center, fit.sd
        if not np.all(np.isfinite(c_est)):
            return None
        pad_height = (here - c_est) @ n
        if pad_height <= 0:
            return None
        if np.all(np.isfinite(sd)) and sd[2] < 10 * MM:
            h = min(pad_height, max(cfg.close_standoff, 3 * sd[2] + 1 * MM, cfg.approach_fraction * pad_height))
        else:
            h = pad_height
        center = c_est + n * h
        if np.linalg.norm((center - start) - n * ((center - start) @ n)) > 0.08:
            return None  # farther than vision's error allows: not this sticker
        return center


def _strongest_point(scan: Scan, window: int = 15) -> np.ndarray:
    """(3,) pad position where the smoothed field deviates most from a straight-line trend
    along the pass (the ambient gradient; as in common.detect)."""
    f = scan.field
    x = np.arange(len(f))
    trend = np.polynomial.polynomial.polyfit(x, f, 1)
    dev = f - (trend[0] + np.outer(x, trend[1]))
    if len(dev) > window:
        dev = np.stack([np.convolve(dev[:, i], np.ones(window) / window, mode="same") for i in range(3)], 1)
    dev = np.linalg.norm(dev - np.median(dev, axis=0), axis=1)
    return scan.pad_position[int(np.argmax(dev))].copy()
