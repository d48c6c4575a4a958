"""Contact: stop rules, minimum-contact detectors and grasp, force calibration and estimation."""

from .detectors import ContactEvent, KinkDetector, SlopeChangeDetector, StepGradientDetector, ThresholdDetector
from .force import ForceCalibration, ForceEstimate, ForceEstimator, fit_force_calibration
from .minimum_contact import MinimumContactConfig, MinimumContactResult, Stop, minimum_contact_grasp
from .rules import AllOf, AnyOf, ChangeFrom, Channel, FallBelowMax, Gradient, Not, RiseAboveMin, Rule, Settled

__all__ = ["AllOf", "AnyOf", "ChangeFrom", "Channel", "ContactEvent", "FallBelowMax",
           "ForceCalibration", "ForceEstimate", "ForceEstimator", "Gradient", "KinkDetector",
           "MinimumContactConfig", "MinimumContactResult", "Not", "RiseAboveMin", "Rule", "Settled",
           "SlopeChangeDetector", "StepGradientDetector", "Stop", "ThresholdDetector",
           "fit_force_calibration", "minimum_contact_grasp"]
