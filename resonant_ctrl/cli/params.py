"""``resonant-ctrl params``: every node parameter, as the Markdown of docs/parameters.md."""

from __future__ import annotations

import argparse

from resonant_ctrl.params import parameters_markdown


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``params`` subcommand."""
    parser = subparsers.add_parser('params', help='print every node parameter (Markdown)')
    parser.add_argument('--markdown', action='store_true',
                        help='print the tables of docs/parameters.md (the default)')
    parser.set_defaults(handler=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Print the parameter tables."""
    print(parameters_markdown())
    return 0
