"""What a sticker design allows, from the physics of the nominal sticker and chip settings.

``force_range``: the force at the compression limit (half the thickness), or where the
chip saturates if that comes first; ``force_resolution``: the force one noise sd of
signal stands for at the range's top.
``contact_resolution``: the smallest pressing force whose signal change reaches three
noise sds. Both model a uniform disc under the fingertip pad (the force stand's model
with no settling and no clumps); other shapes give None. ``detection_range``: the largest
lateral offset, at the trial start's standoff, where the field at the chip is still five
noise sds (any shape). SI units: N, m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..localize.model import StickerFieldModel
from ..physics.compression import PressedDisc, pressed_magnets
from ..spec.scene import Scene
from ..spec.sticker import StickerSpec
from ..units import MM

CONTACT_SDS = 3.0  #: noise sds of signal change that count as a contact
DETECT_SDS = 5.0  #: noise sds of field that count as the sticker in sight


@dataclass(frozen=True)
class StickerLimits:
    """A design's physical limits.

    Attributes:
        force_range: N, or None for a shape the pressing model does not cover.
        force_limit: what ends the range: "compression" (half the thickness, the damage
            limit) or "saturation" (the chip's range).
        force_resolution: N of force per noise sd of signal at the range's top.
        contact_resolution: N (None: not a disc, or no press reaches the threshold).
        detection_range: m, lateral, at the start standoff.
    """

    force_range: float | None
    force_limit: str
    force_resolution: float | None
    contact_resolution: float | None
    detection_range: float


def sticker_limits(scene: Scene, sticker: str | None = None) -> StickerLimits:
    """The limits of ``scene``'s sticker (the first if None) with its sensor settings."""
    spec = scene.sticker(sticker)
    sigma = float(np.max(scene.sensor.settings.noise_sd))
    reach = detection_range(spec, scene.start.standoff + scene.sensor.depth, sigma)
    if spec.shape != "disc":
        return StickerLimits(None, "", None, None, reach)
    force, limit, resolution, contact = _pressing(spec, scene)
    return StickerLimits(force, limit, resolution, contact, reach)


def detection_range(spec: StickerSpec, height: float, sigma: float, farthest: float = 0.15) -> float:
    """Largest lateral offset, m, at ``height`` m above the face (chip to face), where |B| at
    the chip reaches ``DETECT_SDS`` times ``sigma`` T; searched out to ``farthest`` m along u."""
    rho = np.linspace(0.0, farthest, 601)
    pts = np.column_stack([rho, np.zeros_like(rho), np.full_like(rho, height)])
    b = np.linalg.norm(StickerFieldModel(spec).local_unit(pts) * spec.remanence, axis=1)
    seen = np.nonzero(b >= DETECT_SDS * sigma)[0]
    return float(rho[seen[-1]]) if len(seen) else 0.0


def _pressing(spec: StickerSpec, scene: Scene, steps: int = 40) -> tuple[float, str, float, float | None]:
    """(force range N, what ends it, force resolution there N, contact resolution N) of
    pressing the nominal disc by up to half its thickness."""
    st = PressedDisc(spec.radius, spec.thickness, spec.remanence, 0.0, "top", 1, np.zeros((0, 3)),
                     np.zeros((0, 3)), float(spec.youngs_modulus))
    mech = st.mechanics()
    settings = scene.sensor.settings
    x = np.linspace(0.0, spec.thickness / 2, steps + 1)
    chip = np.c_[np.zeros((len(x), 2)), scene.sensor.depth - x]  # the pad's surface at -x
    b = np.array([pressed_magnets(st, mech, xi).field(c[None])[0] for xi, c in zip(x, chip, strict=True)])
    change = np.abs(np.linalg.norm(b, axis=1) - np.linalg.norm(b[0]))
    force = np.asarray(mech.force_static(x), float)
    sigma = float(np.max(settings.noise_sd))
    end, limit = len(x) - 1, "compression"
    saturated = np.nonzero(np.any(np.abs(b) > settings.field_range, axis=1))[0]
    if len(saturated):
        end, limit = max(int(saturated[0]) - 1, 0), "saturation"
    per_newton = (change[end] - change[max(end - 1, 0)]) / max(force[end] - force[max(end - 1, 0)], 1e-12)
    resolution = sigma / per_newton if per_newton > 0 else float("inf")
    felt = np.nonzero(change >= CONTACT_SDS * sigma)[0]
    contact = None if not len(felt) else float(np.interp(CONTACT_SDS * sigma, change[: felt[0] + 1],
                                                         force[: felt[0] + 1]))
    return float(force[end]), limit, float(resolution), contact


def describe_limits(lim: StickerLimits) -> str:
    """The limits in one line, human units."""
    force = "-" if lim.force_range is None else f"{lim.force_range:.1f} N ({lim.force_limit})"
    if lim.force_resolution is not None:
        force = force[:-1] + f", {lim.force_resolution:.1f} N per noise sd there)"
    contact = "-" if lim.contact_resolution is None else f"{lim.contact_resolution:.2f} N"
    return f"force range {force}, contact felt from {contact}, found out to {lim.detection_range / MM:.0f} mm"
