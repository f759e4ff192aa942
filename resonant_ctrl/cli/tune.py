"""
``resonant-ctrl tune``: choose λ and the number of resonant pairs by closed-loop simulation.

Sweeps λ / T (the same for every joint) and H, simulates each tuning
(:mod:`resonant_ctrl.study.tuning`), and prints the trade-off table and the tuning with the
smallest steady tip error among those with ``Ms <= --ms-max`` that never saturate, with the
``-p`` overrides that run it in the graph.

The simulations run in parallel: ``--jobs N`` local worker processes (default: every core;
``--jobs 1`` one after the other in this process), or ``--scheduler tcp://HOST:8786`` on the
workers of an existing Dask cluster. A progress bar goes to stderr when it is a terminal
(``--progress`` / ``--no-progress`` force it on or off); stdout carries only the table or the
JSON.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time
from typing import TextIO

from resonant_ctrl.cli.run import add_override_argument
from resonant_ctrl.config import default_config


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``tune`` subcommand."""
    from resonant_ctrl.study.tuning import (DEFAULT_FACTORS, DEFAULT_MS_MAX,
                                            DEFAULT_SCHEDULER_TIMEOUT)
    parser = subparsers.add_parser(
        'tune', help='choose lambda and the number of resonant pairs by simulation',
        description='Simulate every (lambda/T, H) of a grid and pick the smallest steady tip '
                    'error (loops 2 on) with Ms <= --ms-max and no voltage saturation.')
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS 2 params file (default: config/tracking.yaml)')
    parser.add_argument('--factors', type=float, nargs='+', default=list(DEFAULT_FACTORS),
                        metavar='F', help='lambda/T values to try (default: %(default)s)')
    parser.add_argument('--harmonics', type=int, nargs='+', default=[1, 2], metavar='H',
                        help='numbers of resonant pairs to try, each 1 to 5 (default: 1 2)')
    parser.add_argument('--loops', type=float, default=3.0,
                        help='loops simulated per tuning, >= 2 (default 3)')
    parser.add_argument('--ms-max', type=float, default=DEFAULT_MS_MAX,
                        help='robustness bound on the sensitivity peak (default %(default)s)')
    add_override_argument(parser)
    where = parser.add_argument_group('where the simulations run')
    where.add_argument('--jobs', type=int, default=None, metavar='N',
                       help='local worker processes, >= 1 (default: the number of cores, '
                            f'{os.cpu_count()} here; 1 = one after the other, in this process)')
    where.add_argument('--scheduler', default=None, metavar='ADDRESS',
                       help='run on the workers of this Dask distributed scheduler instead '
                            '(e.g. tcp://host:8786; each worker needs resonant_ctrl installed)')
    where.add_argument('--scheduler-timeout', type=float, default=DEFAULT_SCHEDULER_TIMEOUT,
                       metavar='S', help='seconds to wait for the scheduler and for a worker '
                                         '(default %(default)g)')
    where.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                       help='a progress bar on stderr (default: when stderr is a terminal)')
    parser.add_argument('--json', action='store_true', help='print JSON')
    parser.set_defaults(handler=run)
    return parser


class ProgressBar:
    """
    A one-line progress bar: ``tune [#####.....] 5/10 tunings, 3.1 s, ~3.1 s left``.

    Called as ``bar(done, total)`` (the ``progress`` of
    :func:`~resonant_ctrl.study.tuning.sweep`); it rewrites its line with a carriage return
    and ends it when ``done == total``.
    """

    def __init__(self, stream: TextIO, width: int = 30) -> None:
        """Draw on ``stream``, the bar ``width`` characters wide."""
        self.stream = stream
        self.width = width
        self.start = time.monotonic()

    def __call__(self, done: int, total: int) -> None:
        """Draw ``done`` of ``total``."""
        elapsed = time.monotonic() - self.start
        filled = self.width * done // total if total else self.width
        left = f', ~{elapsed / done * (total - done):.1f} s left' if 0 < done < total else ''
        self.stream.write(f'\rtune [{"#" * filled}{"." * (self.width - filled)}] {done}/{total} '
                          f'tunings, {elapsed:.1f} s{left}  ')
        if done >= total:
            self.stream.write('\n')
        self.stream.flush()


