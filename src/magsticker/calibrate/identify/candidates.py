"""What identification fits: the scans as rows (`Rows`), and each registered sticker in
each polarity as a `Candidate` with its priors on strength and size and its field model
(`unit_field`). Lengths m, field T."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ...localize.model.field import StickerFieldModel, tilted_frame
from ...localize.scan import Scan
from ...sensors.geometry import FingertipGeometry
from ...spec.sticker import StickerSpec
from ...units import MM
from ..localizer import GRADIENT_BASIS, GRADIENT_UNIT, bins, stack_bins
from ..registered import RegisteredSticker

#: relative sd of the strength a localization sees, at least assumed (the registration's
#: localizations of one sticker scatter by about 1 %)
STRENGTH_FLOOR = 0.015
#: relative sd assumed when the registration did not measure the strength a localization
#: sees (an older file): a localization's view differs from the raster's by -2 to +5 %
UNSEEN_STRENGTH_SD = 0.03
#: relative sd for a sticker upside down, at least: the registration saw it right side up only
FLIPPED_STRENGTH_SD = 0.025
#: relative sd of the in-plane size a fit of the registered model finds: the sticker is its
#: nominal size, but clumps and settling make a fit see it 1 to 2 % larger or smaller
SIZE_SD = 0.02
#: samples spanning more than this (m) fit the ambient field's gradient, as the localization
#: does: over 50 mm a table's or motor's gradient changes the ambient by a few uT
GRADIENT_SPAN = 50 * MM


class Rows:
    """The scans as binned rows (`ChipRows`' pad, vel, meas, rot, off), with each row's pass
    ``pass_id`` and its fraction ``frac`` along it, the ambient gradient's basis fields
    ``grad_b`` and the rows' weights ``w`` (1/T)."""

    def __init__(self, scans: list[Scan], geometry: FingertipGeometry, bin_size: int, sigma: np.ndarray):
        data = [bins(s.valid(), bin_size) for s in scans]
        data = [d for d in data if len(d.t) >= 2]
        rows = stack_bins(data, geometry)
        self.pad, self.vel, self.meas, self.rot, self.off = rows.pad, rows.vel, rows.meas, rows.rot, rows.off
        self.pass_id = np.concatenate([np.full(len(d.t), k) for k, d in enumerate(data)])
        self.frac = np.concatenate([(d.t - d.t[0]) / max(d.t[-1] - d.t[0], 1e-9) for d in data])
        self.n_pass = len(data)
        #: the ambient gradient's five basis fields in the chip frames (5, N, 3), T per unit,
        #: about the samples' mean position (None when the span is under GRADIENT_SPAN)
        self.grad_b: np.ndarray | None = None
        if np.linalg.norm(np.ptp(self.pad, axis=0)) > GRADIENT_SPAN:
            rel = self.pad - self.pad.mean(axis=0)
            self.grad_b = np.stack([np.einsum("nj,nji->ni", rel @ E.T, self.rot) for E in GRADIENT_BASIS]) \
                * GRADIENT_UNIT
        self.w = 1.0 / (np.asarray(sigma) / np.sqrt(bin_size))
        self.n = len(self.pad)


class Candidate:
    """One registered sticker ``reg`` in one polarity (``flipped``: upside down): its field
    model, and its strength ``prior`` (log centre relative to the registered remanence, sd),
    at least ``floor``."""

    def __init__(self, reg: RegisteredSticker, flipped: bool, spec: StickerSpec, floor: float = STRENGTH_FLOOR):
        self.reg, self.flipped = reg, flipped
        # centred on the strength the registration's own localizations saw when it measured that
        if reg.seen_remanence is not None:
            sd = max(float(reg.seen_remanence_sd or 0.0) / reg.seen_remanence, floor)
            self.prior = (float(np.log(reg.seen_remanence / reg.remanence)),
                          max(sd, FLIPPED_STRENGTH_SD) if flipped else sd)
        else:
            self.prior = (0.0, max(reg.remanence_sd / reg.remanence, UNSEEN_STRENGTH_SD))
        self.spec = reg.as_spec(spec)
        self.profile = reg.profile(flipped, dipoles=False)
        self.sign = float(self.profile.polarity)
        #: one slice: the uniform magnet, which the localization's compiled path evaluates
        self.uniform = len(self.profile.layers) == 1
        self._models: dict[float, StickerFieldModel] = {}

    def key(self) -> tuple[object, ...]:
        """Candidates of one key have the same field up to the strength (one start fit each)."""
        s = self.spec
        return (s.shape, s.radius, s.inner_radius, s.outer_radius, s.length, s.width, s.thickness,
                tuple(np.round(self.profile.layers, 9)), self.flipped)

    def start_model(self) -> tuple[StickerSpec, StickerFieldModel]:
        """(spec, model) for the localization's fit: the polarity in the spec's sign if uniform."""
        if self.uniform:
            sp = replace(self.spec, remanence=self.sign * self.spec.remanence)
            return sp, StickerFieldModel(sp)
        return self.spec, StickerFieldModel(self.spec, self.profile)

    def model(self, eps: float) -> StickerFieldModel:
        """The field model with every in-plane size scaled by (1 + eps)."""
        key = round(float(eps), 12)
        if key not in self._models:
            if len(self._models) > 8:
                self._models.clear()
            s = self.spec
            sizes = {k: getattr(s, k) * (1 + eps) for k in ("radius", "inner_radius", "outer_radius", "length",
                                                               "width") if getattr(s, k, None) is not None}
            self._models[key] = StickerFieldModel(replace(s, **sizes), None if self.uniform else self.profile)
        return self._models[key]


def unit_field(d: Rows, cand: Candidate, F: np.ndarray, origin: np.ndarray, th: np.ndarray,
               shift: np.ndarray | None = None) -> np.ndarray:
    """Chip-frame field (N, 3) of the candidate at unit strength for parameters ``th`` (the
    layout of `identify.fit`); ``shift`` (N, 3) m: the pass offsets of each sample, in the
    base frame."""
    c = origin + F @ (th[0:3] * MM)
    frame = tilted_frame(F, th[3], th[4])
    pts = d.pad - d.vel * th[9] * 1e-3 + d.off
    if shift is not None:
        pts = pts + shift
    b = cand.model(th[10]).local_unit(np.ascontiguousarray((pts - c) @ frame)) @ frame.T
    if cand.uniform:
        b = b * cand.sign
    return np.einsum("nj,nji->ni", b, d.rot)
