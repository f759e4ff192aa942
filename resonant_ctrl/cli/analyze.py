"""
``resonant-ctrl analyze BAG``: Table 1 per loop, timing, report and plots of a recorded run.

Exit status: 0 on success (also for a bag that was not closed, with a warning), 2 for a path
that is not a bag, a bag without the tip topics, or no trajectory period; 1 for other failures,
and for a realtime run whose simulated arm did not keep the wall clock (simulated / wall time
more than 0.001 from 1, or the joint states drifting more than 50 ms from the recorder's clock:
:meth:`resonant_ctrl.analysis.timing.TimeBase.problem`), after the report is written.
Runnable on its own: ``python -m resonant_ctrl.cli.analyze BAG``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time
from typing import Callable, TextIO
import warnings

from resonant_ctrl.analysis.report import Analysis, analyze, format_summary, write_report
from resonant_ctrl.bag.reader import BagReadError

#: Without a terminal, progress is printed only for bags at least this large (messages).
LONG_BAG_MESSAGES = 500_000


def _positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number of seconds: {text!r}') from None
    if not value > 0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'the period must be > 0 s, got {text}')
    return value


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """
    Add the ``analyze`` subcommand to an argparse subparsers object.

    Parameters
    ----------
    subparsers
        The result of ``ArgumentParser.add_subparsers()``.

    Returns
    -------
    argparse.ArgumentParser
        The subcommand's parser (its default ``func`` is :func:`run`).

    """
    parser = subparsers.add_parser(
        'analyze', help='per-loop tracking table, timing, report and plots of a recorded bag',
        description='Read a recorded run (rosbag2 MCAP directory or .mcap file), print the '
                    "per-loop tip error beside the paper's Table 1 and the timing summary, "
                    'and write report.md, report.json and PNG plots.')
    _configure(parser)
    return parser


def _configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', type=Path, help='bag directory or .mcap file')
    parser.add_argument('--out', type=Path, default=None, metavar='DIR',
                        help='report folder (default: <bag>_analysis beside the bag)')
    parser.add_argument('--period', type=_positive_seconds, default=None, metavar='S',
                        help='trajectory period in s (default: 2π/ω0 from /trajectory/omega0)')
    parser.add_argument('--compare', type=Path, default=None, metavar='BAG2',
                        help='a second bag for a side-by-side table')
    parser.add_argument('--no-plots', action='store_true', help='do not draw the PNGs')
    parser.add_argument('--json', action='store_true',
                        help='print report.json to stdout instead of the text summary')
    parser.set_defaults(handler=run)


def default_out_dir(bag: Path) -> Path:
    """
    Return the default report folder of a bag: ``<bag>_analysis`` beside it.

    Parameters
    ----------
    bag
        Bag directory or ``.mcap`` file.

    Returns
    -------
    Path
        The folder.

    """
    bag = bag.resolve()
    name = bag.stem if bag.is_file() else bag.name
    return bag.parent / f'{name}_analysis'


def _progress_printer(stream: TextIO, label: str) -> Callable[[int, int], None]:
    """Return a progress callback: a bar on a terminal, a few lines for long bags otherwise."""
    tty = stream.isatty()
    state = {'last': 0.0, 'quarter': 0}

    def progress(done: int, total: int) -> None:
        if tty:
            now = time.monotonic()
            if done < total and now - state['last'] < 0.1:
                return
            state['last'] = now
            frac = done / total if total else 1.0
            bar = '#' * int(30 * frac)
            stream.write(f'\r{label}: [{bar:<30}] {done}/{total} messages')
            if done >= total:
                stream.write('\n')
            stream.flush()
        elif total >= LONG_BAG_MESSAGES:
            quarter = int(4 * done / total)
            if quarter > state['quarter']:
                state['quarter'] = quarter
                stream.write(f'{label}: {done}/{total} messages\n')
                stream.flush()

    return progress


def _load(path: Path, period: float | None, label: str) -> Analysis:
    with warnings.catch_warnings():
        # The reader's warnings are in Analysis.run.warnings; they are printed once, below.
        warnings.simplefilter('ignore')
        return analyze(path, period_s=period, progress=_progress_printer(sys.stderr, label))


def run(args: argparse.Namespace) -> int:
    """
    Run ``analyze`` with parsed arguments.

    Parameters
    ----------
    args
        ``bag``, ``out``, ``period``, ``compare``, ``no_plots``, ``json``.

    Returns
    -------
    int
        Exit status: 0 ok (warnings on stderr), 2 not a bag / missing topics / no period,
        1 other errors or a realtime run off the wall clock.

    """
    try:
        analysis = _load(args.bag, args.period, str(args.bag))
        compare = _load(args.compare, args.period, str(args.compare)) if args.compare else None
    except BagReadError as err:
        print(f'resonant-ctrl analyze: error: {err}', file=sys.stderr)
        return 2
    except ValueError as err:
        print(f'resonant-ctrl analyze: error: {err}', file=sys.stderr)
        return 2
    for other in (analysis, compare):
        if other is None:
            continue
        for text in other.run.warnings:
            print(f'resonant-ctrl analyze: warning: {text}', file=sys.stderr)
    out = args.out if args.out is not None else default_out_dir(args.bag)
    try:
        files = write_report(analysis, out, compare=compare, plots=not args.no_plots)
    except OSError as err:
        print(f'resonant-ctrl analyze: error: cannot write the report to {out}: {err}',
              file=sys.stderr)
        return 1
    if args.json:
        print(files.json.read_text(encoding='utf-8'), end='')
        return 0
    print(format_summary(analysis))
    if analysis.truncated:
        print('warning: the bag was not closed; figures cover its complete chunks only')
    print(f'\nreport: {files.markdown}\njson:   {files.json}')
    if files.plots:
        print(f'plots:  {files.folder} ({", ".join(p.name for p in files.plots)})')
    if compare is not None:
        print(f'compared with {compare.path}: see the comparison table in {files.markdown}')
    base = analysis.timing.time_base
    problem = base.problem() if base is not None else ''
    if problem:
        print(f'resonant-ctrl analyze: error: the run did not keep the wall clock: {problem}; '
              'its figures do not describe a realtime loop', file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """
    Run ``analyze`` as a program of its own.

    Parameters
    ----------
    argv
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        Exit status.

    """
    parser = argparse.ArgumentParser(
        prog='resonant-ctrl analyze',
        description='Per-loop tracking table, timing, report and plots of a recorded bag.')
    _configure(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
