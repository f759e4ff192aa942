"""
Print the overshoot of a saturated step for each anti-windup scheme (one joint, 1 kHz).

    .venv/bin/python bench/antiwindup.py

The motor (paper values) is sampled exactly (ZOH); the reference steps by 20 and 100 rad of
motor angle with a 12 V limit, which saturates the controller for tens of milliseconds.
"""

import math

from resonant_ctrl.controller import (
    ANTI_WINDUP_MODES, design_resonant, DiscreteController, discretize, MotorPlant, PAPER_T)
from resonant_ctrl.sim.motor import MotorModel


def overshoot(anti_windup: str, limit: float, step: float) -> tuple[float, float, float]:
    """Return (overshoot %, final error, share of saturated steps)."""
    design = design_resonant(MotorPlant(), 10 * PAPER_T, math.sqrt(1.677))
    controller = DiscreteController(discretize(design), limit, anti_windup)
    motor = MotorModel()
    peak, saturated, error = -math.inf, 0, math.nan
    for _ in range(6000):
        y = motor.motor_angle
        peak = max(peak, y)
        u = controller.step(step - y)
        saturated += controller.saturated
        motor.step(u)
        error = abs(step - motor.motor_angle)
    return 100 * (peak - step) / step, error, saturated / 6000


def main() -> None:
    """Print the table."""
    print(f'{"scheme":<17} {"limit":>6} {"step":>6} {"overshoot %":>12} {"|e| at 6 s":>11} '
          f'{"saturated":>10}')
    for step in (20.0, 100.0):
        for scheme, limit in [('none', math.inf)] + [(s, 12.0) for s in ANTI_WINDUP_MODES]:
            over, error, share = overshoot(scheme, limit, step)
            print(f'{scheme:<17} {limit:>6g} {step:>6g} {over:>12.2f} {error:>11.2e} '
                  f'{share:>10.1%}')
    print("(the unsaturated loop overshoots 41 %: the resonant design's own step response)")


if __name__ == '__main__':
    main()
