"""
Profile every node process of a running graph with py-spy (not part of ``make bench``).

    .venv/bin/pip install py-spy
    .venv/bin/python bench/profile_graph.py [--mode lockstep|realtime] [--loops 3]
        [--seconds 8] [--native] [--no-bag]

Starts the graph as ``resonant-ctrl run`` does, waits until the simulator has started
stepping, then samples each node process with ``py-spy record --format raw`` for ``--seconds``
(all at once). Writes ``bench/results/profiles/<mode>_<node>.txt`` (collapsed stacks; under
``$BENCH_RESULTS`` if set) and prints, per node, the share of samples inside the top functions
(inclusive) and the top leaf functions: where each process spends its CPU. Exits with 1 if a
node has no profile (py-spy failed, e.g. without permission to attach).
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import threading
import time

import benchlib

PROFILES = benchlib.RESULTS / 'profiles'


def summarise(path: Path, top: int = 18) -> str:
    """Return the inclusive and leaf shares of the functions in a collapsed-stack file."""
    inclusive: collections.Counter = collections.Counter()
    leaf: collections.Counter = collections.Counter()
    total = 0
    for line in path.read_text().splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack or not count.isdigit():
            continue
        n = int(count)
        total += n
        frames = [f.split(' (')[0] + (' (' + f.split(' (')[-1].split(':')[0].rsplit('/', 1)[-1]
                                      if ' (' in f else '') for f in stack.split(';')]
        for name in set(frames):
            inclusive[name] += n
        leaf[frames[-1]] += n
    if not total:
        return '  (no samples)'
    lines = [f'  {total} samples; inclusive:']
    lines += [f'    {v / total:6.1%} {k[:110]}' for k, v in inclusive.most_common(top)]
    lines.append('  leaf:')
    lines += [f'    {v / total:6.1%} {k[:110]}' for k, v in leaf.most_common(10)]
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the graph and profile its nodes."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--mode', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--loops', type=int, default=3)
    parser.add_argument('--seconds', type=float, default=8.0)
    parser.add_argument('--rate', type=int, default=250, help='py-spy samples per second')
    parser.add_argument('--native', action='store_true', help='include C/C++ frames')
    parser.add_argument('--no-bag', action='store_true')
    args = parser.parse_args(argv)
    spy = shutil.which('py-spy', path=str(Path(sys.executable).parent)) or shutil.which('py-spy')
    if spy is None:
        parser.error('py-spy is not installed: .venv/bin/pip install py-spy')
    from resonant_ctrl.config import default_config
    from resonant_ctrl.graph import plan_graph, Supervisor
    PROFILES.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix='bench_profile_'))
    record = benchlib.logger_available() and not args.no_bag
    plan = plan_graph(default_config(), work, args.mode, args.loops,
                      work / 'bag' if record else None, benchlib.domain('executor'))
    log = benchlib.LineLog(benchlib.LOGS / f'profile_{args.mode}.log')
    supervisor = Supervisor(plan, out=log)
    runner = threading.Thread(target=supervisor.run)
    runner.start()
    outputs: dict[str, Path] = {}
    failed: dict[str, str] = {}
    try:
        deadline = time.monotonic() + 60
        marker = 'graph ready' if args.mode == 'lockstep' else 'progress step='
        while not log.find(marker) and time.monotonic() < deadline and runner.is_alive():
            time.sleep(0.1)
        time.sleep(1.0)
        spies = []
        for name, process in supervisor.processes.items():
            out = PROFILES / f'{args.mode}_{name}.txt'
            seconds = str(max(1, round(args.seconds)))  # py-spy takes whole seconds
            command = [spy, 'record', '--pid', str(process.pid), '--duration', seconds,
                       '--rate', str(args.rate), '--format', 'raw',
                       '--output', str(out), '--nonblocking'] + (['--native'] if args.native
                                                                 else [])
            spies.append((name, subprocess.Popen(command, stdout=subprocess.DEVNULL,
                                                 stderr=subprocess.PIPE, text=True)))
            outputs[name] = out
        for name, spy_process in spies:
            _, errors = spy_process.communicate()
            if spy_process.returncode != 0:
                failed[name] = f'py-spy exit {spy_process.returncode}: {errors.strip()[-300:]}'
    finally:
        runner.join()
        log.close()
        shutil.rmtree(work, ignore_errors=True)
    for name, out in outputs.items():
        print(f'== {name} ({out})')
        print(summarise(out) if out.is_file() else f'  (no profile; {failed.get(name, "")})')
    missing = [name for name, out in outputs.items() if not out.is_file()]
    if missing or not outputs:
        print(f'[profile] no profile of {", ".join(missing) or "any node"}', flush=True)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
