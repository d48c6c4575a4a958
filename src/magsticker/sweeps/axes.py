"""The axes a sweep may vary: scene-file keys (sticker, sensor, start, arm) and plan keys.

Each axis is named as in a scene file (``sticker.radius_mm``, ``sensor.gain_sel``,
``start.standoff_mm``) or, for the localization plan, ``plan.KEY`` (``plan.method``,
``plan.pass_length_mm``, ...). Values are in the scene file's human units.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..units import MM


@dataclass(frozen=True)
class Axis:
    """One thing a sweep may vary.

    Attributes:
        key: its name in a sweep spec.
        kind: "number", "integer" or "choice" (a string from ``choices``).
        choices: the allowed strings of a choice axis.
        model_field: for a plan axis of the model method, its ``ModelConfig`` field.
        to_si: the factor from the spec's unit to the field's SI unit.
    """

    key: str
    kind: str
    choices: tuple[str, ...] = ()
    model_field: str = ""
    to_si: float = 1.0


def _num(key: str) -> Axis:
    return Axis(key, "number")


def _int(key: str) -> Axis:
    return Axis(key, "integer")


def _plan(key: str, field: str, to_si: float, kind: str = "number") -> Axis:
    return Axis(key, kind, model_field=field, to_si=to_si)


METHOD_NAMES = ("scan-1d", "scan-2d", "gauss-1d", "gauss-2d", "gauss-3d", "gauss-3d-code", "model")

#: every axis a sweep may vary, by key
AXES: dict[str, Axis] = {a.key: a for a in (
    Axis("sticker.shape", "choice", ("disc", "ring", "rect")),
    _num("sticker.radius_mm"), _num("sticker.thickness_mm"), _num("sticker.inner_radius_mm"),
    _num("sticker.outer_radius_mm"), _num("sticker.length_mm"), _num("sticker.width_mm"),
    _num("sticker.remanence_uT"), _num("sticker.youngs_modulus_kPa"),
    _int("sensor.gain_sel"), _int("sensor.resolution"), _int("sensor.oversampling"),
    _int("sensor.digital_filter"), _num("sensor.rate_hz"),
    _num("start.standoff_mm"), _num("start.box_mm"), _num("arm.speed_mm_s"),
    Axis("plan.method", "choice", METHOD_NAMES),
    _plan("plan.pass_length_mm", "pass_length", MM),
    _plan("plan.scan_speed_mm_s", "scan_speed", MM),
    _plan("plan.search_spacing_mm", "search_spacing", MM),
    _plan("plan.close_standoff_mm", "close_standoff", MM),
    _plan("plan.strong_standoff_mm", "strong_standoff", MM),
    _plan("plan.approach_fraction", "approach_fraction", 1.0),
    _plan("plan.max_extra_passes", "max_extra_passes", 1.0, "integer"),
)}

#: the size keys each sticker shape reads (a design that changes the shape drops the others)
SHAPE_KEYS = {"disc": ("radius_mm",), "ring": ("inner_radius_mm", "outer_radius_mm"),
              "rect": ("length_mm", "width_mm")}

Value = float | int | str
