"""
Run every benchmark in turn, then write the summary into docs/performance.md (``make bench``).

    .venv/bin/python bench/run_all.py [--soak SECONDS] [--only NAME,...]

Before each benchmark it waits (up to ``--quiet-wait`` seconds) for the machine to be idle,
since other users' load shows in every figure. A benchmark that fails does not stop the
others; the exit code is 1 if any failed. Figures
that miss their target do not fail the run: they are reported (``met: false``). The 5-loop
lockstep bag is kept in a temporary folder for the analysis benchmark and removed at the end.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import time

import benchlib


def wait_quiet(limit: float, threshold: float = 0.3) -> float:
    """Wait up to ``limit`` seconds until the machine is idle; return the last busy figure."""
    deadline = time.monotonic() + limit
    while True:
        busy = benchlib.machine_busy(1.0)
        if busy < threshold or time.monotonic() >= deadline:
            return busy


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks; return 1 if any failed."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--soak', type=float, default=0.0,
                        help='also run a realtime soak of this many seconds')
    parser.add_argument('--only', default='', help='comma-separated benchmark names')
    parser.add_argument('--quiet-wait', type=float, default=30.0,
                        help='before each benchmark, wait up to this long for the machine to '
                             'be idle (other processes below 0.3 cores)')
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix='bench_all_'))
    bag = work / 'lockstep5'
    steps = [
        ('controller_step', ['controller_step.py']),
        ('mujoco_step', ['mujoco_step.py']),
        ('paths', ['paths.py']),
        ('executor', ['executor_idle.py']),
        ('realtime', ['realtime_loop.py']),
        ('lockstep', ['lockstep.py', '--keep-bag', str(bag)]),
        ('analysis', ['analysis.py', '--bag', str(bag)]),
        ('logger', ['logger_throughput.py']),
        ('namespaces', ['namespaces.py']),
        ('introspection', ['introspection.py']),
        ('tune_parallel', ['tune_parallel.py']),
    ]
    if args.soak > 0:
        steps.append(('soak', ['realtime_loop.py', '--soak', f'{args.soak:g}']))
    only = {n for n in args.only.split(',') if n}
    failed, times = [], []
    start = time.monotonic()
    try:
        for name, command in steps:
            if only and name not in only:
                continue
            busy = wait_quiet(args.quiet_wait)
            print(f'\n##### {name}: {" ".join(command)} (machine busy {busy:.2f} cores before)',
                  flush=True)
            begin = time.monotonic()
            env = dict(os.environ, BENCH_BUSY_BEFORE=f'{busy:.3f}')
            code = subprocess.call([benchlib.PYTHON, str(benchlib.BENCH / command[0])]
                                   + command[1:], cwd=benchlib.ROOT, env=env)
            times.append(f'{name} {time.monotonic() - begin:.0f} s')
            if code != 0:
                failed.append(f'{name} (exit {code})')
    finally:
        shutil.rmtree(work, ignore_errors=True)
    subprocess.call([benchlib.PYTHON, str(benchlib.BENCH / 'report.py')], cwd=benchlib.ROOT)
    print(f'\n[bench] {time.monotonic() - start:.0f} s: {", ".join(times)}')
    if failed:
        print(f'[bench] FAILED: {", ".join(failed)}')
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
