"""Shared node plumbing: parameter declaration from the spec table, QoS, stamps, ``main``."""

from __future__ import annotations

import importlib
import math
import os
import signal
import sys
import threading
import time
import traceback
from typing import Any, Callable, Iterator, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from resonant_ctrl.bag import qos
from resonant_ctrl.bag.qos import QosProfileData
from resonant_ctrl.bag.recorder import Received, Take
from resonant_ctrl.config import check_node_arguments
from resonant_ctrl.config.node_args import rename_deprecated_arguments
from resonant_ctrl.graph.transport import graph_transport
from resonant_ctrl.monitoring import JOINT_NAMES as _JOINT_NAMES
from resonant_ctrl.params import ParamSpec, spec_table
from resonant_ctrl.scheduling import (
    collect_garbage, enter_realtime, parse_cpus, RealtimeStatus)
from resonant_ctrl.status import format_scheduling


def rclpy_qos(profile: QosProfileData) -> QoSProfile:
    """
    Return the rclpy profile of a :class:`~resonant_ctrl.bag.qos.QosProfileData`.

    The one place the nodes, the recorder and replay build an rclpy profile: history, depth,
    reliability and durability are taken; deadline, lifespan and liveliness stay rmw's
    defaults (no profile of the graph sets them).
    """
    return QoSProfile(history=HistoryPolicy(profile.history), depth=profile.depth,
                      reliability=ReliabilityPolicy(profile.reliability),
                      durability=DurabilityPolicy(profile.durability))


#: The graph's profiles (what each is for: :mod:`resonant_ctrl.bag.qos`).
STREAM_QOS = rclpy_qos(qos.STREAM)
LATCHED_QOS = rclpy_qos(qos.LATCHED)
REALTIME_STREAM_QOS = rclpy_qos(qos.REALTIME_STREAM)
SAMPLED_QOS = rclpy_qos(qos.SAMPLED)
DIAGNOSTICS_QOS = rclpy_qos(qos.DIAGNOSTICS)
DESIGNS_QOS = rclpy_qos(qos.DESIGNS)
_STREAM_QOS = {qos.STREAM: STREAM_QOS, qos.REALTIME_STREAM: REALTIME_STREAM_QOS}

JOINT_NAMES = _JOINT_NAMES


def stream_qos(mode: str) -> QoSProfile:
    """Return the rclpy QoS of the 1 kHz streams in ``mode`` (``qos.stream_profile``)."""
    return _STREAM_QOS[qos.stream_profile(mode)]


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """
    Return the ROS parameter descriptor of ``spec`` (description, range, read-only).

    Typing is dynamic so that a value of the wrong type reaches :meth:`ParamSpec.validate`,
    whose message names the parameter, the value and what is allowed (rclpy's own type check
    names neither), and an integer is accepted for a float.

    A bound that excludes ``low`` (``exclusive_low``) starts the range at the next value above
    it (a float's next float, an integer's successor), so that ``ros2 param describe`` shows no
    minimum that is refused, and ``additional_constraints`` says ``> low``.
    """
    desc = ParameterDescriptor(
        description=f'{spec.description}; {spec.allowed()}', read_only=spec.read_only,
        dynamic_typing=True)
    if spec.exclusive_low and spec.low is not None:
        desc.additional_constraints = f'> {spec.low:g}'
    if spec.kind is float and spec.low is not None and spec.high is not None:
        low = float(spec.low)
        desc.floating_point_range = [FloatingPointRange(
            from_value=math.nextafter(low, math.inf) if spec.exclusive_low else low,
            to_value=float(spec.high), step=0.0)]
    elif spec.kind is int and spec.low is not None and spec.high is not None:
        desc.integer_range = [IntegerRange(
            from_value=math.floor(spec.low) + 1 if spec.exclusive_low else int(spec.low),
            to_value=int(spec.high), step=1)]
    return desc


