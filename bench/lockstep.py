"""
Lockstep speed: the real-time factor of a 5-loop lockstep run with recording, against the floor.

    .venv/bin/python bench/lockstep.py [--loops 5] [--keep-bag DIR] [--no-bag]

First the floor: ``bench/pingpong.py`` in lockstep mode, the same number of round trips as the
run has steps (each state answered before the next is published; the graph's message type,
QoS and executor loop), RTF = steps x 1 ms / wall time. Then the whole graph as
``resonant-ctrl run --mode lockstep --loops 5 --bag DIR`` runs it (``plan_graph`` and the
``Supervisor``, no analysis), then composed (``--compose``: the four nodes in one process); RTF
is the simulator's own figure (``finished: ... rtf=``), and CPU per process is read from /proc
over the run. Without ``mcap_logger`` (or with
``--no-bag``) the graph runs without recording, and the figure says so. ``--keep-bag DIR``
keeps the bag (for ``bench/analysis.py``); DIR must not exist.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import shutil
import sys
import tempfile
from typing import Any

import benchlib
from benchlib import figure
from realtime_loop import NODES, trajectory_period


def main(argv: list[str] | None = None) -> int:
    """Run the floor and the graph; write results/lockstep.json."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--loops', type=int, default=5)
    parser.add_argument('--keep-bag', type=Path, default=None,
                        help='keep the recorded bag here (must not exist)')
    parser.add_argument('--no-bag', action='store_true', help='run without mcap_logger')
    args = parser.parse_args(argv)
    record = benchlib.logger_available() and not args.no_bag
    if args.keep_bag is not None and args.keep_bag.exists():
        parser.error(f'{args.keep_bag} exists')
    period = trajectory_period()
    steps = int(round(args.loops * period / 1e-3))
    print(f'[lockstep] floor: ping-pong, {steps} lockstep round trips', flush=True)
    floor = benchlib.run_pingpong('lockstep', steps, benchlib.domain('lockstep_floor'))
    floor_rtf = steps * 1e-3 / floor['wall_s']
    what = 'with recording' if record else 'WITHOUT recording (mcap_logger not available)'
    graph = _graph(args, record, steps, compose=False)
    composed = _graph(args, record, steps, compose=True)
    rtf, shares, bag_bytes = graph['rtf'], graph['cpu_cores'], graph['bag_bytes']
    wall = steps * 1e-3 / rtf
    note = f'{steps} steps; floor: {steps} bare lockstep round trips (ping-pong)'
    figures = [
        figure(f'lockstep real-time factor, {args.loops} loops {what}', rtf, 'x',
               floor_rtf, target=2.0, comparison='>=', note=note + '; separate processes'),
        figure(f'lockstep real-time factor composed, {args.loops} loops {what}',
               composed['rtf'], 'x', floor_rtf, target=3.0, comparison='>=',
               note=note + '; trajectory, ik, controller and motor_sim in one process '
                           '(run --compose)'),
        figure('wall time per lockstep step', wall / steps * 1e6, 'us',
               floor['wall_s'] / steps * 1e6, note='1 ms of simulated time per step'),
    ]
    floors = {'motor_sim': 'ping', 'controller': 'pong'}
    for node in NODES:
        if node in shares:
            figures.append(figure(f'CPU {node}', shares[node], 'cores',
                                  floor['cpu_cores'].get(floors.get(node, ''))))
    figures.append(figure('CPU whole graph', sum(shares.values()), 'cores',
                          sum(floor['cpu_cores'].values()),
                          note='from graph ready to the last step; floor: ping + pong'))
    figures.append(figure('CPU-seconds per simulated second', sum(shares.values()) / rtf,
                          's/s', sum(floor['cpu_cores'].values()) / floor_rtf,
                          note='whole graph cores / RTF: the work per step, less noisy than RTF'))
    figures.append(figure('CPU-seconds per simulated second composed',
                          sum(composed['cpu_cores'].values()) / composed['rtf'], 's/s',
                          sum(floor['cpu_cores'].values()) / floor_rtf,
                          note='the composed process and the recorder'))
    figures.append(figure('CPU used by other processes meanwhile (noise)', graph['other'],
                          'cores', floor.get('other_cores'),
                          note='every process on the machine (/proc/*/stat) minus the graph; '
                               'floor: the same during the ping-pong'))
    figures.append(figure('CPU stolen by the hypervisor meanwhile (noise)', graph['stolen'],
                          'cores', floor.get('stolen_cores'),
                          note='steal time of /proc/stat: other guests on the host'))
    if bag_bytes is not None:
        figures.append(figure('bag size', bag_bytes / 2 ** 20, 'MiB',
                              note=f'{args.loops} loops, default compression (zstd)'))
    benchlib.print_figures('lockstep speed', figures)
    benchlib.write_results('lockstep', figures, {
        'loops': args.loops, 'steps': steps, 'recorded': record,
        'floor': {'wall_s': floor['wall_s'], 'cpu_cores': floor['cpu_cores']},
        'graph': {'rtf': rtf, 'wall_s': graph['wall_s'], 'cpu_cores': shares,
                  'bag_bytes': bag_bytes, 'kept_bag': str(args.keep_bag or '') or None},
        'composed': {'rtf': composed['rtf'], 'wall_s': composed['wall_s'],
                     'cpu_cores': composed['cpu_cores']},
        'loadavg_end': list(os.getloadavg()),
    })
    return 0


def _graph(args: argparse.Namespace, record: bool, steps: int,
           compose: bool) -> dict[str, Any]:
    """Run the graph in one layout; return its RTF, CPU per process, bag size and noise."""
    layout = 'composed' if compose else 'separate processes'
    print(f'[lockstep] graph ({layout}): {args.loops} loops'
          + (', recording' if record else ', WITHOUT recording (no mcap_logger)'), flush=True)
    work = Path(tempfile.mkdtemp(prefix='bench_lockstep_'))
    name = 'lockstep_composed' if compose else 'lockstep'
    try:
        bag = work / 'bag' if record else None
        # The same domain as the separate run: the two run one after the other.
        graph = benchlib.run_graph('lockstep', args.loops, benchlib.domain('lockstep'), bag=bag,
                                   log_path=benchlib.LOGS / f'{name}.log', sample_interval=0.5,
                                   compose=compose)
        if graph['code'] != 0 or graph['rtf'] is None:
            raise RuntimeError(f'the lockstep graph ({layout}) failed (code {graph["code"]}); '
                               f'see {benchlib.LOGS / f"{name}.log"}')
        bag_bytes = sum(f.stat().st_size for f in bag.iterdir()) if bag is not None else None
        if bag is not None and args.keep_bag is not None and not compose:
            args.keep_bag.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(str(bag), str(args.keep_bag))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    ready = graph['log'].find(r'graph ready: publishing step 0')
    done = graph['log'].find(r'finished: ')
    window = (ready[0], done[0]) if ready and done else (0.0, math.inf)
    sampler = graph['sampler']
    return {'rtf': graph['rtf'], 'wall_s': graph['wall_s'], 'bag_bytes': bag_bytes,
            'cpu_cores': sampler.cpu_share(*window), 'other': sampler.other_cpu(*window),
            'stolen': sampler.stolen_cpu(*window)}


if __name__ == '__main__':
    sys.exit(main())
