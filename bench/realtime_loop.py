"""
The 1 kHz loop in realtime mode: latency, cycles on time, timer jitter, CPU, against the floor.

    .venv/bin/python bench/realtime_loop.py [--seconds 60] [--floor-seconds 10] [--no-bag]
    .venv/bin/python bench/realtime_loop.py --soak 600      # results/soak.json

First the floor: ``bench/pingpong.py`` in realtime mode (a 1 kHz timer publishing JointState,
a second process answering; the graph's QoS and executor loop) for ``--floor-seconds``. Then
the whole graph as ``resonant-ctrl run --mode realtime`` starts it (``plan_graph`` and the
``Supervisor``, with ``mcap_logger`` recording to a temporary bag when the node exists) for the
whole number of trajectory loops that covers ``--seconds``; the simulator is the real node
under a probe (``bench/probe_motor_sim.py``) that timestamps its timer ticks, each state k it
publishes and the first arrival of command k, exactly as the ping of the floor does.

Figures, over the steady state (from ``--warmup`` seconds after the first answered cycle to the
end; the start-up is reported on its own): state->command latency (p50, p99, p99.9, max), the
share of cycles whose command arrived before the next tick, the period jitter of the
simulator's timer (``|Δt - 1 ms|`` of the ticks; from ``/joint_states`` log times too, when
recorded), the latency seen by the recorder (log times of ``/joint_states`` and
``/motor_commands`` with the same stamp, ``resonant_ctrl.analysis.timing.control_timing``), CPU
per node process and in total (``/proc/<pid>/stat``), and RSS growth per node
(``/proc/<pid>/statm``, sampled every ``--sample`` seconds).

``--soak N`` runs the graph alone for N seconds (no floor), samples RSS every 10 s and the loop
statistics per window, and reports growth (``results/soak.json``).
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
import numpy as np

NODES = ('trajectory', 'ik', 'controller', 'motor_sim', 'mcap_logger')


def trajectory_period() -> float:
    """Return the period of the default config's ellipse [s]."""
    from resonant_ctrl.config import default_config
    from resonant_ctrl.config import load_run_config
    return load_run_config(default_config()).period


def window_stats(records: dict[str, Any], window_s: float, warmup_s: float) -> list[dict]:
    """Return the loop statistics of consecutive windows of the steady state."""
    ticks = np.asarray(records['tick_ns'], dtype=np.int64)
    received = np.asarray(records['receive_ns'], dtype=np.int64)
    published = np.asarray(records['publish_ns'], dtype=np.int64)
    n = min(len(ticks), len(received), len(published)) - 1
    answered = np.flatnonzero(received[:n] >= 0)
    if not answered.size:
        return []
    start = ticks[answered[0]] + int(warmup_s * 1e9)
    rows = []
    edges = np.arange(start, ticks[n - 1], int(window_s * 1e9))
    for begin_ns, end_ns in zip(edges[:-1], edges[1:]):
        k = np.flatnonzero((ticks[:n] >= begin_ns) & (ticks[:n] < end_ns))
        if not k.size:
            continue
        got = received[k] >= 0
        latency = (received[k][got] - published[k][got]) * 1e-3
        on_time = got & (received[k] < ticks[k + 1])
        period = np.diff(ticks[k[0]:k[-1] + 2]) * 1e-3
        rows.append({'t_s': float((begin_ns - start) * 1e-9), 'cycles': int(k.size),
                     'on_time_share': float(on_time.mean()),
                     'latency_p50_us': float(np.percentile(latency, 50)) if got.any()
                     else math.nan,
                     'latency_p99_us': float(np.percentile(latency, 99)) if got.any()
                     else math.nan,
                     'jitter_p99_us': float(np.percentile(np.abs(period - 1000.0), 99))})
    return rows


def bag_timing(bag: Path) -> dict[str, Any]:
    """Return the recorder's view of the loop: latency by log times, /joint_states jitter."""
    from resonant_ctrl.analysis.table import load_run
    from resonant_ctrl.analysis.timing import control_timing, topic_timing
    run = load_run(bag)
    control = control_timing(run)
    states = topic_timing(run, run.names.states)
    result: dict[str, Any] = {}
    if control is not None and control.latency_us is not None:
        result.update(latency_p50_us=control.latency_us.p50, latency_p99_us=control.latency_us.p99,
                      latency_max_us=control.latency_us.max, answered=control.answered,
                      late=control.late, missed=control.missed, states=control.states)
    if states is not None and states.log_jitter_us is not None:
        result.update(joint_states_log_jitter_p99_us=states.log_jitter_us.p99,
                      joint_states_log_jitter_max_us=states.log_jitter_us.max,
                      joint_states_rate_hz=states.rate_hz)
    return result


