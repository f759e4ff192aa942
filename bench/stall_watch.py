"""
Look at a realtime stall from outside the graph (docs/performance.md, issue 18).

Two diagnostics used by hand beside ``bench/introspection.py --keep DIR`` (as root):

``holes SECONDS``
    A SCHED_FIFO 99 thread on a 1 ms grid prints every wake-up later than 5 ms: whether the
    kernel itself held the top priority off the CPU (the fair server of Linux 6.12+ does, for
    about 55 ms a second, on a CPU where FIFO threads starve normal ones).
``stacks DIR SECONDS``
    Follows ``DIR/*.log`` (introspection's run logs, written as they come); at each stale-input
    line it writes the native stacks of every thread of the controller, ik and motor_sim
    (``eu-stack -p``, Debian's elfutils) to ``DIR/stacks_N_<node>.txt``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

from resonant_ctrl.status import STALE_INPUT

#: A wake-up this late is reported [s].
LATE_S = 0.005
NODES = ('nodes.controller', 'nodes.ik', 'nodes.motor_sim')


def holes(seconds: float) -> int:
    """Sleep to a 1 ms grid at SCHED_FIFO 99; print the late wake-ups."""
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
    late: list[tuple[float, float]] = []
    start = deadline = time.monotonic()
    while deadline - start < seconds:
        deadline += 0.001
        time.sleep(max(0.0, deadline - time.monotonic()))
        lag = time.monotonic() - deadline
        if lag > LATE_S:  # one hole, one entry: the grid starts again from here
            late.append((round(deadline - start, 3), round(lag * 1e3, 1)))
            deadline = time.monotonic()
    print(f'{seconds:g} s on a 1 ms grid: {len(late)} wake-ups later than {LATE_S * 1e3:g} ms, '
          f'longest {max((ms for _, ms in late), default=0.0)} ms: {late[:20]}')
    return 0


def _pids(name: str) -> list[int]:
    found = []
    for entry in os.listdir('/proc'):
        try:
            command = Path(f'/proc/{entry}/cmdline').read_bytes() if entry.isdigit() else b''
        except OSError:
            continue
        if name.encode() in command and b'--ros-args' in command:
            found.append(int(entry))
    return found


def stacks(folder: Path, seconds: float) -> int:
    """Dump the graph's native stacks at each stale-input line of the logs in ``folder``."""
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(98))
    offsets: dict[Path, int] = {}
    dumps = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for log in folder.glob('*.log'):
            with open(log, encoding='utf-8', errors='replace') as stream:
                stream.seek(offsets.get(log, 0))
                text = stream.read()
                offsets[log] = stream.tell()
            if not STALE_INPUT.search(text):
                continue
            for name in NODES:
                for pid in _pids(name):
                    dump = subprocess.run(['eu-stack', '-p', str(pid)], capture_output=True,
                                          text=True, check=False)
                    (folder / f'stacks_{dumps}_{name}.txt').write_text(
                        f'{time.time()}\n{dump.stdout}{dump.stderr}', encoding='utf-8')
            dumps += 1
        time.sleep(0.01)
    print(f'{dumps} dumps in {folder}')
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one of the diagnostics."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    commands = parser.add_subparsers(dest='command', required=True)
    commands.add_parser('holes').add_argument('seconds', type=float)
    sub = commands.add_parser('stacks')
    sub.add_argument('folder', type=Path)
    sub.add_argument('seconds', type=float)
    args = parser.parse_args(argv)
    if args.command == 'holes':
        return holes(args.seconds)
    return stacks(args.folder, args.seconds)


if __name__ == '__main__':
    sys.exit(main())
