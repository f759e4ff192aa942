"""
Time one tip state of each path kind: what the trajectory node pays per reference (1 kHz).

    .venv/bin/python bench/paths.py [--number 20000] [--repeat 7] [--accuracy 2000]

For each ``path.kind`` under each ``speed.law`` (the defaults of ``config/tracking.yaml`` with
``-p path.kind:=KIND speed.law:=LAW``), the trajectory of the run
(``resonant_ctrl.config.factories.trajectory_from``) is stepped as the node steps it: ``state(t,
previous)`` at 1 ms steps, the previous state passed on; best of ``--repeat`` ``timeit``
repeats of ``--number`` states, in µs per state. Floor: the paper's ``Ellipse`` (the default
run, warm-started Newton on the incomplete elliptic integral). For scale: the vectorised exact
computation (``PathTrajectory.sample`` at one time), what a state cost before the float-math
path. Accuracy: the largest position difference between ``state`` and the exact ``sample``
over ``--accuracy`` times of two periods.

Writes ``bench/results/paths.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import sys
import timeit
from typing import Any

import benchlib
from benchlib import figure
import numpy as np
from resonant_ctrl.config import load_run_config
from resonant_ctrl.params import PATH_KINDS, SPEED_LAWS
from resonant_ctrl.trajectory import PathTrajectory

TARGET_US = 20.0  # 1000 references a second in Python leave about this much per state


def stepper(trajectory: Any) -> Any:
    """Return a call that advances ``trajectory`` by one 1 ms state, as the node does."""
    clock = {'k': 0, 'previous': None}

    def step() -> None:
        k = clock['k']
        clock['previous'] = trajectory.state(k * 1e-3, clock['previous'])
        clock['k'] = k + 1

    return step


def accuracy(trajectory: PathTrajectory, count: int) -> float:
    """Return the largest |state - sample| in position over two periods [m]."""
    t = np.linspace(0.0, 2.0 * trajectory.period, count)
    exact = trajectory.sample(t).position
    fast = np.array([trajectory.state(value).position for value in t])
    return float(np.abs(fast - exact).max())


def main(argv: list[str] | None = None) -> int:
    """Print µs per state and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--number', type=int, default=20000, help='states per repeat')
    parser.add_argument('--repeat', type=int, default=7)
    parser.add_argument('--accuracy', type=int, default=2000,
                        help='times of the accuracy check (0 = none)')
    args = parser.parse_args(argv)
    config = benchlib.ROOT / 'config' / 'tracking.yaml'

    def best_us(call: Any, number: int) -> float:
        return min(timeit.repeat(call, number=number, repeat=args.repeat)) / number * 1e6

    floor = best_us(stepper(load_run_config(config).trajectory), args.number)
    rows, figures, details = [], [], {'floor_us': floor, 'cases': {}}
    for law in SPEED_LAWS:
        for kind in PATH_KINDS:
            trajectory = load_run_config(config, {'/**': {'path.kind': kind,
                                                          'speed.law': law}}).trajectory
            us = best_us(stepper(trajectory), args.number)
            case: dict[str, Any] = {'us_per_state': us}
            if isinstance(trajectory, PathTrajectory):
                case['exact_sample_us'] = best_us(lambda: trajectory.sample(0.1234),
                                                  max(1, args.number // 20))
                if args.accuracy:
                    case['position_error_m'] = accuracy(trajectory, args.accuracy)
            details['cases'][f'{kind}/{law}'] = case
            rows.append((kind, law, us, case.get('exact_sample_us'),
                         case.get('position_error_m')))
            figures.append(figure(
                f'state of {kind}, speed.law {law}', us, 'us', floor, target=TARGET_US,
                note='µs per state(t, previous) at 1 ms steps, best of '
                     f'{args.repeat} x {args.number}; floor: the Ellipse of the default run'))
    print(f'{"path.kind":<18} {"speed.law":<9} {"state [µs]":>10} {"exact [µs]":>10} '
          f'{"|state - exact| [m]":>20}')
    for kind, law, us, exact, error in rows:
        print(f'{kind:<18} {law:<9} {us:10.2f} '
              f'{"" if exact is None else f"{exact:10.1f}":>10} '
              f'{"" if error is None else f"{error:20.2e}":>20}')
    print(f'floor: the Ellipse of the default run {floor:.2f} µs per state')
    sys.stdout.flush()
    benchlib.print_figures('paths', figures)
    benchlib.write_results('paths', figures, details)
    return 0


if __name__ == '__main__':
    sys.exit(main())
