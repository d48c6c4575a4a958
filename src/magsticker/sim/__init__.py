"""Everything simulated, and the only place that knows the truth.

The truth (imperfect stickers, chip mounting, ambient, arm errors), the fast kinematic
world, the force stand, the grasp world, the MuJoCo world, the franky-sim server and the
virtual serial devices, and the trial harness that runs an estimator in a world and
scores it. Estimators, contact rules, calibrations and tasks never import this package:
they see a world only through the ``Arm``, ``Gripper`` and ``Magnetometer`` interfaces
(docs/architecture.md).
"""
