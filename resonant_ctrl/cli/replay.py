"""
``resonant-ctrl replay BAG``: republish recorded topics with their recorded timing.

The messages go out as the serialized bytes stored in the bag (``publisher.publish(bytes)``:
nothing is decoded), in log-time order, each at ``start + (log_time - first log time) / rate``
of wall time, re-offering the QoS recorded for its topic
(``resonant_ctrl.bag.qos.replay_offer``: transient local when every recorded publisher was,
best effort when none was reliable). ``--clock`` publishes ``/clock`` from the recording's
log times (the recorded ``/clock`` topic is then left out).

Exit status: 0 done (or interrupted), 2 for a path that is not a bag, unknown topics (named)
or a message type that is not installed, 1 for other failures. Runnable on its own:
``python -m resonant_ctrl.cli.replay BAG``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import signal
import sys
import time
from typing import Any
import warnings

from resonant_ctrl.bag.qos import (
    DURABILITY, HISTORY, QosProfileData, RELIABILITY, replay_offer)
from resonant_ctrl.bag.reader import BagReader, BagReadError
from resonant_ctrl.graph.plan import LIVE_PORT

#: Default publisher history depth when the bag does not know the recorded one.
DEFAULT_DEPTH = 1000
#: The replayed ``/clock`` (``--clock``).
CLOCK_QOS = QosProfileData(history=HISTORY['keep_last'], depth=100,
                           reliability=RELIABILITY['reliable'], durability=DURABILITY['volatile'])


def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not value > 0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'must be > 0 and finite, got {text}')
    return value


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not value >= 0 or value == float('inf'):
        raise argparse.ArgumentTypeError(f'must be >= 0 and finite, got {text}')
    return value


#: Pause after the subscribers are matched, for the subscriber side of each match [s].
_MATCH_SETTLE_S = 0.3


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """
    Add the ``replay`` subcommand to an argparse subparsers object.

    Parameters
    ----------
    subparsers
        The result of ``ArgumentParser.add_subparsers()``.

    Returns
    -------
    argparse.ArgumentParser
        The subcommand's parser (its default ``handler`` is :func:`run`).

    """
    parser = subparsers.add_parser(
        'replay', help='republish the topics of a recorded bag with their recorded timing',
        description='Republish the recorded topics of a rosbag2 MCAP bag (directory or .mcap '
                    'file) as raw serialized messages, in log-time order, with the recorded '
                    'timing and QoS.')
    _configure(parser)
    return parser


def _configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('bag', type=Path, help='bag directory or .mcap file')
    parser.add_argument('--rate', type=_positive, default=1.0, metavar='R',
                        help='playback speed factor (2 = twice as fast; default 1)')
    parser.add_argument('--topics', nargs='+', default=None, metavar='TOPIC',
                        help='replay only these topics (default: all)')
    parser.add_argument('--loop', action='store_true',
                        help='start again at the beginning after the last message')
    parser.add_argument('--clock', type=_positive, nargs='?', const=100.0, default=None,
                        metavar='HZ', help='publish /clock (rosgraph_msgs/Clock) with the '
                        'recording time, HZ times per second of wall time (default 100); the '
                        'recorded /clock topic is then not replayed')
    parser.add_argument('--delay', type=_non_negative, default=0.5, metavar='S',
                        help='wait this long after creating the publishers, for discovery '
                        '(default 0.5 s)')
    parser.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='before the first message, wait until every replayed topic has '
                        'at least N subscribers (default 0: do not wait)')
    parser.add_argument('--wait-timeout', type=_positive, default=30.0, metavar='S',
                        help='give up waiting for subscribers after S seconds (default 30)')
    parser.add_argument('--queue-depth', type=int, default=DEFAULT_DEPTH, metavar='N',
                        help='publisher history depth where the bag does not record one '
                        f'(default {DEFAULT_DEPTH})')
    parser.add_argument('--live', type=int, nargs='?', const=LIVE_PORT, default=None,
                        metavar='PORT',
                        help='serve the replay live to Foxglove: the live_view node in the '
                             "bag's namespace, with its arm (ws://127.0.0.1:PORT, default "
                             f"{LIVE_PORT}; 0 = any free port); the clients' time follows "
                             'the recorded stamps (docs/visualisation.md)')
    parser.add_argument('--quiet', action='store_true', help='print only errors')
    parser.set_defaults(handler=run)


def _error(text: str) -> int:
    print(f'resonant-ctrl replay: error: {text}', file=sys.stderr)
    return 2


class _Player:
    """The rclpy side of a replay: one node, a raw publisher per topic, the clock."""

    def __init__(self, topics: dict[str, Any], args: argparse.Namespace) -> None:
        import rclpy
        from resonant_ctrl.nodes.common import rclpy_qos
        from resonant_ctrl.nodes.common import message_class, stop_requested

        from rclpy.signals import SignalHandlerOptions

        self.rclpy = rclpy
        self.stop_requested = stop_requested
        classes = {}
        for name, info in topics.items():
            try:
                classes[name] = message_class(info.type_name)
            except ValueError as err:
                raise LookupError(f'cannot replay {name}: {err}') from None
        # Not rclpy's handlers: they invalidate the context from the signal, under a publish.
        rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('replay', start_parameter_services=False)
        self.publishers = {}
        for name, info in topics.items():
            qos = rclpy_qos(replay_offer(info.qos, args.queue_depth))
            self.publishers[name] = self.node.create_publisher(classes[name], name, qos)
        self.clock_publisher = None
        if args.clock is not None:
            from rosgraph_msgs.msg import Clock
            self.clock_type = Clock
            self.clock_publisher = self.node.create_publisher(Clock, '/clock',
                                                              rclpy_qos(CLOCK_QOS))

    def ok(self) -> bool:
        return not self.stop_requested() and self.rclpy.ok()

    def wait_for_subscribers(self, count: int, timeout: float) -> list[str]:
        """Wait until every publisher has ``count`` subscribers; return the topics short."""
        deadline = time.monotonic() + timeout
        while True:
            short = [name for name, pub in self.publishers.items()
                     if pub.get_subscription_count() < count]
            if not short or time.monotonic() >= deadline or not self.ok():
                return short
            time.sleep(0.02)

    def publish_clock(self, nanoseconds: int) -> None:
        msg = self.clock_type()
        msg.clock.sec, msg.clock.nanosec = divmod(nanoseconds, 1_000_000_000)
        assert self.clock_publisher is not None
        self.clock_publisher.publish(msg)

    def close(self, ack_timeout: float = 2.0) -> None:
        """Wait until the subscribers acknowledged what was published, then shut down."""
        from rclpy.duration import Duration
        deadline = time.monotonic() + ack_timeout
        try:
            # A reliable message still in flight is lost when its publisher goes.
            for publisher in [*self.publishers.values(), self.clock_publisher]:
                left = deadline - time.monotonic()
                if publisher is not None and left > 0 and self.ok():
                    publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
            self.node.destroy_node()
        finally:
            self.rclpy.try_shutdown()


def _replay_once(reader: BagReader, player: _Player, names: list[str], rate: float,
                 clock_hz: float | None) -> tuple[int, bool]:
    """Publish one pass of the bag; return (messages published, interrupted)."""
    publishers = player.publishers
    clock_period = 1.0 / clock_hz if clock_hz else 0.0
    first_log = None
    wall0 = 0.0
    next_clock = 0.0
    count = 0
    sleep, now = time.sleep, time.monotonic
    for message in reader.messages(names, log_time_order=True):
        if first_log is None:
            first_log = message.log_time
            wall0 = now()
            if clock_hz:
                player.publish_clock(first_log)
                next_clock = wall0 + clock_period
        target = wall0 + (message.log_time - first_log) * 1e-9 / rate
        while True:
            current = now()
            if clock_hz and next_clock <= current and next_clock <= target:
                # The recording time at this wall time, never past the next message.
                bag_ns = first_log + int((current - wall0) * rate * 1e9)
                player.publish_clock(min(bag_ns, message.log_time))
                next_clock += clock_period
                if next_clock <= current:  # fell behind: no burst of clocks
                    next_clock = current + clock_period
                continue
            if target <= current:
                break
            wake = min(target, next_clock) if clock_hz else target
            sleep(min(wake - current, 0.1))
            if not player.ok():
                return count, True
        data = message.data
        publishers[message.topic].publish(data if isinstance(data, bytes) else bytes(data))
        count += 1
    if clock_hz and first_log is not None:
        player.publish_clock(reader.end_ns)
    return count, not player.ok()


def run(args: argparse.Namespace) -> int:
    """
    Run ``replay`` with parsed arguments.

    Parameters
    ----------
    args
        ``bag``, ``rate``, ``topics``, ``loop``, ``clock``, ``delay``,
        ``wait_for_subscribers``, ``wait_timeout``, ``queue_depth``, ``quiet``.

    Returns
    -------
    int
        Exit status: 0 done or interrupted, 2 not a bag / unknown topics / type not
        installed / subscribers missing, 1 other errors.

    """
    from resonant_ctrl.nodes.common import handle_stop_signals
    handle_stop_signals()  # the replay stops at its next message and shuts down itself
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter('always')
        try:
            reader = BagReader(args.bag)
        except BagReadError as err:
            return _error(str(err))
    for warning in caught:
        print(f'resonant-ctrl replay: warning: {warning.message}', file=sys.stderr)
    if args.topics is not None:
        unknown = sorted(set(args.topics) - set(reader.topics))
        if unknown:
            return _error(f'bag {args.bag} has no topic(s) {", ".join(unknown)} (it has: '
                          f'{", ".join(sorted(reader.topics)) or "no topics"})')
        names = list(dict.fromkeys(args.topics))
    else:
        names = sorted(reader.topics)
    if args.clock is not None and '/clock' in names:
        names.remove('/clock')
        if not args.quiet:
            print('replay: --clock given: the recorded /clock is not replayed', file=sys.stderr)
    if args.queue_depth < 1:
        return _error(f'--queue-depth must be >= 1, got {args.queue_depth}')
    if not names:
        return _error(f'nothing to replay from {args.bag}')
    live = None
    if args.live is not None:
        try:
            live = _start_live_view(reader, args.live)
        except (ValueError, RuntimeError) as err:
            return _error(str(err))
    try:
        return _replay(reader, names, args)
    finally:
        if live is not None:
            _stop_live_view(live)


def _start_live_view(reader: BagReader, port: int) -> Any:
    """
    Start the live view of a replay: in the bag's namespace, with the recorded arm.

    Returns the process once it serves (its lines go on to stderr).

    Raises
    ------
    ValueError
        If the port is taken.
    RuntimeError
        If the live view does not start.

    """
    import subprocess
    import tempfile
    import threading
    from resonant_ctrl.config.record import recorded_run_config, RUN_CONFIG_RECORD
    from resonant_ctrl.graph.plan import check_live_port, graph_remaps
    from resonant_ctrl.params import LIVE_VIEW
    import yaml

    check_live_port('127.0.0.1', port)
    record = reader.metadata_records().get(RUN_CONFIG_RECORD, {})
    config = recorded_run_config(record) if record else None
    namespace = record.get('namespace', '/') or '/'
    values: dict[str, Any] = {'port': port}
    if config is not None:  # the arm the recording was made with
        ik = config.values('ik')
        values.update({spec.name: ik[spec.name] for spec in LIVE_VIEW if spec.name in ik})
    params = Path(tempfile.mkdtemp(prefix='resonant_ctrl_live_')) / 'live_view.yaml'
    params.write_text(yaml.safe_dump({'/**/live_view': {'ros__parameters': values}}))
    command = [sys.executable, '-m', 'resonant_ctrl.nodes.live_view', '--ros-args',
               '-r', f'__ns:={namespace}', '--params-file', str(params)]
    for topic, target in graph_remaps(namespace):
        command[4:4] = ['-r', f'{topic}:={target}']
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               stdin=subprocess.DEVNULL, text=True, bufsize=1)
    assert process.stdout is not None
    for line in process.stdout:
        print(f'[live_view] {line.rstrip()}', file=sys.stderr)
        if 'serving ws://' in line:
            break
    else:
        process.wait()
        raise RuntimeError(f'the live view did not start (exit {process.returncode})')

    def echo(stream: Any) -> None:
        for line in stream:
            print(f'[live_view] {line.rstrip()}', file=sys.stderr)
    threading.Thread(target=echo, args=(process.stdout,), daemon=True).start()
    return process


def _stop_live_view(process: Any) -> None:
    import subprocess
    process.send_signal(signal.SIGINT)
    try:
        process.wait(10.0)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def _replay(reader: BagReader, names: list[str], args: argparse.Namespace) -> int:
    """Replay ``names`` of ``reader`` as ``args`` say; return the exit status."""
    try:
        player = _Player({name: reader.topics[name] for name in names}, args)
    except LookupError as err:
        return _error(str(err))
    total = 0
    started = time.monotonic()
    try:
        if args.delay:
            time.sleep(args.delay)
        if args.wait_for_subscribers > 0:
            short = player.wait_for_subscribers(args.wait_for_subscribers, args.wait_timeout)
            if short:
                if not player.ok():
                    return 0
                return _error(f'no {args.wait_for_subscribers} subscriber(s) after '
                              f'{args.wait_timeout:g} s on {", ".join(short)}')
            # The publisher sees the match before the subscriber does: give the other side a
            # moment, or the first messages on a volatile topic can still be missed.
            time.sleep(_MATCH_SETTLE_S)
        if not args.quiet:
            span = (reader.end_ns - reader.start_ns) * 1e-9
            print(f'replay: {args.bag}: {sum(reader.topics[n].count for n in names)} messages '
                  f'on {len(names)} topic(s), {span:.3f} s at rate {args.rate:g}'
                  f'{" (looping)" if args.loop else ""}', file=sys.stderr)
        while True:
            count, interrupted = _replay_once(reader, player, names, args.rate, args.clock)
            total += count
            if interrupted or not args.loop or count == 0:
                break
    except BagReadError as err:
        print(f'resonant-ctrl replay: error: {err}', file=sys.stderr)
        return 1
    finally:
        player.close()
    if not args.quiet:
        print(f'replay: published {total} messages in {time.monotonic() - started:.3f} s',
              file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    """
    Run ``replay`` as a program of its own.

    Parameters
    ----------
    argv
        Arguments without the program name; ``sys.argv[1:]`` by default.

    Returns
    -------
    int
        Exit status.

    """
    parser = argparse.ArgumentParser(
        prog='resonant-ctrl replay',
        description='Republish the topics of a recorded bag with their recorded timing.')
    _configure(parser)
    return run(parser.parse_args(argv))


if __name__ == '__main__':
    sys.exit(main())
