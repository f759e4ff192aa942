"""
The middleware floor: a bare two-process rclpy ping-pong of JointState messages.

    pingpong.py pong [--ros-args ...]
    pingpong.py sink [--ros-args -r ping:=TOPIC]     (a reader that only counts)
    pingpong.py ping --mode realtime|lockstep --count N --out FILE [--period S]

Both sides are what the graph's nodes are, minus the work: the same message type
(sensor_msgs/JointState, three names; the ping carries position and velocity as
``/joint_states``, the answer ``effort`` as ``/motor_commands``), the same QoS
(``resonant_ctrl.nodes.common.stream_qos(mode)``: best effort and volatile in realtime,
reliable and transient local in lockstep) and the same executor loop (``run_node``:
EventsExecutor, ``spin_once(timeout_sec=0.2)``).

``realtime``: the ping publishes state k on a wall-clock timer of ``period`` (as ``motor_sim``
does) and records the tick time, the publish time and the time the answer k arrives; a cycle is
on time when its answer arrives before the next tick. ``lockstep``: the ping publishes k + 1 as
soon as answer k arrives (as ``motor_sim`` in lockstep) and records the wall time of ``count``
round trips. The pong answers every ping at once with the same stamp. The ping waits until it
sees the pong before step 0, and writes its records (:meth:`Ping.records`) as JSON to ``--out``
when its node is destroyed: ``run_node`` ends the process (``os._exit``) right after that.
"""

from __future__ import annotations

import argparse
import functools
import json
import sys
import threading
import time
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
import rclpy.utilities
from resonant_ctrl.nodes.common import (
    JOINT_NAMES, run_node, set_stamp, stamp_to_ns, STREAM_QOS, stream_qos)
from resonant_ctrl.scheduling import enter_realtime
from sensor_msgs.msg import JointState


#: QoS choices (``stream`` is the graph's in the mode: ``stream_qos(mode)``); the others are for
#: comparison only.
QOS = {
    'stream': STREAM_QOS,
    'volatile': QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE),
    'best_effort': QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                              reliability=ReliabilityPolicy.BEST_EFFORT,
                              durability=DurabilityPolicy.VOLATILE),
}


class Pong(Node):
    """Answer every ``ping`` JointState with a ``pong`` JointState of the same stamp."""

    def __init__(self, qos: QoSProfile = STREAM_QOS) -> None:
        """Wire the topics."""
        super().__init__('bench_pong')
        self.answer = JointState()
        self.answer.name = list(JOINT_NAMES)
        self.answer.effort = [0.0, 0.0, 0.0]
        self.publisher = self.create_publisher(JointState, 'pong', qos)
        self.create_subscription(JointState, 'ping', self._on_ping, qos)

    def _on_ping(self, msg: JointState) -> None:
        answer = self.answer
        answer.header.stamp = msg.header.stamp
        answer.effort = [msg.position[0], msg.position[1], msg.position[2]]
        self.publisher.publish(answer)


class Sink(Node):
    """Take every ``ping`` JointState and count it (a matched reader for in-process timing)."""

    def __init__(self, qos: QoSProfile = STREAM_QOS) -> None:
        """Wire the topic."""
        super().__init__('bench_sink')
        self.count = 0
        self.create_subscription(JointState, 'ping', self._on_ping, qos)

    def _on_ping(self, msg: JointState) -> None:
        self.count += 1


