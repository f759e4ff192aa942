"""
What the middleware floor would be with other choices (not part of ``make bench``).

    .venv/bin/python bench/floor_variants.py [--seconds 10] [--only NAME,...]

The same realtime ping-pong as the floor of ``bench/realtime_loop.py`` (1 kHz, JointState,
two processes), varied one choice at a time, each against the default in the same run:

``timer-thread``
    the ping ticks from a thread sleeping to absolute deadlines instead of an executor timer
    (what a dedicated loop thread in ``motor_sim`` would give);
``best-effort``
    best-effort, volatile QoS (depth 10) instead of ``STREAM_QOS``;
``single-threaded``
    ``SingleThreadedExecutor`` instead of the ``EventsExecutor``.

And the cost of fan-out: one process publishing a JointState at 1 kHz to 0, 1, 2 and 3 reader
processes (``pingpong.py sink``), timing each ``publish()`` call and the publisher's CPU, which
is what every extra subscriber of ``/joint_states`` (``ik``, ``mcap_logger``) costs the
simulator on its critical path.

Writes ``bench/results/floor_variants.json``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from typing import Any

import benchlib
from benchlib import figure
import numpy as np

VARIANTS = {
    'timer-thread': {'timer': 'thread'},
    'best-effort': {'qos': 'best_effort'},
    'single-threaded': {'executor': 'single'},
}


def pingpong(cycles: int, **options: Any) -> dict[str, Any]:
    """Run one realtime ping-pong; return its statistics and CPU."""
    records = benchlib.run_pingpong('realtime', cycles, benchlib.domain('executor'), **options)
    stats = benchlib.realtime_records_stats(records, 1.0)
    stats['cpu_cores'] = sum(records['cpu_cores'].values())
    stats['other_cores'] = records.get('other_cores')
    return stats


def fan_out(readers: int, cycles: int) -> dict[str, Any]:
    """Time ``publish()`` at 1 kHz with ``readers`` reader processes."""
    import rclpy
    from rclpy.node import Node
    from resonant_ctrl.nodes.common import JOINT_NAMES, STREAM_QOS
    from sensor_msgs.msg import JointState
    env = benchlib.ros_env(benchlib.domain('executor'))
    sinks = [subprocess.Popen([benchlib.PYTHON, str(benchlib.BENCH / 'pingpong.py'), 'sink'],
                              env=env, stdin=subprocess.DEVNULL, start_new_session=True)
             for _ in range(readers)]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=benchlib.domain('executor'))
    try:
        node = Node('bench_fan_out', context=context)
        publisher = node.create_publisher(JointState, 'ping', STREAM_QOS)
        deadline = time.monotonic() + 30
        while publisher.get_subscription_count() < readers and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.5)
        msg = JointState(name=list(JOINT_NAMES), position=[0.1, 0.2, 0.3],
                         velocity=[0.0, 0.0, 0.0])
        times = np.empty(cycles)
        clock = time.perf_counter_ns
        cpu0, start = time.process_time(), clock()
        for k in range(cycles):
            delay = start + k * 1_000_000 - clock()
            if delay > 0:
                time.sleep(delay * 1e-9)
            begin = clock()
            publisher.publish(msg)
            times[k] = clock() - begin
        cpu = (time.process_time() - cpu0) / ((clock() - start) * 1e-9)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        for sink in sinks:
            benchlib.stop_process(sink)
    result = benchlib.percentiles(times * 1e-3)
    result['cpu_cores'] = cpu
    return result


def main(argv: list[str] | None = None) -> int:
    """Run the variants and the fan-out; write results/floor_variants.json."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--only', default='')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    only = {n for n in args.only.split(',') if n}
    cycles = int(args.seconds * 1000) + 1000
    figures, details = [], {}
    for name, options in VARIANTS.items():
        if only and name not in only:
            continue
        print(f'[variants] default vs {name}', flush=True)
        base = pingpong(cycles)
        variant = pingpong(cycles, **options)
        details[name] = {'default': base, 'variant': variant}
        for label, key, unit in (('on time', 'on_time_share', '%'),
                                 ('latency p50', 'p50', 'us'), ('latency p99', 'p99', 'us'),
                                 ('timer jitter p99', 'jitter', 'us'),
                                 ('CPU ping + pong', 'cpu_cores', 'cores')):
            def pick(stats: dict[str, Any]) -> float:
                if key == 'on_time_share':
                    return 100 * stats[key]
                if key == 'jitter':
                    return stats['jitter_us']['p99']
                if key == 'cpu_cores':
                    return stats[key]
                return stats['latency_us'][key]
            figures.append(figure(f'{name}: {label}', pick(variant), unit, pick(base),
                                  note='floor = the default ping-pong, run just before'))
    if not only or 'fan-out' in only:
        for readers in (0, 1, 2, 3):
            print(f'[variants] publish at 1 kHz to {readers} reader(s)', flush=True)
            result = fan_out(readers, int(args.seconds * 300))
            details[f'fan_out_{readers}'] = result
            base = details['fan_out_0'] if readers else None
            figures.append(figure(f'publish() p50, {readers} reader process(es)', result['p50'],
                                  'us', base['p50'] if base else None,
                                  note='floor: no reader'))
            figures.append(figure(f'publisher CPU at 1 kHz, {readers} reader(s)',
                                  result['cpu_cores'], 'cores',
                                  base['cpu_cores'] if base else None))
    benchlib.print_figures('floor variants', figures)
    benchlib.write_results('floor_variants', figures, details)
    return 0


if __name__ == '__main__':
    sys.exit(main())
