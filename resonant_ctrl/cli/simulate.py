"""
``resonant-ctrl simulate``: the closed loop of a configuration in one process, without ROS.

The same computation as the lockstep graph (tested to agree to 1e-12), in well under a second
for five loops: a tool for trying λ, ω0, the number of resonant pairs, the method or the plant
before running the graph.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

from resonant_ctrl.cli.run import add_override_argument
from resonant_ctrl.config import default_config
from resonant_ctrl.paper import TABLE1_MM


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``simulate`` subcommand."""
    parser = subparsers.add_parser(
        'simulate', help='simulate the closed loop without ROS and print the per-loop errors',
        description='Run trajectory, IK, the three controllers and the motors in one process '
                    "(the lockstep graph's computation) and print the per-loop tip errors.")
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS 2 params file (default: config/tracking.yaml)')
    parser.add_argument('--loops', type=float, default=5, help='loops to simulate (default 5)')
    parser.add_argument('--lambda-factor', type=float, default=None,
                        help='override every joint: lambda = factor * T')
    parser.add_argument('--omega0', type=float, default=None,
                        help='override the resonant frequency [rad/s]')
    parser.add_argument('--harmonics', type=int, default=None, metavar='H',
                        help='override the controller parameter harmonics: resonant pairs at '
                             "k*omega0, k = 1..H, H from 1 to 5 (1 = the paper's controller, 2 "
                             'also rejects the second harmonic)')
    add_override_argument(parser)
    parser.add_argument('--baseline', choices=('pd', 'pid'), default=None,
                        help='simulate the lambda-tuned PD or PID baseline of the same motors '
                             'and lambda instead of the resonant controllers, for comparison')
    parser.add_argument('--delay', type=float, default=0.0, metavar='S',
                        help='input delay [s], 0 <= S < ts: each command applied S after its '
                             'sample, as in a realtime loop that answers in S (default 0, the '
                             "paper's sampled loop)")
    parser.add_argument('--json', action='store_true', help='print JSON')
    parser.set_defaults(handler=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Simulate and print the table; exit 2 on invalid input."""
    from resonant_ctrl.config import parse_overrides
    from resonant_ctrl.study import simulate_config
    if not args.loops > 0:
        print(f'resonant-ctrl simulate: error: --loops must be > 0, got {args.loops}',
              file=sys.stderr)
        return 2
    try:
        result, period = simulate_config(args.config or default_config(), args.loops,
                                         args.lambda_factor, args.omega0, args.harmonics,
                                         parse_overrides(args.param), args.baseline,
                                         args.delay)
    except ValueError as error:
        print(f'resonant-ctrl simulate: error: {error}', file=sys.stderr)
        return 2
    errors_mm = [e * 1e3 for e in result.max_error_per_loop(period)]
    peak = [float(v) for v in abs(result.voltages).max(axis=0)]
    if args.json:
        print(json.dumps({'period': period, 'max_error_mm': errors_mm, 'peak_voltage': peak}))
        return 0
    print(f'period {period:.6f} s; peak |u| per joint {", ".join(f"{v:.2f}" for v in peak)} V')
    print(f'{"loop":>4}  {"max tip error [mm]":>18}  {"paper [mm]":>10}')
    for index, loop_error in enumerate(errors_mm):
        print(f'{index + 1:>4}  {loop_error:>18.6g}  {TABLE1_MM[min(index, 1)]:>10.6g}')
    return 0
