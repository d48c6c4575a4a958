"""The physics-model estimator (``--method model``): `ModelLocalizer` scans, fits the
sticker's exact field (`fit_model`, a `ModelFit`) and returns only what its trust gate
passes. Settings: `ModelConfig`. The field it fits: `StickerFieldModel`.

Modules: procedure (the scans and the gate's verdict), fit (one fit), objective (its
residual and Jacobian), start (the grid start), params (the unknowns), samples (the data),
field and fast_field (the sticker's field), solver (Levenberg-Marquardt), gate, config.
"""

from .config import ModelConfig
from .field import FieldProfile, StickerFieldModel, tilted_frame
from .fit import ModelFit, fit_model
from .params import GRADIENT_BASIS, GRADIENT_UNIT, Parameters
from .procedure import ModelLocalizer, RegisteredModel
from .samples import BinnedPass, bin_pass, bin_scan

__all__ = ["GRADIENT_BASIS", "GRADIENT_UNIT", "BinnedPass", "FieldProfile", "ModelConfig", "ModelFit",
           "ModelLocalizer", "Parameters", "RegisteredModel", "StickerFieldModel", "bin_pass", "bin_scan",
           "fit_model", "tilted_frame"]
