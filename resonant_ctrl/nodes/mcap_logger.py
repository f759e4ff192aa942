"""
The recorder node: raw subscriptions to the graph's topics, written to a rosbag2 MCAP bag.

Every topic of ``topics`` (or, with ``all``, every topic that has a publisher) is subscribed
when its first publisher appears, with the QoS that matches its publishers (reliable if all are,
transient local if all are: latched topics), and the offered profiles go into the bag. Messages
are never decoded: each arrives as the serialized CDR bytes and is appended to the open chunk
with ``log_time`` = the middleware's receive time and ``publish_time`` = the publisher's source
timestamp (both from the message info).

The subscriptions live on a helper node that no executor spins: a thread waits on them and
takes every queued message in a batch (``take_message`` until empty), which gives the message
info (the Kilted EventsExecutor fails on callbacks that ask for it) and costs about a third
less CPU per message than a callback per message; see ``docs/recording.md``. What that thread
does with the messages (write, count, flush, report) is the ROS-free loop
:class:`resonant_ctrl.bag.recorder.Recorder`; this node gives it each subscription as a
message source. The main node keeps the parameters, ``/diagnostics`` (counts, drops, backlog)
and the graph discovery.

On SIGINT/SIGTERM every message still queued is taken, the bag is closed and ``metadata.yaml``
written (:meth:`McapLoggerNode.destroy_node`, also reached when construction fails). After a
SIGKILL the bag is readable up to the last closed chunk: chunks close every ``flush_interval``
(log time while messages arrive, wall time when they stop).

Every failed write to the bag, whether of a message, an idle flush or the close, is reported
with one ``recording failed: ...`` line, the one ``resonant-ctrl run`` recognises
(:mod:`resonant_ctrl.status`).

With the ``run_config`` of a lockstep run of a planned length
(:func:`resonant_ctrl.analysis.integrity.lockstep_plan`), the recorder logs ``recorded every
step: ...`` once it has received every planned message of the step topics and ``/clock``: the
supervisor waits for that line before it stops the nodes that published them.
"""

from __future__ import annotations

import atexit
import contextlib
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from resonant_ctrl import __version__
from resonant_ctrl.analysis.integrity import lockstep_plan, LockstepPlan
from resonant_ctrl.bag.qos import compatible, offered_profile, recording_subscription
from resonant_ctrl.bag.recorder import RecordedTopic, Recorder, Take
from resonant_ctrl.bag.schemas import SchemaNotFoundError
from resonant_ctrl.bag.writer import BagWriteError, BagWriter
from resonant_ctrl.config import ConfigError, RunConfig
from resonant_ctrl.config.record import read_run_record, RUN_CONFIG_RECORD
from resonant_ctrl.nodes.common import (
    declare_parameters, DIAGNOSTICS_QOS, message_class, message_source, rclpy_qos, run_node)
from resonant_ctrl.params import MCAP_LOGGER
from resonant_ctrl.scheduling import set_fifo

#: How long the recording thread waits for messages before it checks for shutdown [ns].
_WAIT_NS = 100_000_000
#: How long the recording thread may take to write what is queued at the stop [s]: a full
#: queue of 10 topics (10^5 messages) on a loaded machine takes seconds. The supervisor
#: (``LOGGER_STOP_TIMEOUT``) and the launch file wait longer than this before SIGTERM.
DRAIN_TIMEOUT = 20.0


def planned_messages(config: RunConfig | None, namespace: str) -> LockstepPlan | None:
    """Return the lockstep plan of the recorded run in ``namespace``, or None."""
    if config is None:
        return None
    try:
        return lockstep_plan(config, namespace)
    except (ConfigError, ValueError, KeyError, TypeError):
        return None


