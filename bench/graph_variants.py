"""
What the graph would gain from structural changes, measured by emulating them (not in make bench).

    .venv/bin/python bench/graph_variants.py [--loops 3] [--seconds 20] [--only NAME,...]

Each variant runs the real graph with one change made from outside the package, against the
default in the same run:

``no-recording``
    without ``mcap_logger``;
``no-tip-actual``
    ``ik`` does not subscribe to ``/joint_states`` (remapped to an unused topic), so no forward
    kinematics and no ``/tip/actual`` at 1 kHz: what computing the actual tip offline (in the
    analysis, from the recorded joint states) would save; the simulator's states then have two
    readers instead of three;
``clock-every-50``
    lockstep only: ``/clock`` every 50 steps instead of 10 (lookahead 100).

Lockstep: the simulator's real-time factor and CPU over ``--loops`` loops, with recording.
Realtime: ``--seconds`` of the probed graph (cycles on time, latency p50/p99, CPU).
Writes ``bench/results/graph_variants.json``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import shutil
import sys
import tempfile
from typing import Any

import benchlib
from benchlib import figure
from realtime_loop import trajectory_period

VARIANTS: dict[str, dict[str, Any]] = {
    'no-recording': {'record': False},
    'no-tip-actual': {'extra_args': {'ik': ['-r', 'joint_states:=/bench/unused_states']},
                      # one reader fewer for the simulator to wait for (controller, logger)
                      'overrides': {'motor_sim': {'wait_for_subscribers': 2}}},
    'clock-every-50': {'overrides': {'motor_sim': {'clock_every': 50},
                                     'trajectory': {'lookahead_steps': 100}},
                       'lockstep_only': True},
}


def lockstep(loops: int, record: bool = True, **options: Any) -> dict[str, Any]:
    """Run a lockstep graph; return RTF and CPU."""
    work = Path(tempfile.mkdtemp(prefix='bench_variant_'))
    try:
        graph = benchlib.run_graph('lockstep', loops, benchlib.domain('lockstep'),
                                   bag=work / 'bag' if record else None,
                                   log_path=benchlib.LOGS / 'graph_variant.log',
                                   sample_interval=0.5, **options)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if graph['code'] != 0 or graph['rtf'] is None:
        raise RuntimeError(f'the lockstep graph failed (code {graph["code"]}); see '
                           f'{benchlib.LOGS / "graph_variant.log"}')
    ready, done = graph['log'].find('graph ready'), graph['log'].find('finished: ')
    window = (ready[0], done[0]) if ready and done else (0.0, math.inf)
    shares = graph['sampler'].cpu_share(*window)
    return {'rtf': graph['rtf'], 'cpu_cores': sum(shares.values()), 'per_node': shares,
            'other_cores': graph['sampler'].other_cpu(*window), 'code': graph['code']}


def realtime(seconds: float, record: bool = True, **options: Any) -> dict[str, Any]:
    """Run the probed realtime graph; return its loop statistics and CPU."""
    loops = max(1, math.ceil(seconds / trajectory_period()))
    work = Path(tempfile.mkdtemp(prefix='bench_variant_'))
    try:
        probe = work / 'probe.npz'
        graph = benchlib.run_graph('realtime', loops, benchlib.domain('realtime'),
                                   bag=work / 'bag' if record else None, probe_out=probe,
                                   log_path=benchlib.LOGS / 'graph_variant.log', **options)
        if graph['code'] != 0 or not probe.is_file():
            raise RuntimeError(f'the realtime graph failed (code {graph["code"]}); see '
                               f'{benchlib.LOGS / "graph_variant.log"}')
        records = benchlib.load_probe(probe)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    stats = benchlib.realtime_records_stats(records, 3.0)
    if not stats.get('cycles'):
        raise RuntimeError('no answered cycle in the steady state of the realtime graph; see '
                           f'{benchlib.LOGS / "graph_variant.log"}')
    begin, end = stats['window_s']
    shares = graph['sampler'].cpu_share(begin, end - 0.5)
    return {'on_time': 100 * stats['on_time_share'], 'p50': stats['latency_us']['p50'],
            'p99': stats['latency_us']['p99'], 'cpu_cores': sum(shares.values()),
            'per_node': shares, 'other_cores': graph['sampler'].other_cpu(begin, end - 0.5)}


def main(argv: list[str] | None = None) -> int:
    """Run every variant against the default; write results/graph_variants.json."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--loops', type=int, default=3)
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--only', default='')
    parser.add_argument('--modes', default='lockstep,realtime')
    args = parser.parse_args(argv)
    only = {n for n in args.only.split(',') if n}
    modes = [m for m in args.modes.split(',') if m]
    figures, details = [], {}
    for name, variant in VARIANTS.items():
        if only and name not in only:
            continue
        options = {k: v for k, v in variant.items() if k in ('overrides', 'extra_args')}
        record = variant.get('record', True)
        if 'lockstep' in modes:
            print(f'[variants] lockstep: default vs {name}', flush=True)
            base = lockstep(args.loops)
            new = lockstep(args.loops, record=record, **options)
            details[f'lockstep_{name}'] = {'default': base, 'variant': new}

            def per_sim_s(run: dict[str, Any]) -> float | None:
                return run['cpu_cores'] / run['rtf'] if run['rtf'] else None

            figures += [
                figure(f'lockstep {name}: real-time factor', new['rtf'], 'x', base['rtf'],
                       note=f'{args.loops} loops; floor: the default graph just before'),
                figure(f'lockstep {name}: CPU whole graph', new['cpu_cores'], 'cores',
                       base['cpu_cores']),
                figure(f'lockstep {name}: CPU-seconds per simulated second', per_sim_s(new),
                       's/s', per_sim_s(base), note='cores / RTF: the work per step'),
            ]
        if 'realtime' in modes and not variant.get('lockstep_only'):
            print(f'[variants] realtime: default vs {name}', flush=True)
            base = realtime(args.seconds)
            new = realtime(args.seconds, record=record, **options)
            details[f'realtime_{name}'] = {'default': base, 'variant': new}
            figures += [
                figure(f'realtime {name}: cycles on time', new['on_time'], '%',
                       base['on_time'], note=f'{args.seconds:g} s; floor: the default graph'),
                figure(f'realtime {name}: latency p50', new['p50'], 'us', base['p50']),
                figure(f'realtime {name}: latency p99', new['p99'], 'us', base['p99']),
                figure(f'realtime {name}: CPU whole graph', new['cpu_cores'], 'cores',
                       base['cpu_cores']),
            ]
    benchlib.print_figures('graph variants', figures)
    benchlib.write_results('graph_variants', figures, details)
    return 0


if __name__ == '__main__':
    sys.exit(main())
