"""The model estimator's settings (`ModelConfig`): its scans, its fit and its trust gate.

Lengths in m, speeds in m/s, times in s; an impossible value raises `ConfigError`. Why
each default is what it is: docs/notes/design-localize.md.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...errors import ConfigError
from ...units import MM


@dataclass(frozen=True)
class ModelConfig:
    """Settings of `ModelLocalizer`.

    Scans:
        scan_speed: m/s of every pass (search lines run at twice this).
        pass_length: m of the first pass and of each crossing pass.
        search_spacing: m between the search lines, across the first pass.
        search_length: m of a search line.
        clear_detect: a first pass (or search line) whose `common.detect` score is at least
            this sees the sticker clearly (1: just above the noise).
        max_extra_passes: crossing passes at most after the first pass.
        reverse_passes: later crossing passes run against the earlier ones (v, -u, -v, u),
            so that the latency separates from the position.
    Planning the next pass from a fit:
        close_standoff: m; a planned pass never runs closer to the estimated face.
        approach_fraction: a planned pass descends at most to this fraction of the
            estimated height above the face.
        min_descent_snr: the first crossing pass is planned from the first pass's fit only
            when its signal RMS is this many noise sds; otherwise it crosses at the start.
        strong_standoff: m; the passes end only once two passes in different directions
            ran at most this high above the estimated face.
        refine_sd: m; passes are added while a position sd is over this ...
        refine_latency_sd: s; ... or the latency's sd is over this.
    The fit:
        bin_size: consecutive samples averaged into one (keeps the information, cuts the cost).
        remanence_prior_sd: sd of the log remanence about the nominal; None: no prior.
        gradient_span: m; the ambient field's gradient is fitted when the samples span more.
        grid_stride: the start grid ranks its candidates on every k-th sample.
    The trust gate:
        max_residual: residual RMS always accepted, in noise sds.
        max_relative_residual: residual RMS accepted as a fraction of the signal RMS.
        max_sd: m; largest accepted position sd of the fit along each axis.
    A second sticker (`neighbour`):
        near_radius: m; how far from the start the sticker may lie (the rough position's
            error bound): an estimate is refused while another sticker lies this close to
            the start, or closer than the estimate.
        neighbour_suspect: a second sticker near the start that explains this much of the
            misfit the fit left (noise units, `neighbour.SecondSource.chi2_drop`) is
            looked at: one more pass over it at the start's height ...
        neighbour_chi2: ... after which the best second sticker anywhere is there when it
            explains this much: near the start it refuses the estimate, elsewhere it is
            fitted beside it.
        neighbour_gap: m; the second sticker's candidates lie at least the sticker's
            extent plus this from the estimate ...
        neighbour_reach: m; ... and within ``near_radius`` of the start or this of the
            passes. A second sticker found beyond the start's region is fitted beside the
            estimate (to first order): the estimate moves by the bias it left.
    The reported uncertainty:
        model_floor: (u, v, n) sd, m, added for the model's own error (the truth is no
            uniform magnet): the reported covariance is the fit's, the chip mounting's
            (`uncertainty`) and this.
        shape_floors: ((shape, (u, v, n) sd m), ...): a shape's own floor in place of
            ``model_floor`` (a long rect's error along its length varies with where the
            passes cross it).
    """

    scan_speed: float = 0.02
    pass_length: float = 30 * MM
    search_spacing: float = 25 * MM
    search_length: float = 80 * MM
    clear_detect: float = 1.5
    max_extra_passes: int = 6
    reverse_passes: bool = True
    close_standoff: float = 5 * MM
    approach_fraction: float = 0.5
    min_descent_snr: float = 5.0
    strong_standoff: float = 12 * MM
    refine_sd: float = 0.12 * MM
    refine_latency_sd: float = 5e-3
    bin_size: int = 2
    remanence_prior_sd: float | None = 0.3
    gradient_span: float = 50 * MM
    grid_stride: int = 2
    max_residual: float = 4.0
    max_relative_residual: float = 0.06
    max_sd: float = 1 * MM
    near_radius: float = 30 * MM
    neighbour_suspect: float = 150.0
    neighbour_chi2: float = 3000.0  #: tuned on rig seeds 0-39, typical truth, with and without a neighbour
    neighbour_gap: float = 15 * MM
    neighbour_reach: float = 30 * MM
    model_floor: tuple[float, float, float] = (0.0, 0.0, 0.24 * MM)  #: tuned on rig seeds 0-39, typical truth
    #: tuned on rect-drawer's rig seeds 0-39, typical truth
    shape_floors: tuple[tuple[str, tuple[float, float, float]], ...] = (("rect", (0.19 * MM, 0.0, 0.24 * MM)),)

    def __post_init__(self) -> None:
        positive = ("scan_speed", "pass_length", "search_spacing", "search_length", "clear_detect",
                    "close_standoff", "strong_standoff", "refine_sd", "refine_latency_sd", "gradient_span",
                    "max_residual", "max_relative_residual", "max_sd", "near_radius", "neighbour_suspect",
                    "neighbour_chi2", "neighbour_gap", "neighbour_reach")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"ModelConfig.{name} must be positive; instead received {getattr(self, name)!r}")
        if not 0 < self.approach_fraction <= 1:
            raise ConfigError(f"ModelConfig.approach_fraction must be in (0, 1]; instead received "
                              f"{self.approach_fraction!r}")
        for name in ("bin_size", "grid_stride"):
            if int(getattr(self, name)) != getattr(self, name) or getattr(self, name) < 1:
                raise ConfigError(f"ModelConfig.{name} must be a whole number of samples, at least 1; "
                                  f"instead received {getattr(self, name)!r}")
        if self.max_extra_passes < 0 or self.min_descent_snr < 0:
            raise ConfigError("ModelConfig.max_extra_passes and min_descent_snr must not be negative")
        for shape, floor in self.shape_floors:
            if len(floor) != 3 or min(floor) < 0:
                raise ConfigError(f"ModelConfig.shape_floors[{shape!r}] must be three sds >= 0, m; "
                                  f"instead received {floor!r}")
        if self.remanence_prior_sd is not None and not self.remanence_prior_sd > 0:
            raise ConfigError(f"ModelConfig.remanence_prior_sd must be positive or None; instead received "
                              f"{self.remanence_prior_sd!r}")

    def floor_for(self, shape: str) -> tuple[float, float, float]:
        """The (u, v, n) model floor, m, of a sticker of ``shape``."""
        return dict(self.shape_floors).get(shape, self.model_floor)
