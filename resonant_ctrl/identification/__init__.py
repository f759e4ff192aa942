"""
Identification of the joint drives from recorded experiments (no rclpy).

:mod:`~resonant_ctrl.identification.excitation` builds the excitation signals (``chirp``,
``prbs``, ``steps``; :data:`EXPERIMENTS`) and checks them against the voltage and joint limits
on the nominal model; :mod:`~resonant_ctrl.identification.fit` fits each joint's ``K``, ``T``
(``K / (s (T s + 1))`` to the motor angle, behind its gear), Coulomb friction as an equivalent
voltage (or a soft friction: its lead and width too) and an optional load, with confidence
intervals, and gives the parameter settings (``jointN.K``, ``jointN.T``,
``jointN.friction_voltage``, the soft friction's feedforward); :mod:`~resonant_ctrl.
identification.coupling` gives the inputs through which an arm's other joints move a joint.
"""

from resonant_ctrl.identification.excitation import (
    check_safety, chirp, Excitation, EXPERIMENTS, prbs, predict_joint_motion, SafetyReport,
    steps)
from resonant_ctrl.identification.fit import (
    Estimate, FRICTIONS, identify_joint, identify_joints, JointIdentification, LOADS,
    merged_settings, shared_settings, simulate_joint, simulate_soft_joint)

__all__ = [
    'check_safety', 'chirp', 'Estimate', 'Excitation', 'EXPERIMENTS', 'FRICTIONS',
    'identify_joint', 'identify_joints', 'JointIdentification', 'LOADS', 'merged_settings',
    'predict_joint_motion', 'prbs', 'SafetyReport', 'shared_settings', 'simulate_joint',
    'simulate_soft_joint', 'steps',
]