def tracking(bag: Path, loops: int) -> dict[str, Any]:
    """
    Return the realtime Table 1 of the bag beside the lockstep one of the same configuration.

    The lockstep figures come from the closed-loop simulation of the default configuration,
    which the lockstep graph equals bit for bit (test_graph.py), computed here in the same run.
    """
    from resonant_ctrl.analysis.report import analyze
    from resonant_ctrl.config import default_config
    from resonant_ctrl.study import simulate_config
    analysis = analyze(bag)
    # A short run whose recorder lost the last samples (starved: it runs at normal priority
    # beside the FIFO graph) has no complete loop: its partial loop is reported then.
    full = [loop for loop in analysis.table.loops if loop.complete] or list(analysis.table.loops)
    realtime_mm = [loop.max_error_mm for loop in full]
    result, period = simulate_config(default_config(), loops)
    lockstep_mm = [e * 1e3 for e in result.max_error_per_loop(period)]
    base = analysis.timing.time_base
    return {'realtime_loop_max_mm': realtime_mm, 'lockstep_loop_max_mm': lockstep_mm,
            'realtime_loop2plus_max_mm': max(realtime_mm[1:]) if len(realtime_mm) > 1 else None,
            'lockstep_loop2plus_max_mm': max(lockstep_mm[1:len(realtime_mm)])
            if len(realtime_mm) > 1 else None,
            'peak_voltage_v': [loop.peak_voltage_max_v for loop in full],
            'sim_wall_ratio': base.sim_wall_ratio if base is not None else None,
            'drift_us': base.drift_us if base is not None else None,
            'end_lag_us': base.end_lag_us if base is not None else None}