class Ping(Node):
    """Publish states, time the answers (see the module docstring)."""

    def __init__(self, mode: str, count: int, period: float,
                 qos: QoSProfile = STREAM_QOS, timer: str = 'executor',
                 out: str | None = None) -> None:
        """Wire the topics and wait for the pong; the records go to ``out`` at the end."""
        super().__init__('bench_ping')
        self.out = out
        self.mode = mode
        self.timer = timer
        self.count = count
        self.period_ns = int(round(period * 1e9))
        self.exit_code = 0
        self.state = JointState()
        self.state.name = list(JOINT_NAMES)
        self.k = 0
        self.answered = True
        self.late = 0
        self.tick_ns: list[int] = []
        self.publish_ns: list[int] = []
        self.receive: list[tuple[int, int]] = []
        self.start_ns = 0
        self.end_ns = 0
        self.publisher = self.create_publisher(JointState, 'ping', qos)
        self.create_subscription(JointState, 'pong', self._on_pong, qos)
        self.waiting = self.create_timer(0.02, self._wait)
        self.deadline = time.monotonic() + 30.0

    def _wait(self) -> None:
        if (self.publisher.get_subscription_count() < 1
                or self.count_publishers(self.resolve_topic_name('pong')) < 1):
            if time.monotonic() > self.deadline:
                self.get_logger().error('no pong after 30 s')
                self.exit_code = 3
                rclpy.try_shutdown()
            return
        self.waiting.cancel()
        self.start_ns = time.perf_counter_ns()
        if self.mode == 'realtime' and self.timer == 'thread':
            threading.Thread(target=self._loop, daemon=True).start()
        elif self.mode == 'realtime':
            self.create_timer(self.period_ns * 1e-9, self._tick)
        else:
            self._publish()

    def _publish(self) -> None:
        state = self.state
        set_stamp(state.header.stamp, self.k * self.period_ns)
        state.position = [0.1, 0.2, 0.3]
        state.velocity = [0.0, 0.0, 0.0]
        self.publish_ns.append(time.perf_counter_ns())
        self.publisher.publish(state)

    def _tick(self) -> None:
        now = time.perf_counter_ns()
        if self.tick_ns:
            if not self.answered:
                self.late += 1
            self.k += 1
            if self.k >= self.count:
                self._finish(now)
                return
        self.tick_ns.append(now)
        self.answered = False
        self._publish()

    def _loop(self) -> None:
        """Tick from a thread sleeping to absolute deadlines (as ros2_control's loop)."""
        period = self.period_ns
        deadline = time.monotonic_ns()
        while rclpy.ok() and self.end_ns == 0:
            deadline += period
            delay = deadline - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay * 1e-9)
            else:
                deadline = time.monotonic_ns()  # overrun: restart the schedule from now
            self._tick()

    def _on_pong(self, msg: JointState) -> None:
        now = time.perf_counter_ns()
        k = stamp_to_ns(msg.header.stamp) // self.period_ns
        self.receive.append((k, now))
        if self.mode == 'realtime':
            if k == self.k:
                self.answered = True
            return
        if k != self.k:
            return
        self.k += 1
        if self.k >= self.count:
            self._finish(now)
            return
        self._publish()

    def _finish(self, now: int) -> None:
        self.end_ns = now
        rclpy.try_shutdown()

    def records(self) -> dict:
        """
        Return what was measured (times in ns of ``time.perf_counter_ns``).

        ``receive_ns[k]`` is the first arrival of answer k (-1: never), as the probe of
        ``probe_motor_sim.py`` records it.
        """
        receive_ns = [-1] * len(self.publish_ns)
        for k, t in self.receive:
            if 0 <= k < len(receive_ns) and receive_ns[k] < 0:
                receive_ns[k] = t
        return {'mode': self.mode, 'count': self.count, 'period_ns': self.period_ns,
                'start_ns': self.start_ns, 'end_ns': self.end_ns, 'late': self.late,
                'tick_ns': self.tick_ns, 'publish_ns': self.publish_ns,
                'receive_ns': receive_ns}

    def destroy_node(self) -> None:
        """Write the records to ``out`` (if given), then destroy the node."""
        try:
            if self.out:
                with open(self.out, 'w') as stream:
                    json.dump(self.records(), stream)
        finally:
            super().destroy_node()


EXECUTORS = ('events', 'single')


def run_other(factory: Callable[[], Node], argv: list[str], executor: str) -> int:
    """Run a node as ``run_node`` does, on another executor (for comparison only)."""
    rclpy.init(args=argv)
    node = factory()
    if executor == 'single':
        from rclpy.executors import SingleThreadedExecutor
        chosen = SingleThreadedExecutor()
    else:
        raise ValueError(f'unknown executor {executor!r}')
    chosen.add_node(node)
    try:
        while rclpy.ok():
            chosen.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return getattr(node, 'exit_code', 0)


def main(argv: list[str] | None = None) -> int:
    """Run one side of the ping-pong."""
    argv = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('role', choices=('ping', 'pong', 'sink'))
    parser.add_argument('--mode', choices=('realtime', 'lockstep'), default='realtime')
    parser.add_argument('--count', type=int, default=10000)
    parser.add_argument('--period', type=float, default=1e-3)
    parser.add_argument('--out', default=None)
    parser.add_argument('--executor', choices=EXECUTORS, default='events',
                        help='events: run_node as the graph (default); single: '
                             'SingleThreadedExecutor in the same loop (comparison)')
    parser.add_argument('--qos', choices=sorted(QOS), default='stream',
                        help="stream: the graph's QoS in the mode (default: stream_qos, "
                             'best effort in realtime); volatile: STREAM_QOS but volatile; '
                             'best_effort: best effort, volatile, depth 10')
    parser.add_argument('--timer', choices=('executor', 'thread'), default='executor',
                        help='realtime ping: the executor timer as motor_sim (default), or a '
                             'thread sleeping to absolute deadlines (comparison)')
    parser.add_argument('--rt-priority', type=int, default=0,
                        help='SCHED_FIFO priority of every thread, memory locked and the '
                             "garbage collector frozen, as the realtime graph's critical "
                             'pair (resonant_ctrl.scheduling); 0 = normal scheduling')
    args = parser.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    qos = stream_qos(args.mode) if args.qos == 'stream' else QOS[args.qos]
    runner = run_node if args.executor == 'events' else functools.partial(
        run_other, executor=args.executor)
    if args.role in ('pong', 'sink'):
        factory = functools.partial(Pong if args.role == 'pong' else Sink, qos)
    else:
        # The ping writes --out from destroy_node: run_node ends the process after that.
        factory = functools.partial(Ping, args.mode, args.count, args.period, qos, args.timer,
                                    args.out)
    return runner(scheduled(factory, args.rt_priority), argv)


def scheduled(factory: Callable[[], Node], priority: int) -> Callable[[], Node]:
    """Return ``factory`` followed by the realtime graph's scheduling (priority 0: none)."""
    def make() -> Node:
        node = factory()
        if priority:
            status = enter_realtime(priority)
            print(f'[{node.get_name()}] scheduling: {status.summary()}'
                  + ''.join(f'; {r}' for r in status.refused), flush=True)
        return node
    return make


if __name__ == '__main__':
    raise SystemExit(main())
