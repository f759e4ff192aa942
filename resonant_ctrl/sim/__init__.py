"""Plant simulation: the joint drives, DC motors behind gears, sampled exactly (no rclpy)."""

from resonant_ctrl.sim.motor import (
    MotorBank,
    MotorModel,
    PAPER_GAIN,
    PAPER_GEAR_RATIOS,
    PAPER_TIME_CONSTANT,
    zoh_coefficients,
)

__all__ = [
    'MotorBank',
    'MotorModel',
    'PAPER_GAIN',
    'PAPER_GEAR_RATIOS',
    'PAPER_TIME_CONSTANT',
    'zoh_coefficients',
]