def run_graph_probed(seconds: float, domain_id: int, record: bool, name: str,
                     sample: float,
                     overrides: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Run the probed realtime graph for the loops covering ``seconds``; return everything."""
    loops = max(1, math.ceil(seconds / trajectory_period()))
    work = Path(tempfile.mkdtemp(prefix=f'bench_{name}_'))
    try:
        bag = work / 'bag' if record else None
        probe = work / 'probe.npz'
        graph = benchlib.run_graph('realtime', loops, domain_id, bag=bag, probe_out=probe,
                                   log_path=benchlib.LOGS / f'{name}.log',
                                   sample_interval=sample, overrides=overrides)
        if graph['code'] != 0 or not probe.is_file():
            raise RuntimeError(f'the realtime graph failed (code {graph["code"]}); see '
                               f'{benchlib.LOGS / (name + ".log")}')
        graph['loops'] = loops
        graph['records'] = benchlib.load_probe(probe)
        graph['bag'] = bag_timing(bag) if bag is not None and name != 'soak' else {}
        graph['tracking'] = tracking(bag, loops) if bag is not None and name != 'soak' else {}
        if bag is not None:
            graph['bag_bytes'] = sum(f.stat().st_size for f in bag.iterdir())
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return graph


def cpu_figures(graph: dict[str, Any], window: tuple[float, float],
                floor_cpu: dict[str, float] | None,
                floor_other: float | None = None,
                floor_stolen: float | None = None) -> tuple[list[dict], dict[str, float]]:
    """Return the CPU figures (per node and total) over the monotonic ``window``."""
    begin, end = window
    shares = graph['sampler'].cpu_share(begin, end - 0.5)
    floors = {'motor_sim': 'ping', 'controller': 'pong'}
    figures = []
    for node in NODES:
        if node in shares:
            floor = floor_cpu.get(floors[node]) if floor_cpu and node in floors else None
            figures.append(figure(
                f'CPU {node}', shares[node], 'cores', floor,
                note='user+system time from /proc over the steady state; floor: the '
                     'ping-pong side doing the same messaging (ping = simulator, pong = '
                     'controller)' if node in floors else 'user+system time from /proc'))
    total_floor = sum(floor_cpu.values()) if floor_cpu else None
    figures.append(figure(
        'CPU whole graph', sum(shares.values()), 'cores', total_floor, target=1.2,
        note=f'sum over {", ".join(sorted(shares))}; floor: ping + pong'))
    figures.append(figure(
        'CPU used by other processes meanwhile (noise)', graph['sampler'].other_cpu(
            begin, end - 0.5), 'cores', floor_other,
        note='every process on the machine (/proc/*/stat) minus the graph: other users and '
             'this driver; floor: the same during the ping-pong'))
    figures.append(figure(
        'CPU stolen by the hypervisor meanwhile (noise)', graph['sampler'].stolen_cpu(
            begin, end - 0.5), 'cores', floor_stolen,
        note='steal time of /proc/stat: other guests on the host; floor: the same during the '
             'ping-pong'))
    return figures, shares


def realtime(args: argparse.Namespace) -> int:
    """Run the floor and the graph; write results/realtime.json."""
    record = benchlib.logger_available() and not args.no_bag
    floor_cycles = int(args.floor_seconds * 1000) + int(args.warmup * 1000) + 1000
    print(f'[realtime] floor: ping-pong, {floor_cycles} cycles at 1 kHz', flush=True)
    floor = benchlib.run_pingpong('realtime', floor_cycles, benchlib.domain('realtime_floor'))
    floor_stats = benchlib.realtime_records_stats(floor, args.warmup)
    print(f'[realtime] graph: {args.seconds:g} s realtime'
          + (' with mcap_logger' if record else ' WITHOUT the logger (not available)'),
          flush=True)
    graph = run_graph_probed(args.seconds, benchlib.domain('realtime'), record, 'realtime',
                             args.sample)
    stats = benchlib.realtime_records_stats(graph['records'], args.warmup)
    whole = benchlib.realtime_records_stats(graph['records'], 0.0)
    lat, flat = stats['latency_us'], floor_stats['latency_us']
    jit, fjit = stats['jitter_us'], floor_stats['jitter_us']
    track = graph.get('tracking') or {}
    steady = (f'steady state: {stats["cycles"]} cycles from {args.warmup:g} s after the first '
              'answer')
    figures = [
        figure('cycles on time (command k before step k+1)', 100 * stats['on_time_share'], '%',
               100 * floor_stats['on_time_share'], target=99.9, comparison='>=',
               note=steady + '; floor: ping-pong'),
        figure('cycles on time, whole run incl. start-up', 100 * whole['on_time_share'], '%',
               100 * floor_stats['on_time_share'], target=99.9, comparison='>=',
               note=f'every cycle from the first answered one ({whole["cycles"]}); the '
                    f'simulator counted {graph["records"]["late"]} late commands in '
                    f'{graph["records"]["steps"]} steps'),
        figure('state->command latency p50', lat['p50'], 'us', flat['p50'], target=1.5,
               target_on='ratio', note=steady + '; probe in motor_sim'),
        figure('state->command latency p99', lat['p99'], 'us', flat['p99'], target=500.0,
               note=steady),
        figure('state->command latency p99 vs floor', lat['p99'], 'us', flat['p99'],
               target=1.5, target_on='ratio', note=steady),
        figure('state->command latency p99.9', lat['p99.9'], 'us', flat['p99.9'], note=steady),
        figure('state->command latency max', lat['max'], 'us', flat['max'], note=steady),
        figure('simulator timer jitter p99 (|dt - 1 ms| of ticks)', jit['p99'], 'us',
               fjit['p99'], note=steady + '; floor: the ping timer'),
        figure('simulator timer jitter max', jit['max'], 'us', fjit['max'], note=steady),
        figure('simulated time / wall time (probe)', (len(graph['records']['tick_ns']) - 1)
               * graph['records']['period_ns'] * 1e-9
               / max((graph['records']['tick_ns'][-1] - graph['records']['tick_ns'][0]) * 1e-9,
                     1e-9), 'x', note='grid samples over the span of their ticks (monotonic '
                                      'clock); < 1: the simulated arm falls behind'),
    ]
    if track:
        realtime_mm, lockstep_mm = (track['realtime_loop2plus_max_mm'],
                                    track['lockstep_loop2plus_max_mm'])
        figures += [
            figure('realtime Table 1: loop >= 2 max tip error', realtime_mm, 'mm', lockstep_mm,
                   target=0.013606, note='max over the full loops from loop 2 (resonant-ctrl '
                   'analyze of the bag); floor: the lockstep figure of the same loops (the '
                   'closed-loop simulation, equal to the lockstep graph); target: the paper'),
            figure('realtime Table 1: loop >= 2 max tip error vs lockstep', realtime_mm, 'mm',
                   lockstep_mm, target=1.5, target_on='ratio',
                   note='ratio to the lockstep figure of the same loops'),
            figure('realtime Table 1: loop 1 max tip error', track['realtime_loop_max_mm'][0],
                   'mm', track['lockstep_loop_max_mm'][0], note='the start transient'),
            figure('simulated time / wall time (recording), |ratio - 1|',
                   abs(track['sim_wall_ratio'] - 1.0), 'x', target=0.001,
                   note=f'/joint_states stamp span over their log-time span: '
                        f'{track["sim_wall_ratio"]:.6f}; drift over the run '
                        f'{track["drift_us"]:.0f} us'),
        ]
    bag = graph['bag']
    if bag:
        figures += [
            figure('recorder: state->command latency p50 (log times)',
                   bag.get('latency_p50_us'), 'us', flat['p50'],
                   note='control_timing of the bag, whole run'),
            figure('recorder: state->command latency p99 (log times)',
                   bag.get('latency_p99_us'), 'us', flat['p99'],
                   note='control_timing of the bag, whole run'),
            figure('recorder: /joint_states log-time jitter p99',
                   bag.get('joint_states_log_jitter_p99_us'), 'us', fjit['p99'],
                   note='topic_timing of the bag; floor: the ping timer'),
        ]
    window = tuple(stats['window_s'])
    cpu, shares = cpu_figures(graph, window, floor['cpu_cores'], floor.get('other_cores'),
                              floor.get('stolen_cores'))
    figures += cpu
    rss = {node: benchlib.rss_growth(*graph['sampler'].rss_series(node))
           for node in NODES if node in shares}
    benchlib.print_figures('realtime loop', figures)
    benchlib.write_results('realtime', figures, {
        'seconds': args.seconds, 'loops': graph['loops'], 'recorded': record,
        'floor': {'stats': floor_stats, 'cpu_cores': floor['cpu_cores']},
        'graph': {'stats': stats, 'whole_run': whole, 'cpu_cores': shares, 'rss': rss,
                  'bag': bag, 'bag_bytes': graph.get('bag_bytes'), 'tracking': track,
                  'probe_counters': {k: graph['records'][k]
                                     for k in ('steps', 'late', 'stale', 'dropped')},
                  'windows_10s': window_stats(graph['records'], 10.0, args.warmup)},
        'loadavg_end': list(os.getloadavg()),
    })
    return 0


def soak(args: argparse.Namespace) -> int:
    """Run the graph for ``--soak`` seconds; report RSS and loop-statistics growth."""
    record = benchlib.logger_available() and not args.no_bag
    print(f'[soak] {args.soak:g} s realtime' + (' with mcap_logger' if record else ''),
          flush=True)
    graph = run_graph_probed(args.soak, benchlib.domain('soak'), record, 'soak', 10.0)
    stats = benchlib.realtime_records_stats(graph['records'], args.warmup)
    window = max(10.0, args.soak / 20)
    windows = window_stats(graph['records'], window, args.warmup)
    cpu, shares = cpu_figures(graph, tuple(stats['window_s']), None)
    figures = []
    rss = {}
    for node in NODES:
        if node not in shares:
            continue
        rss[node] = benchlib.rss_growth(*graph['sampler'].rss_series(node), skip_s=30.0)
        figures.append(figure(
            f'RSS growth {node}', rss[node]['slope_kib_per_min'], 'KiB/min',
            note=f'linear fit of RSS sampled every 10 s after 30 s; {rss[node]["first_mib"]:.1f}'
                 f' -> {rss[node]["last_mib"]:.1f} MiB'))
    if len(windows) >= 2:
        first, last = windows[0], windows[-1]
        figures += [
            figure('on-time share, first window', 100 * first['on_time_share'], '%',
                   target=99.9, comparison='>=', note=f'{window:g} s windows'),
            figure('on-time share, last window', 100 * last['on_time_share'], '%',
                   target=99.9, comparison='>=', note=f'{window:g} s windows'),
            figure('latency p99, last window / first window',
                   last['latency_p99_us'] / first['latency_p99_us'], 'x',
                   note=f'{first["latency_p99_us"]:.0f} -> {last["latency_p99_us"]:.0f} us'),
        ]
    figures.append(figure('cycles on time over the soak', 100 * stats['on_time_share'], '%',
                          target=99.9, comparison='>=', note=f'{stats["cycles"]} cycles'))
    figures += cpu
    benchlib.print_figures(f'soak {args.soak:g} s', figures)
    benchlib.write_results('soak', figures, {
        'seconds': args.soak, 'loops': graph['loops'], 'recorded': record,
        'stats': stats, 'windows': windows, 'rss': rss, 'cpu_cores': shares,
        'rss_samples': {node: [[float(t), float(r)] for t, r in zip(
            *graph['sampler'].rss_series(node))] for node in shares},
    })
    return 0


def main(argv: list[str] | None = None) -> int:
    """Parse the options and run."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0,
                        help='realtime run length (rounded up to whole loops)')
    parser.add_argument('--floor-seconds', type=float, default=10.0)
    parser.add_argument('--warmup', type=float, default=5.0,
                        help='seconds after the first answered cycle left out of the steady '
                             'state')
    parser.add_argument('--sample', type=float, default=1.0, help='/proc sampling period [s]')
    parser.add_argument('--no-bag', action='store_true', help='run without mcap_logger')
    parser.add_argument('--soak', type=float, default=0.0,
                        help='run a soak of this many seconds instead (results/soak.json)')
    args = parser.parse_args(argv)
    return soak(args) if args.soak > 0 else realtime(args)


if __name__ == '__main__':
    sys.exit(main())
