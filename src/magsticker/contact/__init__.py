"""Contact: stop rules, minimum-contact detectors, force calibration and estimation."""

from .detectors import ContactEvent, SlopeChangeDetector, StepGradientDetector, ThresholdDetector
from .force import ForceCalibration, ForceEstimate, ForceEstimator, fit_force_calibration
from .rules import AllOf, AnyOf, ChangeFrom, Channel, FallBelowMax, Gradient, Not, RiseAboveMin, Rule, Settled

__all__ = ["AllOf", "AnyOf", "ChangeFrom", "Channel", "ContactEvent", "FallBelowMax",
           "ForceCalibration", "ForceEstimate", "ForceEstimator", "Gradient", "Not", "RiseAboveMin",
           "Rule", "Settled", "SlopeChangeDetector", "StepGradientDetector", "ThresholdDetector",
           "fit_force_calibration"]
