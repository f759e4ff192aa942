"""
What a ROS user attaches to a running graph, as separate processes at normal priority.

::

    python test/support/probes.py hz --topic /joint_states --out hz.json
    python test/support/probes.py params --node /controller --out params.json
    python test/support/probes.py churn --period 1.0 --out churn.json
    python test/support/probes.py echo --topic /diagnostics --out echo.json
    python test/support/probes.py foxglove --port 8765 --out foxglove.json

``hz`` is ``ros2 topic hz``: a subscription with the QoS the tool chooses for the publishers it
finds (best effort when any of them is, as ``qos_profile_sensor_data``), every message
deserialised in a Python callback. ``params`` is ``ros2 param get/set/list/describe`` and
``ros2 service call NODE/reset`` (``--reset``: it restarts the controllers from zero): each round
is a new participant (as the command line without its daemon), which waits for the node's
services, then calls each once and times the answer; the set writes the value it has just
read, so the run is not re-tuned. A call still open when the probe is stopped is not counted.
``churn`` is a participant that joins and leaves every period, with a node, a subscription of
the topic and a parameter client. ``echo`` is ``ros2 topic echo /diagnostics``. ``foxglove``
is the Foxglove app on the live view (``run --live PORT``): a protocol client subscribed to
every channel it offers. Each probe runs
until SIGINT or SIGTERM, then writes its figures as JSON to ``--out`` and prints ``PROBE
DONE``. It prints ``PROBE READY`` once it runs (``hz``, ``echo``: once a publisher is matched).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import signal
import sys
import time
from typing import Any, Callable

#: This script (``python SCRIPT hz|params|churn|echo ...``).
SCRIPT = str(Path(__file__).resolve())
#: How long a service call or a wait for a service may take before it counts as unanswered [s]
#: by default (the command line's own wait for a node's services is 5 s).
CALL_TIMEOUT = 5.0


class _Stop:
    requested = False


def _on_signal(signum: int, frame: Any) -> None:
    _Stop.requested = True


def _install_signals() -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)


def _write(path: str, result: dict[str, Any]) -> None:
    Path(path).write_text(json.dumps(result, indent=1, sort_keys=True), encoding='utf-8')
    print('PROBE DONE', flush=True)


def _init() -> Any:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    context = rclpy.Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    return context


def _participant(name: str) -> tuple[Any, Any, Any]:
    """Return a new context (a participant of its own), a node in it and its executor."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    context = _init()
    node = rclpy.create_node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return context, node, executor


def _leave(context: Any, node: Any, executor: Any) -> None:
    """Destroy the node and leave: the participant goes."""
    node.destroy_node()
    executor.shutdown()
    context.try_shutdown()


def _tool_qos(node: Any, topic: str) -> Any:
    """Return the QoS ``ros2 topic hz/echo`` choose: best effort if a publisher offers it."""
    from rclpy.qos import (DurabilityPolicy, QoSProfile, ReliabilityPolicy,
                           qos_profile_sensor_data)
    infos = node.get_publishers_info_by_topic(topic)
    if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
        return qos_profile_sensor_data
    profile = QoSProfile(depth=10)
    if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                     for i in infos):
        profile.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return profile


