"""
Each lever of the realtime loop on its own: the graph with one of them off, against all on.

    .venv/bin/python bench/realtime_levers.py [--seconds 20] [--only NAME,...] [--repeat 1]

The levers (issue 10): real-time scheduling of the critical pair (``rt_priority`` of
controller and motor_sim) and of the reference chain (trajectory and ik), locked memory
(``lock_memory``), the garbage collector frozen out of the loop (``freeze_gc``), and the
references published in bursts (trajectory ``publish_period``, 10 ms, against one wake-up per
reference). Every variant runs the probed realtime graph with recording for the loops covering
``--seconds`` (``realtime_loop.run_graph_probed``), in the order given, ``--repeat`` times
round-robin so that a change of the machine's load hits every variant alike. Figures per
variant: cycles on time, latency p50/p99 (the probe in the simulator), CPU of the whole graph,
the loop >= 2 max tip error (the bag's Table 1) and the other processes' CPU meanwhile (noise).
Writes ``results/realtime_levers.json``.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import benchlib
from benchlib import figure
from realtime_loop import cpu_figures, run_graph_probed

_ALL = ('trajectory', 'ik', 'controller', 'motor_sim')


def _each(nodes: tuple[str, ...], **values: Any) -> dict[str, dict[str, Any]]:
    return {node: dict(values) for node in nodes}


#: name: (what is off, the -p overrides).
VARIANTS: dict[str, tuple[str, dict[str, dict[str, Any]]]] = {
    'all-on': ('nothing: the defaults', {}),
    'no-fifo-critical': ('SCHED_FIFO of controller and motor_sim',
                         _each(('controller', 'motor_sim'), rt_priority=0)),
    'no-fifo-reference': ('SCHED_FIFO of trajectory and ik', _each(('trajectory', 'ik'),
                                                                   rt_priority=0)),
    'no-mlock': ('mlockall in every node', _each(_ALL, lock_memory=False)),
    'no-gc-freeze': ('the frozen garbage collector in every node',
                     _each(_ALL, freeze_gc=False)),
    'no-bursts': ('references in bursts: one wake-up per reference',
                  {'trajectory': {'publish_period': 0.001}}),
    'all-off': ('every lever: normal scheduling, no mlock, automatic gc, one reference per '
                'wake-up', {**_each(_ALL, rt_priority=0, lock_memory=False, freeze_gc=False),
                            'trajectory': {'rt_priority': 0, 'lock_memory': False,
                                           'freeze_gc': False, 'publish_period': 0.001}}),
}


def measure(name: str, seconds: float, warmup: float) -> dict[str, Any]:
    """Run one variant; return its figures."""
    graph = run_graph_probed(seconds, benchlib.domain('realtime'), True, f'levers_{name}', 0.5,
                             overrides=VARIANTS[name][1])
    stats = benchlib.realtime_records_stats(graph['records'], warmup)
    cpu, shares = cpu_figures(graph, tuple(stats['window_s']), None)
    values = {f['name']: f['value'] for f in cpu}
    track = graph.get('tracking') or {}
    return {'on_time_pct': 100 * stats['on_time_share'],
            'latency_p50_us': stats['latency_us']['p50'],
            'latency_p99_us': stats['latency_us']['p99'],
            'cpu_cores': values['CPU whole graph'],
            'other_cores': values['CPU used by other processes meanwhile (noise)'],
            'loop2plus_max_mm': track.get('realtime_loop2plus_max_mm'),
            'cpu_per_node': shares}


def main(argv: list[str] | None = None) -> int:
    """Run the variants; print and write the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0)
    parser.add_argument('--warmup', type=float, default=2.0)
    parser.add_argument('--repeat', type=int, default=1)
    parser.add_argument('--only', default='', help='comma-separated variant names')
    args = parser.parse_args(argv)
    names = [n for n in args.only.split(',') if n] or list(VARIANTS)
    unknown = sorted(set(names) - set(VARIANTS))
    if unknown:
        parser.error(f'unknown variants {unknown}; known: {", ".join(VARIANTS)}')
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in names}
    for round_ in range(args.repeat):
        for name in names:
            print(f'[levers] {name} ({VARIANTS[name][0]} off), round {round_ + 1}', flush=True)
            runs[name].append(measure(name, args.seconds, args.warmup))
    figures = []
    base = runs.get('all-on')
    for name in names:
        def median(key: str, variant: str = name) -> float | None:
            values = sorted(r[key] for r in runs[variant] if r[key] is not None)
            return values[len(values) // 2] if values else None
        for key, label, unit in (('on_time_pct', 'cycles on time', '%'),
                                 ('latency_p50_us', 'latency p50', 'us'),
                                 ('latency_p99_us', 'latency p99', 'us'),
                                 ('cpu_cores', 'CPU whole graph', 'cores'),
                                 ('loop2plus_max_mm', 'loop >= 2 max tip error', 'mm'),
                                 ('other_cores', 'CPU of other processes (noise)', 'cores')):
            floor = median(key, 'all-on') if base is not None and name != 'all-on' else None
            what = ('every lever on (the defaults)' if name == 'all-on'
                    else f'{VARIANTS[name][0]} off; floor: all levers on, same run')
            figures.append(figure(f'{name}: {label}', median(key), unit, floor,
                                  note=f'{what}; median of {args.repeat}'))
    benchlib.print_figures('realtime levers', figures)
    benchlib.write_results('realtime_levers', figures, {
        'seconds': args.seconds, 'repeat': args.repeat,
        'variants': {name: VARIANTS[name][0] for name in names}, 'runs': runs})
    return 0


if __name__ == '__main__':
    sys.exit(main())