def declare_parameters(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """
    Declare every spec on ``node`` and return the validated values, keyed by name.

    Raises
    ------
    ValueError
        If a value given at start-up (params file, ``-p``) is out of its spec.

    """
    values = {}
    for spec in specs:
        parameter = node.declare_parameter(spec.name, spec.default, descriptor(spec))
        values[spec.name] = spec.validate(parameter.value)
    return values


class ParameterGuard:
    """
    Validate run-time parameter changes against the specs, then against a node-level check.

    ``check(updated_values) -> None`` may raise ``ValueError``; the change is then rejected with
    that reason and the old values stay. On success ``values`` holds the new set.
    """

    def __init__(self, node: Node, specs: Sequence[ParamSpec], values: dict[str, Any],
                 check: Callable[[dict[str, Any]], None] | None = None) -> None:
        """Register the on-set-parameters callback on ``node``."""
        self.specs = spec_table(specs)
        self.values = values
        self.check = check
        self.node = node
        self.rejected = 0
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, parameters: list) -> SetParametersResult:
        updated = dict(self.values)
        try:
            for parameter in parameters:
                spec = self.specs.get(parameter.name)
                if spec is None:
                    continue  # use_sim_time and other built-ins
                updated[parameter.name] = spec.validate(parameter.value)
        except ValueError as error:
            return self._reject(str(error))
        if self.check is not None:
            try:
                self.check(updated)
            except ValueError as error:  # valid values, but no valid design (or path) with them
                change = ', '.join(f'{p.name} = {p.value!r}' for p in parameters)
                return self._reject(f'{change} refused: {error}')
        self.values.clear()
        self.values.update(updated)
        return SetParametersResult(successful=True)

    def _reject(self, reason: str) -> SetParametersResult:
        self.rejected += 1
        self.node.get_logger().warning(f'rejected parameter change: {reason}; the old values '
                                       'stay')
        return SetParametersResult(successful=False, reason=reason)


def message_class(type_name: str) -> Any:
    """
    Return the Python message class of ``pkg/msg/Type``.

    Raises
    ------
    ValueError
        If the name is malformed or the package is not importable.

    """
    parts = type_name.split('/')
    if len(parts) != 3 or parts[1] != 'msg':
        raise ValueError(f'not a message type name: {type_name!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.msg'), parts[2])
    except (ImportError, AttributeError) as err:
        raise ValueError(f'message type {type_name} is not installed: {err}') from None


def stamp_to_ns(stamp: Any) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def set_stamp(stamp: Any, nanoseconds: int) -> None:
    """Write integer nanoseconds into a ``builtin_interfaces/Time`` in place."""
    stamp.sec, stamp.nanosec = divmod(nanoseconds, 1_000_000_000)


def all_finite(values: Sequence[float]) -> bool:
    """Return whether every value is finite (cheap for three floats)."""
    for value in values:
        if not math.isfinite(value):
            return False
    return True


def diagnostics_array(node: Node, name: str, level: bytes | int, message: str,
                      values: dict[str, Any]) -> DiagnosticArray:
    """
    Return a ``/diagnostics`` message with one status of ``values`` (floats to 6 digits).

    ``level`` is a ``DiagnosticStatus`` level, or its number (a core's
    :data:`resonant_ctrl.loop.control.OK` ...).

    The status is named after the node with its namespace (``arm1/controller: control loop``;
    ``controller: control loop`` in the root namespace).
    """
    who = node.get_fully_qualified_name().lstrip('/')
    if isinstance(level, int):
        level = bytes((level,))
    status = DiagnosticStatus(level=level, name=f'{who}: {name}',
                              hardware_id='resonant_ctrl', message=message)
    status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                     for k, v in values.items()]
    array = DiagnosticArray()
    array.header.stamp = node.get_clock().now().to_msg()
    array.status = [status]
    return array


def until_shutdown(node: Node, callback: Callable[[], None]) -> Callable[[], None]:
    """
    Wrap a timer callback so that one racing an external shutdown does not log a traceback.

    :func:`run_node` stops spinning before it shuts the context down, so its nodes' callbacks
    never see an invalid context; a node spun by someone else may (the context shut down
    while a due timer publishes: "publisher's context is invalid"). Such an error is ignored
    once the context is no longer ok, and raised otherwise.
    """
    def guarded() -> None:
        try:
            callback()
        except Exception:  # noqa: B902 - re-raised unless the node is shutting down
            if node.context.ok():
                raise
    return guarded


def diagnostics_timer(node: Node, period: float, publish: Callable[[], None]) -> None:
    """
    Create the node's /diagnostics timer; each tick first collects the young garbage.

    With ``freeze_gc`` the automatic collector is off (:func:`enter_realtime_scheduling`, which
    sets ``node.scheduling``): this timer is where it runs instead, outside the 1 kHz
    callbacks (:func:`resonant_ctrl.scheduling.collect_garbage`).
    """
    def tick() -> None:
        collect_garbage(getattr(node, 'scheduling'))
        publish()
    node.create_timer(period, until_shutdown(node, tick))


