"""
Time one 1 kHz cycle of the controllers: the library ``step`` and the bank of three joints.

    .venv/bin/python bench/controller_step.py

Floor: one hand-written float biquad update per joint, in the same run.
"""

import math
import timeit

import numpy as np
from resonant_ctrl.controller import (
    design_resonant, DiscreteController, discretize, MotorPlant, PAPER_GEAR_RATIOS, PAPER_T)
from resonant_ctrl.controller.bank import BankSettings, ControllerBank, JointTuning


def best_us(statement, number: int = 20000, repeat: int = 7) -> float:
    """Return the best time per call [µs]."""
    return min(timeit.repeat(statement, number=number, repeat=repeat)) / number * 1e6


def main() -> None:
    """Print µs per call."""
    design = design_resonant(MotorPlant(), 10 * PAPER_T, math.sqrt(1.677))
    controller = DiscreteController(discretize(design), 24.0)
    bank = ControllerBank(BankSettings(
        tuple(JointTuning(22.515, PAPER_T, n, 10 * PAPER_T, 24.0) for n in PAPER_GEAR_RATIOS),
        math.sqrt(1.677), 1e-3, 'tustin_prewarp', 'back_calculation'))
    setpoint, measured = (0.1, 0.2, 0.3), (0.1001, 0.1999, 0.3002)
    b0, b1, b2, a1, a2 = 0.5, 0.1, 0.4, -1.9, 0.95
    state = [0.0, 0.0]

    def biquad(x: float = 0.001) -> float:
        y = b0 * x + state[0]
        state[0] = b1 * x - a1 * y + state[1]
        state[1] = b2 * x - a2 * y
        return y

    def biquads() -> None:
        biquad()
        biquad()
        biquad()

    vector = np.zeros(3)

    def numpy_three() -> None:
        np.multiply(vector, 2.0, out=vector)

    rows = [
        ('DiscreteController.step, one joint', best_us(lambda: controller.step(0.001))),
        ('ControllerBank.update, three joints', best_us(lambda: bank.update(setpoint,
                                                                            measured))),
        ('floor: three hand-written float biquads', best_us(biquads)),
        ('for scale: one numpy ufunc on 3 floats', best_us(numpy_three)),
    ]
    for name, value in rows:
        print(f'{name:<42} {value:8.3f} µs')


if __name__ == '__main__':
    main()
