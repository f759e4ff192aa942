"""
Plant simulation: the joint drives, DC motors behind gears, sampled exactly (no rclpy).

The motor itself is :class:`resonant_ctrl.motor.MotorPlant`; a :class:`MotorModel` drive holds
one. The rigid arm in MuJoCo is :mod:`resonant_ctrl.sim.rigid_arm` (imported on demand: it
loads MuJoCo); its mass properties and gravity torques :mod:`resonant_ctrl.sim.rigid_body`.
"""

from resonant_ctrl.sim.motor import (
    JointDrives,
    MotorBank,
    MotorModel,
    zoh_coefficients,
)

__all__ = [
    'JointDrives',
    'MotorBank',
    'MotorModel',
    'zoh_coefficients',
]
