"""
Time one 1 kHz cycle of the controllers: the library ``step``, the bank, and the node's path.

    .venv/bin/python bench/controller_step.py [--cycles 20000] [--repeat 7] [--no-node]

Library: ``DiscreteController.step`` (one joint) and ``ControllerBank.update`` (three joints;
also for H = 1..5 resonant pairs, the parallel form up to 2 and the cascade from 3), best of
``--repeat`` ``timeit`` repeats (7). Floor: one hand-written float biquad update per joint, in the
same run.

Node: a real ``ControllerNode`` (the default config's controller section; after
``rclpy.init``, never spun) is designed by calling its ``/trajectory/omega0`` callback, then fed
real ``JointState`` messages by calling its callbacks directly: in realtime mode a setpoint
then a state per cycle (the state is answered at once), in lockstep mode a setpoint and the
state with the same stamp. Each call is timed with ``time.perf_counter_ns``; p50/p99 over
``--cycles`` cycles. First with no reader of ``/motor_commands``, then with one reader in
another process (``pingpong.py sink``), which is what the publish costs in the graph. Floor:
the ping-pong's bare answering callback (``pingpong.Pong``: copy the stamp, publish a
JointState) timed the same way. For scale: converting a received JointState to Python (what
the executor does before the callback; ``deserialize_message``).

Writes ``bench/results/controller_step.json`` and prints a table.
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time
import timeit
from typing import Any, Callable

import benchlib
from benchlib import figure
import numpy as np
from resonant_ctrl.controller import (
    design_resonant, DiscreteController, discretize, MotorPlant, PAPER_GEAR_RATIOS, PAPER_T)
from resonant_ctrl.controller.bank import BankSettings, ControllerBank, JointTuning

OMEGA0 = math.sqrt(1.677)


def best_us(statement: Callable[[], Any], number: int = 20000, repeat: int = 7) -> float:
    """Return the best time per call [µs]."""
    return min(timeit.repeat(statement, number=number, repeat=repeat)) / number * 1e6


def library(repeat: int = 7) -> dict[str, float]:
    """Return µs per call of the library and of the hand-written floor, best of ``repeat``."""
    design = design_resonant(MotorPlant(), 10 * PAPER_T, OMEGA0)
    controller = DiscreteController(discretize(design), 24.0)
    joints = tuple(JointTuning(MotorPlant(gear_ratio=n), 10 * PAPER_T, 24.0)
                   for n in PAPER_GEAR_RATIOS)
    bank = ControllerBank(BankSettings(joints, OMEGA0, 1e-3, 'tustin_prewarp',
                                       'back_calculation'))
    setpoint, measured = (0.1, 0.2, 0.3), (0.1001, 0.1999, 0.3002)
    b0, b1, b2, a1, a2 = 0.5, 0.1, 0.4, -1.9, 0.95
    state = [0.0, 0.0]

    def biquad(x: float = 0.001) -> float:
        y = b0 * x + state[0]
        state[0] = b1 * x - a1 * y + state[1]
        state[1] = b2 * x - a2 * y
        return y

    def biquads() -> None:
        biquad()
        biquad()
        biquad()

    vector = np.zeros(3)

    def numpy_three() -> None:
        np.multiply(vector, 2.0, out=vector)

    per_h = {}
    for h in range(1, 6):  # H = 1, 2 parallel form; 3..5 the cascade (docs/design.md §6)
        many = ControllerBank(BankSettings(joints, OMEGA0, 1e-3, 'tustin_prewarp',
                                           'back_calculation', h))
        per_h[f'bank_h{h}'] = best_us(lambda: many.update(setpoint, measured), repeat=repeat)
    return {
        **per_h,
        'step': best_us(lambda: controller.step(0.001), repeat=repeat),
        'bank': best_us(lambda: bank.update(setpoint, measured), repeat=repeat),
        'biquad': best_us(biquad, repeat=repeat),
        'biquads': best_us(biquads, repeat=repeat),
        'numpy': best_us(numpy_three, repeat=repeat),
    }


def _timed(call: Callable[[Any], None], messages: list, prepare: Callable[[Any], None],
           cycles: int, period_ns: int = 0) -> np.ndarray:
    """
    Return the µs of ``call(message)`` for ``cycles`` cycles (``prepare`` untimed).

    With ``period_ns`` the cycles are paced (one per period, as the graph's 1 kHz), so that a
    reader in another process keeps up and a publish costs what it costs in the graph.
    """
    clock = time.perf_counter_ns
    out = np.empty(cycles)
    start = clock()
    for k in range(cycles):
        if period_ns:
            delay = start + k * period_ns - clock()
            if delay > 0:
                time.sleep(delay * 1e-9)
        msg = messages[k % len(messages)]
        prepare(msg)
        begin = clock()
        call(msg)
        out[k] = clock() - begin
    return out * 1e-3


def node_path(cycles: int, paced: int, mode: str) -> dict[str, Any]:
    """Time the controller node's callbacks and the floor's in one rclpy context."""
    import rclpy
    from rclpy.serialization import deserialize_message, serialize_message
    from resonant_ctrl.config import default_config
    from resonant_ctrl.nodes.common import JOINT_NAMES, set_stamp
    from resonant_ctrl.nodes.controller import ControllerNode
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    sys.path.insert(0, str(benchlib.BENCH))
    from pingpong import Pong

    rclpy.init(args=['controller_step', '--ros-args', '--params-file', str(default_config()),
                     '-p', f'controller:mode:={mode}', '-r', 'pong:=motor_commands'])
    try:
        node = ControllerNode()
        # Configured, and driven by hand: its callbacks are called here, no loop thread runs.
        node.trigger_configure()
        node.active = True
        node._on_omega0(Float64(data=OMEGA0))
        if node.core.bank is None:
            raise RuntimeError('the controller did not design for omega0')
        floor = Pong()
        rng = np.random.default_rng(1)
        states, setpoints = [], []
        for _ in range(1000):
            q = rng.uniform(-1.0, 1.0, 3)
            states.append(JointState(name=list(JOINT_NAMES), position=[float(x) for x in q],
                                     velocity=[0.0, 0.0, 0.0]))
            setpoints.append(JointState(name=list(JOINT_NAMES),
                                        position=[float(x) + 1e-4 for x in q],
                                        velocity=[0.0, 0.0, 0.0]))

        # Stamps from the wall clock at each call, as in realtime: the node's input gates
        # accept them (rising, never from the future), in lockstep too (same stamp per pair).
        def stamp(msg: Any) -> None:
            set_stamp(msg.header.stamp, time.time_ns())

        def stamp_pair(pair: tuple) -> None:
            now = time.time_ns()
            set_stamp(pair[0].header.stamp, now)
            set_stamp(pair[1].header.stamp, now)

        def setpoint_first(pair: tuple) -> None:
            stamp_pair(pair)
            node._on_setpoint(pair[0])

        def cycle(pair: tuple) -> None:
            node._on_setpoint(pair[0])
            node._on_state(pair[1])

        pairs = list(zip(setpoints, states))
        results: dict[str, Any] = {}

        def measure(tag: str, n: int, period_ns: int) -> None:
            results[f'{tag}_cycle'] = _timed(cycle, pairs, stamp_pair, n, period_ns)
            if mode == 'realtime':  # in lockstep a state alone is only stored
                # The setpoint of the cycle arrives first (untimed), as in the graph.
                results[f'{tag}_state'] = _timed(lambda p: node._on_state(p[1]), pairs,
                                                 setpoint_first, n, period_ns)
            results[f'{tag}_floor'] = _timed(floor._on_ping, states, stamp, n, period_ns)

        answered = node.stats.total_cycles
        measure('alone', cycles, 0)
        reader = subprocess.Popen(
            [benchlib.PYTHON, str(benchlib.BENCH / 'pingpong.py'), 'sink', '--ros-args', '-r',
             'ping:=motor_commands'], env=dict(os.environ), stdin=subprocess.DEVNULL,
            start_new_session=True)
        try:
            deadline = time.monotonic() + 30
            while (node.publisher.get_subscription_count() < 1
                   or floor.publisher.get_subscription_count() < 1):
                if time.monotonic() > deadline:
                    raise RuntimeError('the reader of /motor_commands did not appear')
                time.sleep(0.05)
            time.sleep(0.5)
            measure('reader', paced, 1_000_000)
        finally:
            benchlib.stop_process(reader)
        results['answered'] = node.stats.total_cycles - answered
        drops = getattr(node, 'drops', None)
        results['dropped'] = drops.total() if drops is not None else None
        data = serialize_message(states[0])
        results['deserialize'] = np.array([best_us(
            lambda: deserialize_message(data, JointState), number=5000, repeat=5)])
        node.destroy_node()
        floor.destroy_node()
    finally:
        rclpy.try_shutdown()
    return results


def main(argv: list[str] | None = None) -> int:
    """Print µs per call and write the results."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cycles', type=int, default=10000)
    parser.add_argument('--paced', type=int, default=2500,
                        help='cycles at 1 kHz with the reader (per measurement)')
    parser.add_argument('--repeat', type=int, default=7,
                        help='timeit repeats of each library figure (the best counts)')
    parser.add_argument('--no-node', action='store_true', help='library figures only')
    args = parser.parse_args(argv)
    if args.repeat < 1:
        parser.error(f'--repeat must be >= 1, got {args.repeat}')
    lib = library(args.repeat)
    rows = [
        ('DiscreteController.step, one joint', lib['step']),
        ('ControllerBank.update, three joints', lib['bank']),
    ] + [
        (f'ControllerBank.update, H = {h}', lib[f'bank_h{h}']) for h in range(1, 6)
    ] + [
        ('floor: three hand-written float biquads', lib['biquads']),
        ('for scale: one numpy ufunc on 3 floats', lib['numpy']),
    ]
    for name, value in rows:
        print(f'{name:<42} {value:8.3f} µs')
    sys.stdout.flush()
    figures = [
        figure('ControllerBank.update, three joints', lib['bank'], 'us', lib['biquads'],
               target=10.0,
               note=f'best of {args.repeat} timeit repeats; floor: three hand-written biquads'),
        figure('DiscreteController.step, one joint', lib['step'], 'us', lib['biquad'],
               note='floor: one hand-written biquad'),
    ] + [
        figure(f'ControllerBank.update, three joints, H = {h} resonant pairs',
               lib[f'bank_h{h}'], 'us', lib['biquads'], target=10.0,
               note=('parallel form' if h <= 2 else 'cascade of sections')
               + f'; best of {args.repeat} timeit repeats; floor: three hand-written biquads')
        for h in range(1, 6)
    ]
    details: dict[str, Any] = {'library_us': lib, 'repeat': args.repeat}
    if not args.no_node:
        os.environ['ROS_DOMAIN_ID'] = str(benchlib.domain('controller'))
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        for mode in ('realtime', 'lockstep'):
            res = node_path(args.cycles, args.paced, mode)
            stats = {k: benchlib.percentiles(v) for k, v in res.items()
                     if isinstance(v, np.ndarray) and k != 'deserialize'}
            details[f'node_{mode}'] = {'stats': stats, 'answered': res['answered'],
                                       'dropped_inputs': res['dropped'],
                                       'deserialize_us': float(res['deserialize'][0])}
            if res['dropped']:
                print(f'[controller_step] WARNING: the node dropped {res["dropped"]} inputs '
                      f'in {mode} mode: the figures include the drop path', flush=True)
            what = ('setpoint + state callbacks (state answered at once)' if mode == 'realtime'
                    else 'setpoint + state callbacks with the same stamp (answered on match)')
            for tag, reader, n in (('alone', 'no reader', args.cycles),
                                   ('reader', 'one reader in another process', args.paced)):
                cycle, floor = stats[f'{tag}_cycle'], stats[f'{tag}_floor']
                for p in ('p50', 'p99'):
                    figures.append(figure(
                        f'controller node {mode}: whole cycle {p}, {reader}', cycle[p], 'us',
                        floor[p], target=50.0 if p == 'p99' else None,
                        note=f'{what}; {n} cycles' + (' at 1 kHz' if tag == 'reader' else '')
                             + '; floor: the ping-pong answering callback (copy stamp, '
                             'publish JointState)'))
            if mode == 'realtime':
                state = stats['reader_state']
                figures.append(figure(
                    'controller node realtime: _on_state -> _answer p99, one reader',
                    state['p99'], 'us', stats['reader_floor']['p99'], target=50.0,
                    note='the answering callback alone'))
        figures.append(figure(
            'for scale: JointState CDR -> Python (deserialize_message)',
            details['node_realtime']['deserialize_us'], 'us',
            note='paid by the executor per received message, before the callback'))
    benchlib.print_figures('controller step', figures)
    benchlib.write_results('controller_step', figures, details)
    return 0


if __name__ == '__main__':
    sys.exit(main())
