"""
The ``resonant-ctrl`` umbrella command.

Subcommands: ``design`` (controller design and robustness), ``simulate`` (the closed loop
without ROS), ``tune`` (λ and harmonics by simulation), ``study`` (the design study tables),
``params``, and, where installed, ``run`` (the node graph), ``analyze`` (bag analysis) and
``replay`` (bag replay).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from resonant_ctrl import __version__

#: Subcommand modules; each has ``add_parser(subparsers)`` and ``run(args) -> int``.
SUBCOMMANDS = ('design', 'simulate', 'tune', 'study', 'run', 'analyze', 'identify', 'frames',
               'replay', 'params')


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog='resonant-ctrl',
        description='Resonant controllers for a 3-joint arm tracing an ellipse.')
    parser.add_argument('--version', action='version', version=f'resonant_ctrl {__version__}')
    subparsers = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f'resonant_ctrl.cli.{name}')
        except ModuleNotFoundError as error:
            if error.name != f'resonant_ctrl.cli.{name}':
                raise
            continue
        module.add_parser(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Parse the command line and run the subcommand; return the exit code."""
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == '__main__':
    sys.exit(main())