class SubscriptionWaiter:
    """
    The rclpy side of a :class:`~resonant_ctrl.bag.recorder.Recorder`: wait on its sources.

    One rcl wait set over the raw subscriptions of a helper node that no executor spins, and
    a guard condition that wakes it when a subscription is added or the loop should stop.
    Call it with the recorder's topics (it is :meth:`Recorder.run`'s ``wait``).
    """

    def __init__(self, helper: Node, timeout_ns: int = _WAIT_NS) -> None:
        """Create the wake-up guard condition on ``helper``."""
        self.context = helper.context
        self.timeout_ns = timeout_ns
        self.wake = helper.create_guard_condition(lambda: None)
        self.subscriptions: dict[str, Any] = {}
        self._waited: tuple[RecordedTopic, ...] | None = None
        self._wait_set: Any = None
        self._handles: list[Any] = []

    def source(self, topic: str, subscription: Any) -> Take:
        """Return the message source of ``subscription`` (raw), waited on as ``topic``."""
        self.subscriptions[topic] = subscription
        return message_source(subscription)

    def trigger(self) -> None:
        """Wake the wait (a topic was added, or the loop should stop)."""
        self.wake.trigger()

    def __call__(self, topics: tuple[RecordedTopic, ...]) -> None:
        """Wait until a subscription of ``topics`` has messages, a wake-up, or the timeout."""
        if topics is not self._waited:
            handle = self.context.handle
            assert handle is not None, 'the context is shut down'
            with handle:
                self._wait_set = _rclpy.WaitSet(len(topics), 1, 0, 0, 0, 0, handle)
            self._handles = [self.subscriptions[t.topic].handle for t in topics]
            self._waited = topics
        wait_set = self._wait_set
        with contextlib.ExitStack() as stack:
            wait_set.clear_entities()
            for handle in self._handles:
                stack.enter_context(handle)
                wait_set.add_subscription(handle)
            stack.enter_context(self.wake.handle)
            wait_set.add_guard_condition(self.wake.handle)
            wait_set.wait(self.timeout_ns)