def _wait_publishers(node: Any, executor: Any, topic: str, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not _Stop.requested and time.monotonic() < deadline:
        if node.count_publishers(topic):
            return True
        executor.spin_once(timeout_sec=0.05)
    return False


def _subscribe_and_count(args: argparse.Namespace, on_message: Callable[[Any], None]) -> int:
    from resonant_ctrl.nodes.common import message_class

    context, node, executor = _participant(f'probe_{args.command}')
    found = _wait_publishers(node, executor, args.topic, args.timeout)
    received = {'count': 0, 'first': None, 'last': None}
    if found:
        msg_type = message_class(args.type)

        def callback(msg: Any) -> None:
            now = time.monotonic()
            received['count'] += 1
            received['first'] = received['first'] or now
            received['last'] = now
            on_message(msg)

        node.create_subscription(msg_type, args.topic, callback, _tool_qos(node, args.topic))
        print('PROBE READY', flush=True)
    while found and not _Stop.requested:
        executor.spin_once(timeout_sec=0.1)
    span = (received['last'] or 0.0) - (received['first'] or 0.0)
    result = {'topic': args.topic, 'matched': found, 'received': received['count'],
              'rate_hz': (received['count'] - 1) / span if span > 0 else 0.0}
    _leave(context, node, executor)
    _write(args.out, result)
    return 0 if found else 1


def _hz(args: argparse.Namespace) -> int:
    # ros2 topic hz keeps a window of arrival times; deserialising the message is the
    # costlier part of what a Python tool does per message.
    window: list[float] = []

    def on_message(msg: Any) -> None:
        window.append(time.monotonic())
        if len(window) > 10000:
            del window[:5000]

    return _subscribe_and_count(args, on_message)


def _echo(args: argparse.Namespace) -> int:
    try:  # what ros2 topic echo does with each message, where the package is installed
        from rosidl_runtime_py import message_to_yaml as render
    except ImportError:
        render = repr
    return _subscribe_and_count(args, render)


def _params(args: argparse.Namespace) -> int:
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    from std_srvs.srv import Trigger

    _install_signals()
    calls: dict[str, list[float | None]] = {
        'wait': [], 'get': [], 'set': [], 'list': [], 'describe': [], 'reset': []}
    failures: list[str] = []
    print('PROBE READY', flush=True)
    rounds = 0
    while not _Stop.requested:
        round_start = time.monotonic()
        context, node, executor = _participant(f'probe_params_{rounds}')
        client = AsyncParameterClient(node, args.node)
        reset = node.create_client(Trigger, f'{args.node}/reset')

        def timed(name: str, call: Callable[[], Any]) -> Any:
            start = time.monotonic()
            future = call()
            while (not future.done() and not _Stop.requested
                   and time.monotonic() - start < args.timeout):
                executor.spin_once(timeout_sec=0.01)
            if not future.done():
                if not _Stop.requested:  # a stop (the graph ends) interrupts, no failure
                    calls[name].append(None)
                    failures.append(f'round {rounds}: {name} unanswered after '
                                    f'{args.timeout:g} s')
                return None
            calls[name].append(time.monotonic() - start)
            return future.result()

        start = time.monotonic()
        ready = False
        while time.monotonic() - start < args.timeout and not ready and not _Stop.requested:
            ready = client.services_are_ready() and reset.service_is_ready()
            executor.spin_once(timeout_sec=0.01)
        if ready:
            calls['wait'].append(time.monotonic() - start)
        elif not _Stop.requested:
            calls['wait'].append(None)
            failures.append(f'round {rounds}: services of {args.node} not found after '
                            f'{args.timeout:g} s')
        if ready:
            got = timed('get', lambda: client.get_parameters([args.name]))
            timed('list', lambda: client.list_parameters([], 1))
            timed('describe', lambda: client.describe_parameters([args.name]))
            if got is not None and got.values:
                value = parameter_value_to_python(got.values[0])
                answer = timed('set', lambda: client.set_parameters(
                    [Parameter(args.name, value=value)]))
                if answer is not None and not answer.results[0].successful:
                    failures.append(f'round {rounds}: set refused: {answer.results[0].reason}')
            if args.reset:
                timed('reset', lambda: reset.call_async(Trigger.Request()))
        _leave(context, node, executor)
        rounds += 1
        remaining = args.period - (time.monotonic() - round_start)
        end = time.monotonic() + max(0.0, remaining)
        while not _Stop.requested and time.monotonic() < end:
            time.sleep(0.05)
    answered = {k: [t for t in v if t is not None] for k, v in calls.items()}
    result = {'node': args.node, 'rounds': rounds, 'failures': failures,
              'calls': {k: len(v) for k, v in calls.items()},
              'unanswered': {k: sum(t is None for t in v) for k, v in calls.items()},
              'max_s': {k: max(v) if v else None for k, v in answered.items()},
              'times_s': answered}
    _write(args.out, result)
    return 0


def _churn(args: argparse.Namespace) -> int:
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState

    _install_signals()
    print('PROBE READY', flush=True)
    joins = 0
    while not _Stop.requested:
        start = time.monotonic()
        context, node, executor = _participant(f'probe_churn_{joins}')
        node.create_subscription(JointState, args.topic, lambda _: None,
                                 qos_profile_sensor_data)
        AsyncParameterClient(node, args.node)
        while not _Stop.requested and time.monotonic() - start < args.period / 2:
            executor.spin_once(timeout_sec=0.05)
        _leave(context, node, executor)
        joins += 1
        while not _Stop.requested and time.monotonic() - start < args.period:
            time.sleep(0.05)
    _write(args.out, {'joins': joins, 'period_s': args.period})
    return 0


def _foxglove(args: argparse.Namespace) -> int:
    """Be a Foxglove client of the live view, subscribed to every channel, counting messages."""
    import time
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from support.foxglove import FoxgloveClient
    _install_signals()
    deadline = time.monotonic() + args.timeout
    client = None
    while client is None and not _Stop.requested:
        try:
            client = FoxgloveClient(f'ws://127.0.0.1:{args.port}', timeout=5.0)
        except OSError:
            if time.monotonic() > deadline:
                _write(args.out, {'connected': False, 'received': 0})
                return 1
            time.sleep(0.2)
    if client is None:
        _write(args.out, {'connected': False, 'received': 0})
        return 0
    with client:
        client.wait_for(lambda: '/tf' in client.channels, args.timeout, 'advertisements')
        client.subscribe(sorted(client.channels))
        print('PROBE READY', flush=True)
        client.wait_for(lambda: _Stop.requested, 1e9, 'the stop')
        counts = {topic: len(messages) for topic, messages in client.messages.items()}
    _write(args.out, {'connected': True, 'received': sum(counts.values()), 'topics': counts,
                      'times': len(client.times)})
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run one probe until SIGINT or SIGTERM."""
    parser = argparse.ArgumentParser(prog='probes.py')
    commands = parser.add_subparsers(dest='command', required=True)
    for name in ('hz', 'echo'):
        sub = commands.add_parser(name)
        sub.add_argument('--topic', default='/joint_states' if name == 'hz' else '/diagnostics')
        sub.add_argument('--type', default='sensor_msgs/msg/JointState' if name == 'hz'
                         else 'diagnostic_msgs/msg/DiagnosticArray')
        sub.add_argument('--timeout', type=float, default=60.0,
                         help='how long to wait for a publisher [s]')
        sub.add_argument('--out', required=True)
    sub = commands.add_parser('params')
    sub.add_argument('--node', default='/controller')
    sub.add_argument('--name', default='joint2.lambda')
    sub.add_argument('--period', type=float, default=2.0)
    sub.add_argument('--reset', action='store_true', help='also call NODE/reset')
    sub.add_argument('--timeout', type=float, default=CALL_TIMEOUT,
                     help='a call or a wait for the services unanswered this long fails [s]')
    sub.add_argument('--out', required=True)
    sub = commands.add_parser('churn')
    sub.add_argument('--topic', default='/joint_states')
    sub.add_argument('--node', default='/controller')
    sub.add_argument('--period', type=float, default=1.0)
    sub.add_argument('--out', required=True)
    sub = commands.add_parser('foxglove')
    sub.add_argument('--port', type=int, default=8765)
    sub.add_argument('--timeout', type=float, default=60.0,
                     help='how long to wait for the server [s]')
    sub.add_argument('--out', required=True)
    args = parser.parse_args(argv)
    if args.command in ('hz', 'echo'):
        _install_signals()
    return {'hz': _hz, 'echo': _echo, 'params': _params, 'churn': _churn,
            'foxglove': _foxglove}[args.command](args)


if __name__ == '__main__':
    sys.exit(main())