def _overrides(factor: float, harmonics: int, config: Path) -> str:
    from resonant_ctrl.config import load_run_config
    from resonant_ctrl.params import JOINTS
    plants = load_run_config(config).controller_plants
    parts = [f'-p controller:{j}.lambda:={factor * plant.T!r}'  # exact: the tuned run
             for j, plant in zip(JOINTS, plants)]
    return ' '.join(parts + [f'-p controller:harmonics:={harmonics}'])


def run(args: argparse.Namespace) -> int:
    """Sweep, print the table and the choice; exit 2 on invalid input, 1 if none is feasible."""
    from resonant_ctrl.config import parse_overrides
    from resonant_ctrl.study.tuning import best, sweep
    config = args.config or default_config()
    bad = [f for f in args.factors if not f > 0]
    problem = None
    if bad:
        problem = f'--factors must be > 0, got {bad[0]}'
    elif args.jobs is not None and args.jobs < 1:
        problem = (f'--jobs must be >= 1 (1 = one after the other, in this process), got '
                   f'{args.jobs}')
    elif args.jobs is not None and args.scheduler is not None:
        problem = ('--jobs and --scheduler exclude each other: the Dask workers set the '
                   'parallelism')
    elif not 0 < args.scheduler_timeout < float('inf'):
        problem = (f'--scheduler-timeout must be a number of seconds > 0, got '
                   f'{args.scheduler_timeout:g}')
    if problem:
        print(f'resonant-ctrl tune: error: {problem}', file=sys.stderr)
        return 2
    show = sys.stderr.isatty() if args.progress is None else args.progress
    start = time.monotonic()
    try:
        overrides = parse_overrides(args.param)
        candidates = sweep(config, args.factors, args.harmonics, args.loops, args.ms_max,
                           overrides, jobs=args.jobs, scheduler=args.scheduler,
                           progress=ProgressBar(sys.stderr) if show else None,
                           timeout=args.scheduler_timeout)
    except (ValueError, ImportError) as error:
        print(f'resonant-ctrl tune: error: {error}', file=sys.stderr)
        return 2
    seconds = time.monotonic() - start
    jobs = None if args.scheduler else min(args.jobs or os.cpu_count() or 1,
                                           max(len(candidates), 1))
    choice = best(candidates)
    if args.json:
        print(json.dumps({'ms_max': args.ms_max, 'candidates': [c.to_dict() for c in candidates],
                          'best': choice.to_dict() if choice else None,
                          'ran_on': {'jobs': jobs, 'scheduler': args.scheduler,
                                     'seconds': round(seconds, 3)}}))
        return 0 if choice else 1
    print(f'{"H":>2} {"λ/T":>5} {"loop 1 [mm]":>12} {"loops 2+ [mm]":>14} {"peak |u| [V]":>13} '
          f'{"loops 2+ |u|":>13} {"Ms":>6} {"Mp":>6}  feasible')
    for c in candidates:
        why = 'yes' if c.feasible else ('saturates' if c.saturated else f'Ms > {args.ms_max:g}')
        print(f'{c.harmonics:>2} {c.lambda_factor:>5g} {c.max_error_mm[0]:>12.4g} '
              f'{c.steady_error_mm:>14.4g} {c.peak_voltage_v:>13.2f} {c.steady_voltage_v:>13.2f} '
              f'{c.ms:>6.3f} {c.mp:>6.3f}  {why}')
    engine = (f'the Dask scheduler at {args.scheduler}' if args.scheduler else
              'this process' if jobs == 1 else f'{jobs} local processes')
    print(f'({len(candidates)} tunings on {engine} in {seconds:.1f} s)')
    if choice is None:
        print(f'no tuning has Ms <= {args.ms_max:g} without saturating')
        return 1
    print(f'\nbest: H = {choice.harmonics}, λ = {choice.lambda_factor:g} T: '
          f'{choice.steady_error_mm:.4g} mm from loop 2 (Ms {choice.ms:.3f}, peak '
          f'{choice.peak_voltage_v:.2f} V of {choice.voltage_limit_v:g} V)')
    tuned = _overrides(choice.lambda_factor, choice.harmonics, config)
    given = (f' --config {args.config}' if args.config is not None else '') + ''.join(
        f' -p {assignment}' for assignment in args.param)
    print(f'run it: resonant-ctrl run{given} {tuned}')
    return 0
