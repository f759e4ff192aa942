"""
Why the nodes spin ``spin_once(timeout_sec=0.2)`` in a loop: the executors' idle and timer cost.

    .venv/bin/python bench/executor_idle.py [--seconds 3]

Each case is a fresh process with one node, measured for ``--seconds`` (CPU from
``time.process_time``; timer ticks counted), then killed (``EventsExecutor.spin()`` ignores
SIGTERM in the Kilted wheels):

- idle node, ``EventsExecutor().spin()``;
- idle node, ``EventsExecutor`` with the ``spin_once(timeout_sec=0.2)`` loop of ``run_node``;
- a 1 kHz timer on each of these, and on the ``SingleThreadedExecutor`` with the same loop.

Writes ``bench/results/executor.json``; the floor of each figure is the ``run_node`` loop.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import benchlib
from benchlib import figure

CHILD = """
import json, os, sys, threading, time
import rclpy
from rclpy.node import Node
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
timer, executor, loop, seconds = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
rclpy.init()
node = Node('bench_executor')
ticks = [0]
if timer == 'timer':
    node.create_timer(0.001, lambda: ticks.__setitem__(0, ticks[0] + 1))
chosen = EventsExecutor() if executor == 'events' else SingleThreadedExecutor()
chosen.add_node(node)
t0, c0 = time.monotonic(), time.process_time()

def report():
    wall = time.monotonic() - t0
    print(json.dumps({'cpu_cores': (time.process_time() - c0) / wall,
                      'tick_rate': ticks[0] / wall}), flush=True)
    os._exit(0)

if loop == 'spin':
    threading.Timer(seconds, report).start()
    chosen.spin()
while time.monotonic() - t0 < seconds:
    chosen.spin_once(timeout_sec=0.2)
report()
"""

CASES = [
    ('idle node, EventsExecutor.spin()', 'idle', 'events', 'spin'),
    ('idle node, EventsExecutor spin_once loop (run_node)', 'idle', 'events', 'once'),
    ('1 kHz timer, EventsExecutor.spin()', 'timer', 'events', 'spin'),
    ('1 kHz timer, EventsExecutor spin_once loop (run_node)', 'timer', 'events', 'once'),
    ('1 kHz timer, SingleThreadedExecutor spin_once loop', 'timer', 'single', 'once'),
]


def run_case(timer: str, executor: str, loop: str, seconds: float) -> dict[str, float]:
    """Run one case in a fresh process; return its CPU and tick rate."""
    env = benchlib.ros_env(benchlib.domain('executor'))
    process = subprocess.Popen([benchlib.PYTHON, '-c', CHILD, timer, executor, loop,
                                str(seconds)], env=env, stdout=subprocess.PIPE, text=True,
                               stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        out, _ = process.communicate(timeout=seconds + 30)
    except subprocess.TimeoutExpired:
        benchlib.stop_process(process, timeout=2.0)
        out = ''
    lines = [line for line in out.splitlines() if line.startswith('{')]
    return json.loads(lines[-1]) if lines else {'cpu_cores': None, 'tick_rate': None}


def main(argv: list[str] | None = None) -> int:
    """Run the cases; write results/executor.json."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=3.0)
    args = parser.parse_args(argv)
    results = {name: run_case(timer, executor, loop, args.seconds)
               for name, timer, executor, loop in CASES}
    idle_floor = results[CASES[1][0]]['cpu_cores']
    timer_floor = results[CASES[3][0]]
    figures = []
    for name, timer, executor, loop in CASES:
        result = results[name]
        floor = idle_floor if timer == 'idle' else timer_floor['cpu_cores']
        figures.append(figure(f'CPU, {name}', result['cpu_cores'], 'cores',
                              None if (timer, loop, executor) in (('idle', 'once', 'events'),
                                                                  ('timer', 'once', 'events'))
                              else floor, note='floor: the run_node loop, same load'))
        if timer == 'timer':
            figures.append(figure(f'timer callbacks per second, {name}', result['tick_rate'],
                                  '1/s', note='nominal 1000'))
    benchlib.print_figures('executor idle and timer cost', figures)
    benchlib.write_results('executor', figures, {'seconds': args.seconds, 'cases': results})
    return 0


if __name__ == '__main__':
    sys.exit(main())
