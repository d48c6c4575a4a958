"""`RegisteredSticker`: one sticker's personal model as its registration measured it (shape
and sizes, mean remanence, the remanence of each slice through its thickness, refinement
dipoles), how estimators use it (`profile`, `applied_to`, `strength_sd`), and its
versioned file (`save`, `load`: refused with the reason when corrupt). Lengths m, field
T; the file stores mm and uT (`calibrate.files`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import CalibrationError, ConfigError
from ..localize.model.field import FieldProfile
from ..spec.sticker import StickerSpec
from ..units import MM, UT
from . import files

KIND = "sticker"
#: smallest relative sd of a registered remanence a localization assumes
STRENGTH_FLOOR = 0.005
#: (3,) sd, m, pad axes, of what a registered model still misreads of its sticker's place
#: in the pad's plane (its fitted density field splits the magnetic centre from the face
#: centre only so far), in place of the fingertip calibration's larger one for a uniform
#: model. Tuned on rig seeds 0-39 of the typical truth
#: (docs/notes/2026-12-25-registered-rim.md)
UNSEEN_CENTRE_SD = np.array([0.10e-3, 0.10e-3, 0.0])
#: the model floor along n (sd, m) of a registered localization whose face was touched:
#: the touch fixed the face's height, so the uniform model's larger floor no longer applies.
#: Tuned on rig seeds 0-39 (docs/notes/2026-12-25-registered-rim.md)
TOUCHED_NORMAL_FLOOR = 0.10e-3
#: each shape's sizes (the names of `StickerSpec`'s fields)
SIZE_KEYS = {"disc": ("radius",), "ring": ("inner_radius", "outer_radius"), "rect": ("length", "width")}


@dataclass
class RegisteredSticker:
    """One sticker's personal model, as a registration measured it.

    Attributes:
        name: the catalog name.
        shape: 'disc', 'ring' or 'rect'. sizes: {'radius' | 'inner_radius', 'outer_radius' |
            'length', 'width': m}. thickness: m.
        remanence: mean remanence, T; remanence_sd: T.
        layers: (K,) relative remanence of K slices from the approached face inward (mean 1);
            layers_sd: (K,).
        dipole_positions: (M, 3) m in the sticker frame; dipole_moments: (M,) fractions of the
            whole moment.
        model: the kept candidate's name. heldout_rms: {candidate: held-out residual RMS, T}.
        residual_rms: T; signal_rms: T (of the sticker's own field over the scans).
        motion_time: s of arm motion the registration took.
        seen_remanence: the strength identification's model finds from an ordinary
            localization's scans of this sticker (the mean over the registration's own
            localizations), T; None if not measured. A uniform or sliced model fitted to two
            passes sees the sticker's clumps and settling as a strength a few percent off.
        seen_remanence_sd: sd of one localization's ``seen_remanence``, T.
        face_sd: sd (m) of the touched face height the fit held, None if not touched.
    """

    name: str
    shape: str
    sizes: dict[str, float]
    thickness: float
    remanence: float
    remanence_sd: float
    layers: np.ndarray
    layers_sd: np.ndarray
    dipole_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    dipole_moments: np.ndarray = field(default_factory=lambda: np.zeros(0))
    model: str = "uniform"
    heldout_rms: dict[str, float] = field(default_factory=dict)
    residual_rms: float = 0.0
    signal_rms: float = 1.0
    motion_time: float = 0.0
    seen_remanence: float | None = None
    seen_remanence_sd: float | None = None
    face_sd: float | None = None

    # ------------------------------------------------------------------ use
    def profile(self, flipped: bool = False, dipoles: bool = True) -> FieldProfile:
        """The field profile estimators use; ``flipped``: the sticker lying upside down;
        ``dipoles``: with the refinement dipoles (False: slices only)."""
        if dipoles:
            p = FieldProfile(np.asarray(self.layers, float), np.asarray(self.dipole_positions, float).reshape(-1, 3),
                             np.asarray(self.dipole_moments, float))
        else:
            p = FieldProfile(np.asarray(self.layers, float))
        return p.flipped(self.thickness) if flipped else p

    def strength_sd(self) -> float:
        """Relative sd of the remanence a localization may assume (a prior on its scale):
        the registration's own sd, tripled, and never under ``STRENGTH_FLOOR`` (temperature,
        ambient)."""
        return float(max(3 * self.remanence_sd / self.remanence, STRENGTH_FLOOR))

    def unseen_sd(self) -> np.ndarray:
        """(3,) sd, m, pad axes, for a fingertip calibration's geometry to add when it is used
        with this registered sticker (`FingertipCalibration.geometry`)."""
        return UNSEEN_CENTRE_SD.copy()

    def model_floor(self, default: tuple[float, float, float]) -> tuple[float, float, float]:
        """The (u, v, n) sd, m, a localization with this sticker adds for the model's own
        error: ``default`` (the uniform model's), with n's ``TOUCHED_NORMAL_FLOOR`` if the
        registration touched the face."""
        if self.face_sd is None:
            return default
        return (default[0], default[1], TOUCHED_NORMAL_FLOOR)

    def as_spec(self, spec: StickerSpec) -> StickerSpec:
        """``spec`` (frame, name) with this sticker's shape, sizes and remanence."""
        s = self.sizes
        return replace(spec, shape=self.shape, thickness=self.thickness, remanence=self.remanence,
                       magnetization="axial", radius=s.get("radius", spec.radius),
                       inner_radius=s.get("inner_radius", spec.inner_radius),
                       outer_radius=s.get("outer_radius", spec.outer_radius), length=s.get("length", spec.length),
                       width=s.get("width", spec.width))

    def applied_to(self, spec: StickerSpec) -> StickerSpec:
        """``spec`` with the registered remanence; raises `ConfigError` if ``spec`` describes
        another shape or size (beyond 2 %): the registration is for one sticker."""
        mine = self.describe()
        if spec.shape != self.shape or (spec.shape == "ring" and spec.magnetization != "axial"):
            raise ConfigError(f"sticker model {self.name!r} is a {mine}; the scene's sticker is a "
                              f"{spec.shape} ({spec.magnetization}): register this sticker first")
        for k in (*SIZE_KEYS[self.shape], "thickness"):
            want = self.sizes.get(k, self.thickness)
            if abs(getattr(spec, k) - want) > 0.02 * want:
                raise ConfigError(f"sticker model {self.name!r} is a {mine}; the scene's sticker has {k} "
                                  f"{getattr(spec, k) / MM:g} mm: register this sticker first")
        return replace(spec, remanence=self.remanence)

    def describe(self) -> str:
        sz = ", ".join(f"{k} {v / MM:g} mm" for k, v in self.sizes.items())
        return f"{self.shape} ({sz}, thickness {self.thickness / MM:g} mm)"

    # ------------------------------------------------------------------ files
    def quality(self) -> float:
        """Smaller is better: the relative residual plus the relative remanence sd."""
        return float(self.residual_rms / max(self.signal_rms, 1e-12) + self.remanence_sd / self.remanence)

    def save(self, path: str | Path, force: bool = False) -> Path:
        """Write the file; an existing better registration is kept unless ``force``."""
        payload: dict[str, Any] = {
            "name": self.name, "shape": self.shape,
            "sizes_mm": {k: v / MM for k, v in self.sizes.items()}, "thickness_mm": self.thickness / MM,
            "remanence_uT": self.remanence / UT, "remanence_sd_uT": self.remanence_sd / UT,
            "layers": np.asarray(self.layers, float).tolist(),
            "layers_sd": np.asarray(self.layers_sd, float).tolist(),
            "dipole_positions_mm": (np.asarray(self.dipole_positions) / MM).reshape(-1, 3).tolist(),
            "dipole_moments": np.asarray(self.dipole_moments, float).tolist(), "model": self.model,
            "heldout_rms_uT": {k: v / UT for k, v in self.heldout_rms.items()},
            "residual_rms_uT": self.residual_rms / UT, "signal_rms_uT": self.signal_rms / UT,
            "motion_time_s": self.motion_time}
        if self.seen_remanence is not None:
            payload["seen_remanence_uT"] = self.seen_remanence / UT
            payload["seen_remanence_sd_uT"] = float(self.seen_remanence_sd or 0.0) / UT
        if self.face_sd is not None:
            payload["face_touch_sd_mm"] = self.face_sd / MM
        return files.save(path, KIND, payload, self.quality(), force=force)

    @classmethod
    def load(cls, path: str | Path) -> RegisteredSticker:
        """Read a file written by `save`; raises `CalibrationError` for a corrupt one or one
        whose figures are not a sticker's."""
        reg = cls._from_payload(files.load(path, KIND).payload, path)
        reg._check(path)
        return reg

    @classmethod
    def _from_payload(cls, p: dict[str, Any], path: str | Path) -> RegisteredSticker:
        try:
            shape = str(p["shape"])
            if shape not in SIZE_KEYS:
                raise ValueError(f"shape {shape!r} is not one of disc, ring, rect")
            sizes = {k: float(p["sizes_mm"][k]) * MM for k in SIZE_KEYS[shape]}
            reg = cls(str(p["name"]), shape, sizes, float(p["thickness_mm"]) * MM, float(p["remanence_uT"]) * UT,
                      float(p["remanence_sd_uT"]) * UT, np.array(p["layers"], float), np.array(p["layers_sd"], float),
                      np.array(p["dipole_positions_mm"], float).reshape(-1, 3) * MM,
                      np.array(p["dipole_moments"], float), str(p["model"]),
                      {k: float(v) * UT for k, v in p.get("heldout_rms_uT", {}).items()},
                      float(p["residual_rms_uT"]) * UT, float(p["signal_rms_uT"]) * UT,
                      float(p.get("motion_time_s", 0.0)))
            if "seen_remanence_uT" in p:
                reg.seen_remanence = float(p["seen_remanence_uT"]) * UT
                reg.seen_remanence_sd = float(p["seen_remanence_sd_uT"]) * UT
            if "face_touch_sd_mm" in p:
                reg.face_sd = float(p["face_touch_sd_mm"]) * MM
        except (KeyError, TypeError, ValueError) as e:
            raise CalibrationError(f"{path}: [payload] is incomplete or malformed ({e})") from None
        return reg

    def _check(self, path: str | Path) -> None:
        sizes_ok = all(np.isfinite(v) and 0 < v < 0.2 for v in (*self.sizes.values(), self.thickness))
        if not sizes_ok or (self.shape == "ring" and self.sizes["inner_radius"] >= self.sizes["outer_radius"]):
            raise CalibrationError(f"{path}: [payload] sizes must be positive and under 200 mm (a ring's inner "
                                   "radius below its outer one)")
        L = self.layers
        if (L.ndim != 1 or not 1 <= len(L) <= 10 or L.shape != self.layers_sd.shape or not np.all(np.isfinite(L))
                or abs(L.mean() - 1.0) > 1e-3 or np.any(L < -0.5)):
            raise CalibrationError(f"{path}: [payload] layers must be 1 to 10 finite relative remanences of "
                                   f"mean 1 (and as many layers_sd); instead received {L.tolist()}")
        seen, seen_sd = self.seen_remanence, self.seen_remanence_sd
        seen_ok = seen is None or (seen_sd is not None and 0.5 * self.remanence < seen < 2 * self.remanence
                                   and 0 <= seen_sd < seen)
        if (not (10 * UT < self.remanence < 10.0) or len(self.dipole_moments) != len(self.dipole_positions)
                or not seen_ok):
            raise CalibrationError(f"{path}: [payload] remanence_uT must be 10 uT to 10 T, seen_remanence_uT "
                                   "within 0.5x to 2x of it, and each dipole needs a position and a moment")
