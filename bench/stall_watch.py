"""
Look at a realtime stall from outside the graph (docs/performance.md, issue 18).

Two diagnostics used by hand beside ``bench/introspection.py --keep DIR`` (as root):

``holes SECONDS``
    A SCHED_FIFO 99 thread pinned to each CPU on a 1 ms grid counts the wake-ups later than
    5 ms, and ``/proc/stat``'s steal beside them: whether the kernel (the fair server of Linux
    6.12+, about 55 ms a second on a CPU where FIFO threads starve normal ones) or the
    hypervisor held the top priority off the CPU.
``stacks DIR SECONDS``
    Follows ``DIR/*.log`` (introspection's run logs, written as they come); at each stale-input
    line it writes the native stacks of every thread of the controller, ik and motor_sim
    (``eu-stack -p``, Debian's elfutils) to ``DIR/stacks_N_<node>.txt``.
``udp DIR SECONDS``
    Every 0.2 s, the UDP datagrams each socket of the graph and the probes dropped
    (``/proc/net/udp``, its ``drops`` column, sockets found through ``/proc/<pid>/fd``) and the
    bytes waiting in each, written to ``DIR/udp.txt`` as they come. A graph process whose
    socket stays fuller than 100 kB for 0.6 s has a receive thread that does not read: its
    native stacks go to ``DIR/udp_stacks_N_<node>.txt`` (once per process).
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
GRAPH = (*NODES, 'nodes.mcap_logger', 'nodes.trajectory')
#: A socket holding more than this many bytes for :data:`FULL_SAMPLES` samples is not read.
FULL_BYTES = 100_000
FULL_SAMPLES = 3


def holes(seconds: float) -> int:
    """
    Sleep to a 1 ms grid at SCHED_FIFO 99 on each CPU; print the late wake-ups and the steal.

    One thread pinned to each CPU (an unpinned one migrates to whichever CPU is free and sees
    only a hole of both), and a sampler of ``/proc/stat``'s steal column every 10 ms (the time
    the hypervisor ran something else on the VM's CPU). A hole of a FIFO-99 thread is the
    kernel's (the fair server: up to 50 ms a second on a CPU where FIFO starves normal
    threads) or the hypervisor's: the steal beside each hole of 15 ms or more tells them apart.
    """
    import threading
    cpus = sorted(os.sched_getaffinity(0))
    late: list[tuple[int, float, float]] = []  # (cpu, time, lag)
    steal: list[tuple[float, list[int]]] = []

    def watch(cpu: int) -> None:
        os.sched_setaffinity(0, {cpu})
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
        deadline = time.monotonic()
        end = deadline + seconds
        while deadline < end:
            deadline += 0.001
            time.sleep(max(0.0, deadline - time.monotonic()))
            lag = time.monotonic() - deadline
            if lag > LATE_S:  # one hole, one entry: the grid starts again from here
                late.append((cpu, deadline, lag))
                deadline = time.monotonic()

    def sample() -> None:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(98))
        names = tuple(f'cpu{c} ' for c in cpus)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            with open('/proc/stat') as stream:
                ticks = [int(line.split()[8]) for line in stream if line.startswith(names)]
            steal.append((time.monotonic(), ticks))
            time.sleep(0.01)

    threads = [threading.Thread(target=watch, args=(c,)) for c in cpus]
    threads.append(threading.Thread(target=sample))
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    tick = 1.0 / os.sysconf('SC_CLK_TCK')
    total = [(steal[-1][1][i] - steal[0][1][i]) * tick for i in range(len(cpus))]
    print(f'{seconds:g} s on a 1 ms grid, one FIFO-99 thread per CPU; steal '
          + ', '.join(f'cpu{c} {t:.2f} s ({100 * t / seconds:.1f} %)'
                      for c, t in zip(cpus, total)))
    for index, cpu in enumerate(cpus):
        mine = [(t, lag) for c, t, lag in late if c == cpu]
        long = [(t, lag) for t, lag in mine if lag >= 0.015]
        stolen = 0
        for t, lag in long:
            within = [ticks[index] for when, ticks in steal
                      if t - 0.02 <= when <= t + lag + 0.03]  # ticks are 10 ms, counted late
            stolen += bool(within) and within[-1] > within[0]
        print(f'cpu{cpu}: {len(mine)} wake-ups later than {LATE_S * 1e3:g} ms, longest '
              f'{max((lag for _, lag in mine), default=0.0) * 1e3:.1f} ms; {len(long)} of 15 ms '
              f'or more, {stolen} of them with steal on this CPU')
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


def _udp_sockets() -> dict[str, tuple[str, int, int]]:
    """Return inode: (local address, datagrams dropped, bytes queued) of every UDP socket."""
    found = {}
    for line in Path('/proc/net/udp').read_text().splitlines()[1:]:
        fields = line.split()
        found[fields[9]] = (fields[1], int(fields[-1]), int(fields[4].split(':')[1], 16))
    return found


def _socket_owners() -> dict[str, tuple[int, str]]:
    """Return inode: (pid, short name) of the sockets of the graph's and the probes' processes."""
    owners = {}
    for entry in filter(str.isdigit, os.listdir('/proc')):
        try:
            command = Path(f'/proc/{entry}/cmdline').read_bytes().replace(b'\0', b' ').decode()
            if '--ros-args' not in command and 'probes.py' not in command:
                continue
            name = next((n.split('.')[1] for n in GRAPH if n in command),
                        command.split('probes.py')[-1].split()[0] if 'probes.py' in command
                        else 'other')
            for fd in os.listdir(f'/proc/{entry}/fd'):
                target = os.readlink(f'/proc/{entry}/fd/{fd}')
                if target.startswith('socket:['):
                    owners[target[8:-1]] = (int(entry), name)
        except OSError:
            continue
    return owners


def udp(folder: Path, seconds: float) -> int:
    """Log the drops and full queues of the graph's UDP sockets; dump a stuck one's stacks."""
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(97))
    folder.mkdir(parents=True, exist_ok=True)
    counted = {inode: drops for inode, (_, drops, _) in _udp_sockets().items()}
    full: dict[str, int] = {}
    dumped: set[int] = set()
    end = time.monotonic() + seconds
    with open(folder / 'udp.txt', 'a', encoding='utf-8', buffering=1) as log:
        while time.monotonic() < end:
            owners = _socket_owners()
            for inode, (local, drops, queued) in _udp_sockets().items():
                if inode not in owners:
                    continue
                pid, name = owners[inode]
                if drops > counted.get(inode, 0):
                    log.write(f'{time.strftime("%H:%M:%S")} {name} {pid} {local} dropped '
                              f'{drops - counted.get(inode, 0)}, {queued} bytes queued\n')
                counted[inode] = drops
                full[inode] = full.get(inode, 0) + 1 if queued > FULL_BYTES else 0
                if full[inode] >= FULL_SAMPLES and pid not in dumped and name != 'other' \
                        and not name.startswith(('hz', 'params', 'churn', 'echo')):
                    dumped.add(pid)
                    dump = subprocess.run(['eu-stack', '-p', str(pid)], capture_output=True,
                                          text=True, check=False)
                    path = folder / f'udp_stacks_{len(dumped)}_{name}.txt'
                    path.write_text(f'{time.time()} {local} {queued} bytes queued\n'
                                    f'{dump.stdout}{dump.stderr}', encoding='utf-8')
                    log.write(f'{time.strftime("%H:%M:%S")} {name} {pid} {local} not read '
                              f'({queued} bytes queued): {path.name}\n')
            time.sleep(0.2)
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one of the diagnostics."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    commands = parser.add_subparsers(dest='command', required=True)
    commands.add_parser('holes').add_argument('seconds', type=float)
    sub = commands.add_parser('stacks')
    sub.add_argument('folder', type=Path)
    sub.add_argument('seconds', type=float)
    sub = commands.add_parser('udp')
    sub.add_argument('folder', type=Path)
    sub.add_argument('seconds', type=float)
    args = parser.parse_args(argv)
    if args.command == 'holes':
        return holes(args.seconds)
    if args.command == 'udp':
        return udp(args.folder, args.seconds)
    return stacks(args.folder, args.seconds)


if __name__ == '__main__':
    sys.exit(main())