def message_source(subscription: Any) -> Take:
    """
    Return the message source of a raw subscription that no executor spins (the edge).

    Each call takes up to ``limit`` queued messages (``take_message``, with the message info)
    and yields them as :data:`resonant_ctrl.bag.recorder.Received` tuples (the recorder's and
    the live view's way of taking a stream without a callback per message).
    """
    handle, msg_type = subscription.handle, subscription.msg_type

    def take(limit: int) -> Iterator[Received]:
        with handle:
            take_message = handle.take_message
            for _ in range(limit):
                result = take_message(msg_type, True)
                if result is None:
                    return
                data, info = result
                gid = info['publisher_gid']
                yield (data, info['received_timestamp'], info['source_timestamp'],
                       gid['data'] if gid else b'', info['publication_sequence_number'])
    return take


class TakenSubscription:
    """
    A subscription that no executor spins: the node takes its messages when it wants them.

    It lives on a helper node of the same context (so the executor is never woken by it); a
    node reads a stream by sampling (the latest message) or drains it where it needs the data,
    instead of paying a wake-up and a callback per message.
    """

    def __init__(self, node: Node, msg_type: Any, topic: str, qos: QoSProfile,
                 purpose: str) -> None:
        """Subscribe to ``topic`` (resolved against ``node``: remappings apply) with ``qos``."""
        self.msg_type = msg_type
        self.helper = Node(f'_{node.get_name()}_{purpose}', namespace=node.get_namespace(),
                           context=node.context, use_global_arguments=False,
                           enable_rosout=False, start_parameter_services=False)
        self.subscription = self.helper.create_subscription(
            msg_type, node.resolve_topic_name(topic), lambda _: None, qos)
        self._wait_set: Any = None

    def take(self) -> Any:
        """Return the oldest message not taken yet, or None."""
        handle = self.subscription.handle
        with handle:
            taken = handle.take_message(self.msg_type, False)
        return None if taken is None else taken[0]

    def take_received(self) -> tuple[Any, int] | None:
        """Return the oldest message not taken yet and when it arrived [ns, system clock]."""
        handle = self.subscription.handle
        with handle:
            taken = handle.take_message(self.msg_type, False)
        return None if taken is None else (taken[0], taken[1]['received_timestamp'])

    def wait(self, timeout_s: float) -> None:
        """Block (the GIL released) until a message is there or ``timeout_s`` has passed."""
        handle = self.subscription.handle
        context = self.helper.context.handle
        assert context is not None
        if self._wait_set is None:
            self._wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, context)
        wait_set = self._wait_set
        with context, handle:
            wait_set.clear_entities()
            wait_set.add_subscription(handle)
            wait_set.wait(int(timeout_s * 1e9))

    def destroy(self) -> None:
        """Destroy the helper node and its subscription."""
        self.helper.destroy_node()


#: The GIL switch interval of a process with a realtime loop thread [s].
LOOP_SWITCH_INTERVAL = 0.0002


class LoopThread:
    """
    The 1 kHz path of a realtime node on a thread of its own, apart from the executor.

    As ros2_control's controller_manager runs read-update-write on its own thread: the
    executor (main) thread keeps the parameter services, the diagnostics and everything a ROS
    tool may call, at normal scheduling, and never delays a cycle; the loop thread gets the
    node's real-time scheduling (:func:`enter_realtime_scheduling`, from that thread, so that
    ``rt_threads: loop`` means this thread and the middleware's receive threads of user data).
    ``cycle`` is called over and over until :meth:`stop`; it waits for its own input (a
    subscription, a deadline). An exception in it is logged and ends the process (exit 1):
    a loop that stopped must not look like one that runs. A managed node
    (:class:`resonant_ctrl.nodes.managed.ManagedNode`) starts one at each activation and stops
    it at deactivation; a node configured and driven by hand (a benchmark calling its
    callbacks) has no loop running.
    """

    def __init__(self, node: Node, values: dict[str, Any], cycle: Callable[[], None],
                 name: str = 'rt_loop') -> None:
        """Prepare the thread; :meth:`start` starts it."""
        self.node = node
        self.values = values
        self.cycle = cycle
        self.scheduling = RealtimeStatus()
        self._stop = threading.Event()
        self._ready = threading.Event()
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> RealtimeStatus:
        """Start the loop; return the scheduling it got, once it has it."""
        # The loop thread waits for the GIL at most this long when the executor's thread
        # holds it (a design, a parameter service): CPython's default is 5 ms.
        sys.setswitchinterval(LOOP_SWITCH_INTERVAL)
        self.thread.start()
        self._ready.wait()
        return self.scheduling

    @property
    def stopping(self) -> bool:
        """Return whether :meth:`stop` was called."""
        return self._stop.is_set()

    def _run(self) -> None:
        try:
            self.scheduling = enter_realtime_scheduling(self.node, self.values)
        finally:
            self._ready.set()
        try:
            # A signal ends the loop with the executor's (run_node), so that no watchdog of
            # the loop reports the inputs stale while the node is being stopped.
            while not self._stop.is_set() and not _Stop.requested and self.node.context.ok():
                self.cycle()
        except Exception:  # noqa: B902 - reported, and the process ends
            if self.node.context.ok() and not self._stop.is_set():
                self.node.get_logger().fatal(
                    f'the realtime loop failed: {traceback.format_exc()}')
                request_stop(self.node, 1)

    def stop(self, timeout: float = 5.0) -> None:
        """Ask the loop to stop after its cycle and wait for it."""
        self._stop.set()
        if self.thread.is_alive() and self.thread is not threading.current_thread():
            self.thread.join(timeout)


