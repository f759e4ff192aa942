"""
Print the resonant controller against λ-tuned PD and PID baselines (closed loop, no ROS).

    .venv/bin/python bench/baselines.py [--smoke] [--out FILE]

The same motors, λ, sample time and voltage limit (:mod:`resonant_ctrl.controller.baseline`):
for each λ / T, the robustness peaks of joint 2's loop (Ms, Mp, Mn; the joints differ only by
the gear, which does not change them) and the tip error of loop 1 and of loops 2 on, with the
peak voltage. The same as ``resonant-ctrl simulate --lambda-factor F [--baseline pd|pid]``.
``--smoke``: λ = 10 T only, two loops (``make bench-smoke``). ``--out`` also writes the table
as JSON rows (``benchlib.write_rows``; keys in ``bench/schema.py``).
"""

import argparse
import sys

import benchlib
from resonant_ctrl.config import default_config
from resonant_ctrl.config import load_run_config
from resonant_ctrl.controller import design_resonant, design_robustness
from resonant_ctrl.controller.baseline import baseline_robustness, lambda_baseline
from resonant_ctrl.study import simulate_run, tuned


def main(argv: list[str] | None = None) -> int:
    """Print the table (and write it to ``--out``)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--smoke', action='store_true',
                        help='one lambda, two loops (a quick check)')
    parser.add_argument('--out', default=None, help='also write the rows as JSON here')
    args = parser.parse_args(argv)
    factors = (10.0,) if args.smoke else (10.0, 3.0, 1.5)
    loops = 2 if args.smoke else 3
    config = load_run_config(default_config())
    plant = config.plants[1]  # joint2, the largest gear
    print(f'{"controller":<10} {"λ/T":>4} {"Ms":>6} {"Mp":>6} {"Mn":>6} {"loop 1 [mm]":>12} '
          f'{"loops 2+ [mm]":>14} {"peak |u| [V]":>13}')
    rows = []
    for factor in factors:
        for kind in ('pd', 'pid', None):
            if kind is None:
                figures = design_robustness(design_resonant(plant, factor * plant.T,
                                                            config.omega0))
            else:
                figures = baseline_robustness(lambda_baseline(kind, plant, factor * plant.T),
                                              plant)
            run = simulate_run(tuned(config, factor), loops, baseline=kind)
            period = config.period
            errors = [e * 1e3 for e in run.max_error_per_loop(period)]
            rows.append({'controller': kind or 'resonant', 'lambda_factor': factor,
                         'Ms': figures.Ms.value, 'Mp': figures.Mp.value, 'Mn': figures.Mn.value,
                         'error_loop1_mm': errors[0], 'error_loops2_mm': max(errors[1:]),
                         'peak_voltage_v': float(abs(run.voltages).max())})
            print(f'{kind or "resonant":<10} {factor:>4g} {figures.Ms.value:>6.3f} '
                  f'{figures.Mp.value:>6.3f} {figures.Mn.value:>6.1f} {errors[0]:>12.4g} '
                  f'{max(errors[1:]):>14.4g} {abs(run.voltages).max():>13.2f}')
    if args.out:
        benchlib.write_rows(args.out, rows)
    return 0


if __name__ == '__main__':
    sys.exit(main())
