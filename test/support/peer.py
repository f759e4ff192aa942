"""
The tests' own ROS peer: a publisher and a listener, run as a script, and the messages it sends.

::

    python test/support/peer.py publish --count 2000 --rate 1000 --wait-logger
    python test/support/peer.py listen --topics /a /b --expect 1001 --out received.jsonl

(:data:`SCRIPT`, started with ``support.ros.Process``, each in the test's leased domain).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

#: This script (``python SCRIPT publish|listen ...``).
SCRIPT = str(Path(__file__).resolve())
#: ω0 of the paper's ellipse (0.2 m x 0.1 m at 0.2 m/s) [rad/s].
OMEGA0 = 1.2970467848202847
JOINTS = ['joint1', 'joint2', 'joint3']
#: Topics and types the ``publish`` script sends (the stream topics, then the latched one).
STREAM_TOPICS = {'/joint_states': 'sensor_msgs/msg/JointState',
                 '/tip/reference': 'geometry_msgs/msg/PointStamped',
                 '/tip/actual': 'geometry_msgs/msg/PointStamped'}
LATCHED_TOPIC = '/trajectory/omega0'


# ------------------------------------------------------------------------------------------
# the messages the publisher sends (also what the tests expect)

def joint_state(k: int) -> JointState:
    """Return the k-th JointState of the publisher (stamp k ms)."""
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    msg.name = list(JOINTS)
    msg.position = [k * 1e-3, 0.5 - k * 1e-4, 0.25 + k * 1e-5]
    msg.velocity = [1e-3, -1e-4, 1e-5]
    return msg


def tip_point(k: int, actual: bool) -> PointStamped:
    """Return the k-th reference (``actual=False``) or actual tip point (stamp k ms)."""
    msg = PointStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 1_000_000, 1_000_000_000)
    msg.header.frame_id = 'base_link'
    offset = 1e-5 if actual else 0.0
    msg.point.x, msg.point.y, msg.point.z = 0.2 + k * 1e-4 + offset, 0.5 - k * 1e-4, 0.2
    return msg


def _stream_message(topic: str, k: int):
    if topic.startswith('/tip/'):
        return tip_point(k, actual=topic == '/tip/actual')
    return joint_state(k)  # /joint_states, and any other topic (benchmarks)


# ------------------------------------------------------------------------------------------
# scripts

def _publish(args: argparse.Namespace) -> int:
    from diagnostic_msgs.msg import DiagnosticArray
    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from resonant_ctrl.nodes.common import DIAGNOSTICS_QOS, LATCHED_QOS, STREAM_QOS

    rclpy.init(args=[])
    node = rclpy.create_node('test_publisher')
    topics = args.topics or list(STREAM_TOPICS)
    types = {t: PointStamped if t.startswith('/tip/') else JointState for t in topics}
    latched = node.create_publisher(Float64, LATCHED_TOPIC, LATCHED_QOS)
    latched.publish(Float64(data=OMEGA0))
    publishers = [(t, node.create_publisher(types[t], t, STREAM_QOS)) for t in topics]
    counts: dict[str, int] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            for value in status.values:
                if value.key == 'received' and ': /' in status.name:
                    counts[status.name.split(': ', 1)[1]] = int(value.value)

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics, DIAGNOSTICS_QOS)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + args.timeout
    while any(p.get_subscription_count() < args.subscribers for _, p in publishers):
        if time.monotonic() > deadline:
            print('SUBSCRIBER_TIMEOUT', flush=True)
            return 1
        executor.spin_once(timeout_sec=0.02)
    # The publisher sees the match before the subscriber does: let the other side complete it.
    settle = time.monotonic() + 0.5
    while time.monotonic() < settle:
        executor.spin_once(timeout_sec=0.02)
    print('MATCHED', flush=True)
    period = 1.0 / args.rate
    start = time.perf_counter()
    messages = [[_stream_message(t, k) for t, _ in publishers] for k in range(args.count)]
    for k in range(args.count):
        target = start + k * period
        while True:
            remaining = target - time.perf_counter()
            if remaining <= 0:
                break
            if remaining > 0.0004:
                time.sleep(remaining - 0.0003)
        for (_, publisher), msg in zip(publishers, messages[k]):
            publisher.publish(msg)
        if (k + 1) % 100 == 0:
            print(f'PUBLISHED {k + 1}', flush=True)
    for _, publisher in publishers:
        publisher.wait_for_all_acked(Duration(seconds=5))
    print(f'DONE {args.count} in {time.perf_counter() - start:.3f} s', flush=True)
    if args.wait_logger:
        expected = {t: args.count for t in topics}
        expected[LATCHED_TOPIC] = 1
        deadline = time.monotonic() + args.timeout
        while any(counts.get(t, 0) < n for t, n in expected.items()):
            if time.monotonic() > deadline:
                print(f'LOGGER_TIMEOUT {counts}', flush=True)
                return 1
            executor.spin_once(timeout_sec=0.05)
        print(f'LOGGER_HAS_ALL {json.dumps(counts, sort_keys=True)}', flush=True)
    if args.linger:
        time.sleep(args.linger)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _listen(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from resonant_ctrl.nodes.common import message_class

    rclpy.init(args=[])
    node = rclpy.create_node('test_listener')
    received: list[tuple[str, int, bytes]] = []
    for spec in args.topics:
        topic, type_name, durability = spec.split(':')
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=(DurabilityPolicy.TRANSIENT_LOCAL if durability == 'tl'
                                     else DurabilityPolicy.VOLATILE))

        def callback(data: bytes, info: dict, topic: str = topic) -> None:
            received.append((topic, info['source_timestamp'], data))

        node.create_subscription(message_class(type_name), topic, callback, qos, raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    print('READY', flush=True)
    topics = [spec.split(':')[0] for spec in args.topics]
    publishers: dict[str, list[int]] = {}

    def note_publishers() -> None:
        # The publishers' offered durability, while they exist (when data came in).
        for topic in topics:
            if topic not in publishers and any(r[0] == topic for r in received[-50:]):
                infos = node.get_publishers_info_by_topic(topic)
                if infos:
                    publishers[topic] = [int(i.qos_profile.durability.value) for i in infos]

    deadline = time.monotonic() + args.timeout
    while len(received) < args.expect and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        if len(publishers) < len(topics):
            note_publishers()
    end = time.monotonic() + args.settle
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    with open(args.out, 'w', encoding='utf-8') as out:
        out.write(json.dumps({'publisher_durability': publishers}) + '\n')
        for topic, source, data in received:
            out.write(json.dumps({'topic': topic, 'source_ns': source,
                                  'data': data.hex()}) + '\n')
    print(f'RECEIVED {len(received)}', flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the ``publish`` or ``listen`` script."""
    parser = argparse.ArgumentParser(prog='peer.py')
    commands = parser.add_subparsers(dest='command', required=True)
    pub = commands.add_parser('publish', help='publish the stream topics and the latched ω0')
    pub.add_argument('--count', type=int, default=2000)
    pub.add_argument('--rate', type=float, default=1000.0)
    pub.add_argument('--topics', nargs='*', default=None)
    pub.add_argument('--subscribers', type=int, default=1)
    pub.add_argument('--wait-logger', action='store_true',
                     help='after publishing, wait until /diagnostics of mcap_logger reports '
                          'every message received')
    pub.add_argument('--timeout', type=float, default=20.0)
    pub.add_argument('--linger', type=float, default=0.0)
    pub.set_defaults(run=_publish)
    sub = commands.add_parser('listen', help='record raw messages with source timestamps')
    sub.add_argument('--topics', nargs='+', required=True, metavar='TOPIC:TYPE:tl|vol')
    sub.add_argument('--expect', type=int, required=True)
    sub.add_argument('--out', required=True)
    sub.add_argument('--timeout', type=float, default=20.0)
    sub.add_argument('--settle', type=float, default=0.3)
    sub.set_defaults(run=_listen)
    args = parser.parse_args(argv)
    return args.run(args)


if __name__ == '__main__':
    sys.exit(main())
