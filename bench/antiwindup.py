"""
Print the overshoot of a saturated step for each anti-windup scheme (one joint, 1 kHz).

    .venv/bin/python bench/antiwindup.py [--out FILE]

The motor (paper values) is sampled exactly (ZOH); the reference steps by 20 and 100 rad of
motor angle with a 12 V limit, which saturates the controller for tens of milliseconds.
``--out`` also writes the table as JSON rows (``benchlib.write_rows``; keys in
``bench/schema.py``).
"""

import argparse
import math
import sys

import benchlib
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


def main(argv: list[str] | None = None) -> int:
    """Print the table (and write it to ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', default=None, help='also write the rows as JSON here')
    args = parser.parse_args(argv)
    print(f'{"scheme":<17} {"limit":>6} {"step":>6} {"overshoot %":>12} {"|e| at 6 s":>11} '
          f'{"saturated":>10}')
    rows = []
    for step in (20.0, 100.0):
        for scheme, limit in [('none', math.inf)] + [(s, 12.0) for s in ANTI_WINDUP_MODES]:
            over, error, share = overshoot(scheme, limit, step)
            rows.append({'scheme': scheme, 'limit_v': limit, 'step_rad': step,
                         'overshoot_pct': over, 'final_error_rad': error,
                         'saturated_share': share})
            print(f'{scheme:<17} {limit:>6g} {step:>6g} {over:>12.2f} {error:>11.2e} '
                  f'{share:>10.1%}')
    print("(the unsaturated loop overshoots 41 %: the resonant design's own step response)")
    if args.out:
        benchlib.write_rows(args.out, rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
