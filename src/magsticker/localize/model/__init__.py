"""The physics-model estimator (``--method model``)."""

from .field import FieldProfile, StickerFieldModel, tilted_frame
from .procedure import GRADIENT_BASIS, GRADIENT_UNIT, ModelLocalizer, bin_scan

__all__ = ["GRADIENT_BASIS", "GRADIENT_UNIT", "FieldProfile", "ModelLocalizer", "StickerFieldModel", "bin_scan",
           "tilted_frame"]