def wait_for_acknowledgements(publishers: Sequence[Any], timeout: float) -> Any:
    """
    Wait until every reliable subscriber has acknowledged what ``publishers`` published.

    A reliable publisher re-sends what a subscriber missed only while it exists: a process that
    exits at once takes its last messages with it. Best-effort publishers are skipped. Returns
    the first publisher not acknowledged within ``timeout`` (for all of them together) [s], or
    None.
    """
    deadline = time.monotonic() + timeout
    for publisher in publishers:
        if publisher.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
            continue
        remaining = max(0.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(seconds=remaining)):
            return publisher
    return None


def release(loop: LoopThread | None, *readers: TakenSubscription | None) -> None:
    """Stop a node's loop thread (if any), then destroy its readers: what destroy_node does."""
    if loop is not None:
        loop.stop()
    for reader in readers:
        if reader is not None:
            reader.destroy()


class _Stop:
    """Set by a signal or a node that has finished: :func:`run_node` stops spinning."""

    requested = False


def request_stop(node: Node, exit_code: int = 0) -> None:
    """Finish the process: :func:`run_node` leaves its loop and exits with ``exit_code``."""
    if exit_code:
        setattr(node, 'exit_code', exit_code)
    _Stop.requested = True


def _on_signal(signum: int, frame: Any) -> None:
    _Stop.requested = True


def handle_stop_signals() -> None:
    """
    Make SIGINT and SIGTERM request a stop (:func:`stop_requested`) instead of raising.

    The process's own handlers, for ``rclpy.init(signal_handler_options=NO)``: rclpy's shut the
    context down from the signal handler while a callback may still be publishing.
    """
    _Stop.requested = False
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _on_signal)


def stop_requested() -> bool:
    """Return whether a signal or :func:`request_stop` asked the process to finish."""
    return _Stop.requested


def enter_realtime_scheduling(node: Node, values: dict[str, Any]) -> RealtimeStatus:
    """
    Apply the node's ``rt_priority``, ``lock_memory``, ``cpus`` and ``freeze_gc``; log it.

    Call it at the end of the node's configuration, once every thread of the middleware exists.
    A refusal by the OS is one warning; the node goes on with normal scheduling. In lockstep
    nothing is applied: time waits for the graph there, and a FIFO graph would only take the
    CPU from everything else on the machine.
    """
    if values['mode'] != 'realtime':
        return RealtimeStatus()
    status = enter_realtime(values['rt_priority'], values['lock_memory'],
                            parse_cpus(values['cpus']), values['freeze_gc'],
                            values['rt_threads'], values['nice'],
                            values['rt_priority_others'])
    logger = node.get_logger()
    logger.info(format_scheduling(status.summary()))
    for refusal in status.refused:
        logger.warning(f'{refusal}; going on with what the OS allows')
    return status


