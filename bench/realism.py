"""
Print what encoder quantisation and measurement noise do to the tracking (closed loop, no ROS).

    .venv/bin/python bench/realism.py [--smoke] [--out FILE]

For the paper's tuning (H = 1, λ = 10 T), two resonant pairs at the same λ and the tuning
``resonant-ctrl tune`` picks (H = 2, λ = 4 T): the largest tip error from loop 2 on, and the
RMS of the voltage difference from the ideal-sensor run over loops 2 and 3 (the "chatter" the
sensor puts on the motor voltage), for an encoder of N counts per motor revolution
(``motor_sim`` ``encoder_counts_per_rev``) and for white noise on the measured motor angle
(``noise_std``). The same as ``resonant-ctrl simulate -p motor_sim:encoder_counts_per_rev:=N``.
``--smoke``: the paper's tuning only, three sensors, two loops (``make bench-smoke``).
``--out`` also writes the table as JSON rows (``benchlib.write_rows``; keys in
``bench/schema.py``).
"""

import argparse
import sys

import benchlib
import numpy as np
from resonant_ctrl.config import default_config
from resonant_ctrl.study import simulate_config

TUNINGS = ((1, 10.0), (2, 10.0), (2, 4.0))
SENSORS = ((0, 0.0), (1024, 0.0), (4096, 0.0), (65536, 0.0), (0, 1e-3), (0, 1e-2))


def main(argv: list[str] | None = None) -> int:
    """Print the table (and write it to ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--smoke', action='store_true',
                        help='one tuning, three sensors, two loops (a quick check)')
    parser.add_argument('--out', default=None, help='also write the rows as JSON here')
    args = parser.parse_args(argv)
    tunings = TUNINGS[:1] if args.smoke else TUNINGS
    sensors = (SENSORS[0], SENSORS[1], SENSORS[4]) if args.smoke else SENSORS
    loops = 2 if args.smoke else 3
    config = str(default_config())
    print(f'{"H":>2} {"λ/T":>4} {"encoder":>8} {"noise [rad]":>11} {"loops 2+ [mm]":>14} '
          f'{"u chatter RMS j1, j2, j3 [V]":>30}')
    rows = []
    for harmonics, factor in tunings:
        ideal, period = simulate_config(config, loops, factor, None, harmonics)
        later = ideal.time >= period
        for counts, noise in sensors:
            sensor = {'motor_sim': {'encoder_counts_per_rev': counts, 'noise_std': noise}}
            run, _ = simulate_config(config, loops, factor, None, harmonics, sensor)
            error = max(run.max_error_per_loop(period)[1:]) * 1e3
            chatter = np.sqrt(np.mean((run.voltages[later] - ideal.voltages[later]) ** 2,
                                      axis=0))
            rows.append({'harmonics': harmonics, 'lambda_factor': factor,
                         'encoder_counts_per_rev': counts, 'noise_std_rad': noise,
                         'error_loops2_mm': error, 'chatter_rms_v': chatter})
            print(f'{harmonics:>2} {factor:>4g} {counts or "ideal":>8} {noise:>11g} '
                  f'{error:>14.4g} {", ".join(f"{c:.3g}" for c in chatter):>30}')
    if args.out:
        benchlib.write_rows(args.out, rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
