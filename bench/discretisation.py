"""
Print how each discretisation method matches the continuous controller, and its Ts limits.

    .venv/bin/python bench/discretisation.py
"""

import math

import numpy as np
from resonant_ctrl.controller import (
    design_resonant, discretize, max_stable_sample_time, METHODS, MotorPlant, nyquist_limit,
    PAPER_T, sampled_loop_radius)


def main() -> None:
    """Print the table."""
    w0 = math.sqrt(1.677)
    design = design_resonant(MotorPlant(), 10 * PAPER_T, w0)
    near = w0 * np.array([0.5, 0.9, 0.99, 0.999, 1.001, 1.01, 1.1, 2.0])
    band = np.logspace(-2, math.log10(2 * math.pi * 50), 400)
    print(f'paper design (lambda = 10 T, omega0^2 = 1.677), Ts = 1 ms; Nyquist limit '
          f'{nyquist_limit(design) * 1e3:.3f} ms')
    print(f'{"method":<15} {"err near w0":>12} {"err <= 50 Hz":>13} {"resonant angle/Ts":>18} '
          f'{"loop radius":>12} {"max stable Ts":>14}')
    for method in METHODS:
        discrete = discretize(design, 1e-3, method)
        errors = [float(np.max(np.abs(discrete.frequency_response(w)
                                      / design.frequency_response(1j * w) - 1)))
                  for w in (near, band)]
        poles = np.roots([1.0, discrete.resonant.a1, discrete.resonant.a2])
        angle = float(np.max(np.abs(np.angle(poles)))) / 1e-3
        print(f'{method:<15} {errors[0]:>12.3e} {errors[1]:>13.3e} {angle:>18.12f} '
              f'{sampled_loop_radius(discrete):>12.6f} '
              f'{max_stable_sample_time(design, method) * 1e3:>11.3f} ms')
    print(f'(omega0 = {w0:.12f} rad/s)')


if __name__ == '__main__':
    main()