def make_executor() -> Any:
    """Return the executor the nodes spin on (EventsExecutor: lowest latency at 1 kHz)."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:  # older distributions
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()


#: One node of a process: its factory, and its name and specs (for the argument check).
NodeEntry = tuple[Callable[[], Node], Optional[str], Optional[Sequence[ParamSpec]]]


def run_node(factory: Callable[[], Node], args: list[str] | None = None,
             name: str | None = None, specs: Sequence[ParamSpec] | None = None,
             exit_process: bool = True) -> int:
    """
    Create the node, spin it until shutdown, and clean up; return the exit code.

    One node in its process: :func:`run_nodes` of ``[(factory, name, specs)]``.
    """
    return run_nodes([(factory, name, specs)], args, exit_process)


def run_nodes(entries: Sequence[NodeEntry], args: list[str] | None = None,
              exit_process: bool = True,
              before_destroy: Callable[[Sequence[Node]], None] | None = None) -> int:
    """
    Create the nodes, spin them on one executor until shutdown, and clean up; return the exit code.

    With ``exit_process`` (the nodes' ``main``) the process's participant leaves Fast DDS's
    shared-memory transport out (:func:`resonant_ctrl.graph.transport.graph_transport`, also
    when started by ``ros2 run``), and the process ends here, by ``os._exit`` once
    everything is closed and the output flushed: the Kilted EventsExecutor's destructor
    sometimes aborts the process after a signal ("Destroying callback manager with callbacks
    remaining", SIGABRT; measured 2 in 10 runs of the 8 signal tests of test_nodes.py, 1 in
    20 with the executor shut down first), and nothing is left for the interpreter's own
    teardown to do.

    SIGINT and SIGTERM end the spinning (the process's own handlers, not rclpy's, which shut
    the context down from the signal handler while a callback may still be publishing: the
    "publisher's context is invalid" FATAL tracebacks at the end of a run); the executor, the
    nodes and then the context are shut down in that order. A node that finishes by itself
    calls :func:`request_stop` (or ``rclpy.shutdown()``), which ends the process, all its
    nodes. Managed nodes with ``autostart`` are configured and activated in the order given.
    With a name and specs, the params files and ``-p`` overrides of the command line are
    checked first (:func:`resonant_ctrl.config.check_node_arguments`). A bad configuration
    (that check, a params file rcl cannot parse, a ``ValueError`` or a parameter exception
    while building a node) is reported in one line with exit code 2, before anything runs.
    The exit code is the first non-zero one of the nodes. ``before_destroy(nodes)`` runs once
    the spinning and every loop thread have stopped, before any node is destroyed.
    """
    argv = list(args if args is not None else sys.argv)
    name = None
    try:
        for _, name, specs in entries:
            if name is not None and specs is not None:
                check_node_arguments(name, specs, argv)
        argv = rename_deprecated_arguments(argv)
        if exit_process:  # the nodes' own process, however started (ros2 run, launch, run)
            os.environ.update(graph_transport(os.environ))
        handle_stop_signals()
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    except ValueError as error:  # ConfigError: the message names the file and the node
        print(f'[ERROR] {error}', file=sys.stderr)
        return 2
    except _rclpy.RCLError as error:
        print(f'[ERROR] {name or "node"}: cannot start: {str(error).splitlines()[0]}',
              file=sys.stderr)
        return 2
    nodes: list[Node] = []
    executor = None
    code = 0
    try:
        for factory, name, _ in entries:
            nodes.append(factory())
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        for node, (_, name, _) in zip(nodes, entries):
            start_up = getattr(node, 'start_up', None)
            if start_up is not None:  # a managed node: configure and activate (autostart)
                start_up()
        # spin_once in a loop rather than spin(): the EventsExecutor's spin() in the Kilted
        # wheels busy-waits at 100 % CPU and ignores SIGTERM (measured: see docs/performance.md).
        while rclpy.ok() and not _Stop.requested:
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as error:
        if rclpy.ok():
            print(f'[ERROR] {name or "node"}: {error}', file=sys.stderr)
            code = 2
    except Exception:  # noqa: B902 - a signal during start-up invalidates the context
        if rclpy.ok():
            raise
    finally:
        if executor is not None:
            # Before the nodes go, so that no callback of theirs stays registered.
            try:
                for node in nodes:
                    executor.remove_node(node)
                executor.shutdown()
            except Exception as error:  # noqa: B902 - report, and still destroy the nodes
                print(f'[WARN] {name or "node"}: executor shutdown: {error}', file=sys.stderr)
        for node in nodes:  # every loop first: no node's loop runs on while another goes
            stop_loop = getattr(node, 'stop_loop', None)
            if stop_loop is not None:
                stop_loop()
        if before_destroy is not None and rclpy.ok():
            before_destroy(nodes)
        for node in nodes:
            node.destroy_node()  # may set exit_code (the recorder closes its bag here)
            code = code or getattr(node, 'exit_code', 0)
        rclpy.try_shutdown()
    if exit_process:  # not reached while an exception propagates: its traceback is printed
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code
