"""The ``resonant-ctrl`` umbrella command."""

import sys


def main(argv=None) -> int:
    """Dispatch to a subcommand."""
    print('usage: resonant-ctrl design ...', file=sys.stderr)
    return 2
