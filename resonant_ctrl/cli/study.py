"""``resonant-ctrl study NAME``: a design study table of docs/design.md (no ROS)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from resonant_ctrl.study.tables import TABLES


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register the ``study`` subcommand."""
    parser = subparsers.add_parser(
        'study', help='print a design study table (discretisation, anti-windup, sensor '
                      'realism, PD/PID baselines)',
        description='Print one of the design study tables of docs/design.md, computed '
                    'without ROS.')
    parser.add_argument('name', choices=sorted(TABLES), help='the table')
    parser.add_argument('--smoke', action='store_true',
                        help='a small part of the larger tables (realism, baselines): a '
                             'quick check')
    parser.add_argument('--json', type=Path, default=None, metavar='FILE',
                        help='also write the rows as JSON {"rows": [...]} to FILE')
    parser.set_defaults(handler=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Print the table; write its rows with ``--json``."""
    table = TABLES[args.name](args.smoke)
    print(table.text())
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({'rows': list(table.rows)}, indent=1,
                                        ensure_ascii=False) + '\n', encoding='utf-8')
    return 0