class McapLoggerNode(Node):
    """Record topics of the graph to a rosbag2 MCAP bag, without decoding them."""

    def __init__(self) -> None:
        """Declare parameters, create the bag, and start discovery and the recording thread."""
        super().__init__('mcap_logger')
        self.values = values = declare_parameters(self, MCAP_LOGGER)
        self.writer: BagWriter | None = None
        self.recorder: Recorder | None = None
        self.helper: Node | None = None
        self._thread: threading.Thread | None = None
        self._stop = False
        self._closed = False
        self._close_lock = threading.Lock()
        self.exit_code = 0
        bag_path = values['bag_path'].strip()
        if not bag_path:
            raise ValueError('mcap_logger: the parameter bag_path is required (the bag '
                             'directory to create), e.g. --ros-args -p bag_path:=runs/run1')
        self.record_all = values['all']
        self.wanted: list[str] | None = None
        if not self.record_all:
            self.wanted = [self.resolve_topic_name(t) for t in values['topics']]
            if not self.wanted:
                raise ValueError('mcap_logger: topics is empty and all is false: nothing to '
                                 'record')
        # Read the run's params file before creating anything: a bad path refuses to start.
        try:
            metadata, self.run_config = read_run_record(values['run_config'].strip() or None,
                                                        __version__)
            metadata['namespace'] = self.get_namespace()
        except ValueError as err:
            raise ValueError(f'mcap_logger: {err}') from None
        try:
            self.writer = BagWriter(
                bag_path, compression=values['compression'], chunk_size=values['chunk_size'],
                max_bag_size=values['max_bag_size'],
                max_bag_duration_s=values['max_bag_duration'], custom_data=metadata,
                flush_interval_s=values['flush_interval'], fsync=values['fsync'])
        except BagWriteError as err:
            raise ValueError(f'mcap_logger: {err}') from None
        #: Lockstep: messages per topic that make the recording complete; None: no such plan.
        plan = planned_messages(self.run_config, self.get_namespace())
        self.recorder = Recorder(
            self.writer, self.get_logger(), time.monotonic, time.time_ns,
            flush_interval=values['flush_interval'], name=self.get_name(),
            queue_depth=values['queue_depth'],
            expected=({t: plan.expected_count(t) for t in plan.topics}
                      if plan is not None and plan.topics else None))
        try:
            self._start(metadata)
        except BaseException:
            self._close_bag()
            raise
        self._schedule_middleware(values['middleware_priority'])

    def _schedule_middleware(self, priority: int) -> None:
        """Put Fast DDS's threads on ``SCHED_FIFO priority`` (not in lockstep); log it."""
        if not priority or (self.run_config is not None and self.run_config.mode == 'lockstep'):
            return
        done, total, error = set_fifo(priority, 'middleware')
        logger = self.get_logger()
        if done:
            logger.info(f"scheduling: the middleware's threads SCHED_FIFO {priority} ({done} "
                        f'of {total} threads), the recording thread normal')
        if error:
            logger.warning(f"SCHED_FIFO {priority} for the middleware's threads refused "
                           f'({error}): needs CAP_SYS_NICE or an rtprio limit; going on with '
                           'normal scheduling')

    def _start(self, metadata: dict[str, str]) -> None:
        values = self.values
        assert self.writer is not None
        self.writer.add_metadata(RUN_CONFIG_RECORD, metadata)
        if 'design_error' in metadata:
            self.get_logger().warning(
                f'run_config: no design figures: {metadata["design_error"]}')
        self.recorded: dict[str, RecordedTopic] = {}
        self.skipped: dict[str, str] = {}
        #: Per recorded topic: the publishers whose QoS was checked.
        self._checked: dict[str, set[bytes]] = {}
        self.helper = Node(f'{self.get_name()}_recorder', namespace=self.get_namespace(),
                           context=self.context, use_global_arguments=False,
                           enable_rosout=False, start_parameter_services=False)
        self._waiter = SubscriptionWaiter(self.helper)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                 DIAGNOSTICS_QOS)
        self._diag_time = time.monotonic()
        self.create_timer(values['diagnostics_period'], self._publish_diagnostics)
        self.create_timer(values['discovery_period'], self._discover)
        self._thread = threading.Thread(target=self._record, name='mcap_logger-record',
                                        daemon=True)
        self._thread.start()
        atexit.register(self._close_bag)
        self.get_logger().info(
            f'recording to {self.writer.path} ({values["compression"]}, flush every '
            f'{values["flush_interval"]} s); topics: '
            f'{"all" if self.record_all else ", ".join(self.wanted or ())}')
        self._discover()

    # -- discovery (main thread) -------------------------------------------------------

    def _discover(self) -> None:
        if self._closed:
            return
        for name, types in self.get_topic_names_and_types():
            entry = self.recorded.get(name)
            if entry is not None:
                self._check_publishers(entry)
                continue
            if name in self.skipped:
                continue
            if self.wanted is not None:
                if name not in self.wanted:
                    continue
            elif topic_or_service_is_hidden(name):
                continue
            infos = self.get_publishers_info_by_topic(name)
            if infos:
                self._subscribe(name, types, infos)

    def _skip(self, name: str, reason: str) -> None:
        self.skipped[name] = reason
        self.get_logger().warning(f'not recording {name}: {reason}')

    def _subscribe(self, name: str, types: list[str], infos: list) -> None:
        assert self.writer is not None and self.recorder is not None and self.helper is not None
        type_name = types[0]
        if len(types) > 1:
            self.get_logger().warning(
                f'{name} has several types {types}: recording {type_name} only')
        infos = [i for i in infos if i.topic_type == type_name] or infos
        try:
            msg_type = message_class(type_name)
            profiles = [offered_profile(i.qos_profile) for i in infos]
            self.writer.add_topic(name, type_name, profiles)
        except (ValueError, SchemaNotFoundError) as err:
            self._skip(name, str(err))
            return
        qos = recording_subscription(profiles, self.values['queue_depth'])
        # Never called: the recording thread takes the messages itself.
        subscription = self.helper.create_subscription(
            msg_type, name, lambda data: None, rclpy_qos(qos), raw=True)
        entry = RecordedTopic(name, type_name, self._waiter.source(name, subscription), qos,
                              len(infos))
        self._checked[name] = {bytes(info.endpoint_gid) for info in infos}
        self.recorded[name] = entry
        self.recorder.add(entry)
        self._waiter.trigger()
        self.get_logger().info(
            f'recording {name} ({type_name}, '
            f'{"reliable" if entry.reliable else "best effort"}, '
            f'{"transient local" if entry.transient_local else "volatile"}, '
            f'{len(infos)} publisher(s))')

    def _check_publishers(self, entry: RecordedTopic) -> None:
        """Warn once about each new publisher that the subscription cannot match."""
        count = self.count_publishers(entry.topic)
        if count == entry.publishers:
            return
        entry.publishers = count
        warned = self._checked[entry.topic]
        for info in self.get_publishers_info_by_topic(entry.topic):
            gid = bytes(info.endpoint_gid)
            if gid in warned:
                continue
            warned.add(gid)
            if not compatible(entry.qos, offered_profile(info.qos_profile)):
                self.get_logger().warning(
                    f'{entry.topic}: publisher {info.node_namespace.rstrip("/")}/'
                    f'{info.node_name} offers a QoS the recording subscription (chosen from '
                    'the first publishers) does not match: its messages are not recorded')

    # -- the recording thread ----------------------------------------------------------

    def _record(self) -> None:
        """Run the recording loop on the subscriptions until shutdown, then take the rest."""
        assert self.recorder is not None
        context = self.context
        self.recorder.run(self._waiter, lambda: self._stop or not context.ok())

    # -- housekeeping -----------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        writer, recorder = self.writer, self.recorder
        if writer is None or writer.closed or recorder is None:
            return
        now = time.monotonic()
        elapsed = max(now - self._diag_time, 1e-9)
        self._diag_time = now
        entries = recorder.topics
        totals = recorder.totals()
        received, written = totals['received'], totals['written']
        errors, gaps = totals['errors'], totals['gaps']
        unflushed = sum(writer.counts.values()) - writer.flushed_count
        waiting = [] if self.wanted is None else [
            t for t in self.wanted if t not in self.recorded and t not in self.skipped]
        max_batch = recorder.take_max_batch()
        status = DiagnosticStatus()
        status.name = f'{self.get_fully_qualified_name().lstrip("/")}: recording'
        status.hardware_id = str(writer.path)
        if errors:
            status.level, status.message = DiagnosticStatus.ERROR, f'{errors} write errors'
        elif gaps:
            status.level, status.message = DiagnosticStatus.WARN, \
                f'{gaps} messages lost before reaching the recorder'
        elif waiting:
            status.level, status.message = DiagnosticStatus.WARN, \
                f'waiting for publishers on {", ".join(waiting)}'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'recording'
        values = {
            'bag': str(writer.path), 'files': len(writer.files),
            'topics_recorded': len(entries), 'topics_waiting': ' '.join(waiting),
            'topics_skipped': ' '.join(self.skipped),
            'received': received, 'written': written, 'dropped': gaps + errors,
            'lost_in_transport': gaps, 'write_errors': errors,
            'backlog_unflushed': unflushed, 'backlog_max_batch': max_batch,
        }
        statuses = [status]
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        for entry in entries:
            rate = (entry.received - entry.last_received) / elapsed
            entry.last_received = entry.received
            topic_status = DiagnosticStatus(
                level=DiagnosticStatus.WARN if entry.gaps or entry.errors else DiagnosticStatus.OK,
                name=f'{self.get_fully_qualified_name().lstrip("/")}: {entry.topic}',
                hardware_id=str(writer.path),
                message=entry.type_name)
            topic_status.values = [KeyValue(key=k, value=str(v)) for k, v in (
                ('received', entry.received), ('written', entry.written),
                ('dropped', entry.gaps + entry.errors), ('rate_hz', f'{rate:.1f}'),
                ('publishers', entry.publishers), ('reliable', entry.reliable),
                ('transient_local', entry.transient_local))]
            statuses.append(topic_status)
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = statuses
        self.diagnostics.publish(array)

    # -- shutdown ----------------------------------------------------------------------

    def _close_bag(self) -> None:
        """Stop the recording thread (after it took what is queued) and close the bag."""
        with self._close_lock:
            if self._closed:
                return
            self._closed = True
        self._stop = True
        thread = self._thread
        if thread is not None and thread.is_alive():
            with contextlib.suppress(Exception):
                self._waiter.trigger()
            thread.join(timeout=DRAIN_TIMEOUT)
        if self.recorder is None:  # no bag (it is created with the bag)
            return
        closed, line = self.recorder.close()
        # Printed, not logged: the logging system may be shut down already.
        print(f'[{"INFO" if closed else "ERROR"}] mcap_logger: {line}', flush=True)
        if not closed:
            self.exit_code = 1

    def destroy_node(self) -> None:
        """Close the bag (``metadata.yaml``), then destroy the helper node and this one."""
        try:
            self._close_bag()
        finally:
            if self.helper is not None:
                with contextlib.suppress(Exception):
                    self.helper.destroy_node()
                self.helper = None
            super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the recorder node."""
    return run_node(McapLoggerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
