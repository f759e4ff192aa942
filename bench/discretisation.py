"""
Print how each discretisation method matches the continuous controller, and its Ts limits.

    .venv/bin/python bench/discretisation.py [--out FILE]

``--out`` also writes the table as JSON rows (``benchlib.write_rows``; keys in
``bench/schema.py``).
"""

import argparse
import math
import sys

import benchlib
import numpy as np
from resonant_ctrl.controller import (
    design_resonant, discretize, max_stable_sample_time, METHODS, MotorPlant, nyquist_limit,
    PAPER_T, sampled_loop_radius)


def main(argv: list[str] | None = None) -> int:
    """Print the table (and write it to ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', default=None, help='also write the rows as JSON here')
    args = parser.parse_args(argv)
    w0 = math.sqrt(1.677)
    design = design_resonant(MotorPlant(), 10 * PAPER_T, w0)
    near = w0 * np.array([0.5, 0.9, 0.99, 0.999, 1.001, 1.01, 1.1, 2.0])
    band = np.logspace(-2, math.log10(2 * math.pi * 50), 400)
    print(f'paper design (lambda = 10 T, omega0^2 = 1.677), Ts = 1 ms; Nyquist limit '
          f'{nyquist_limit(design) * 1e3:.3f} ms')
    print(f'{"method":<15} {"err near w0":>12} {"err <= 50 Hz":>13} {"resonant angle/Ts":>18} '
          f'{"loop radius":>12} {"max stable Ts":>14}')
    rows = []
    for method in METHODS:
        discrete = discretize(design, 1e-3, method)
        errors = [float(np.max(np.abs(discrete.frequency_response(w)
                                      / design.frequency_response(1j * w) - 1)))
                  for w in (near, band)]
        poles = np.roots([1.0, discrete.resonant.a1, discrete.resonant.a2])
        angle = float(np.max(np.abs(np.angle(poles)))) / 1e-3
        row = {'method': method, 'error_near_w0': errors[0], 'error_to_50hz': errors[1],
               'resonant_angle_per_ts': angle, 'loop_radius': sampled_loop_radius(discrete),
               'max_stable_ts_ms': max_stable_sample_time(design, method) * 1e3}
        rows.append(row)
        print(f'{method:<15} {errors[0]:>12.3e} {errors[1]:>13.3e} {angle:>18.12f} '
              f'{row["loop_radius"]:>12.6f} {row["max_stable_ts_ms"]:>11.3f} ms')
    print(f'(omega0 = {w0:.12f} rad/s)')
    if args.out:
        benchlib.write_rows(args.out, rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
