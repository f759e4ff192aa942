"""
live_view node: the running graph, live, on a Foxglove WebSocket server.

    ros2 run resonant_ctrl live_view                       # ws://127.0.0.1:8765
    ros2 run resonant_ctrl live_view --ros-args -p allow_parameters:=true
    resonant-ctrl run --live [PORT] [--live-params]        # started with the graph

It serves the graph's display topics (:data:`resonant_ctrl.live.topics.LIVE_TOPICS`, in the
node's namespace) as they are, serialized (nothing decoded): the 1 kHz streams at
``display_rate`` (the latest message of each at every tick; ``full_rate_topics`` every
message), the latched topics (robot description, markers, ω0, the designs) sent again to each
new subscriber, ``/diagnostics`` as it comes. ``/tf`` is computed from the served
``/joint_states`` with the arm of the node's parameters (the transforms of
:mod:`resonant_ctrl.kinematics.urdf`, as the companion bag's), ``/tf_static`` once; no
tf2_msgs package is needed. The Time capability follows the stamps of ``/joint_states`` (the
graph's clock: simulated in lockstep, the recording's in a replay).

The Parameters capability lists the parameters of ``parameter_nodes`` and, with
``allow_parameters``, forwards a change to the owning node's parameter service: the node's own
validation decides, a refused value keeps the old one and the client gets the reason as an
error status. A server with ``allow_parameters`` on an address beyond the loopback refuses to
start unless ``allow_remote_parameters`` (docs/visualisation.md).

It takes its messages at each tick from subscriptions that no executor spins (no wake-up per
message), best effort for the streams: it never slows a reliable lockstep publisher, and it
runs at normal priority beside a realtime loop.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import ParameterValue
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.serialization import deserialize_message
from resonant_ctrl.analysis.frames import tf_message_cdr
from resonant_ctrl.bag import qos
from resonant_ctrl.bag.schemas import message_definition
from resonant_ctrl.config.factories import arm_from
from resonant_ctrl.kinematics.urdf import joint_transforms, static_transforms
from resonant_ctrl.live.server import check_exposure, LiveServer, split_parameter_name
from resonant_ctrl.live.topics import (
    EVENT, header_stamp_ns, LATCHED, LIVE_TOPICS, STREAM, TF_TOPICS, TF_TYPE)
from resonant_ctrl.nodes.common import (
    declare_parameters, diagnostics_array, DIAGNOSTICS_QOS, message_class,
    message_source, rclpy_qos, run_node, until_shutdown)
from resonant_ctrl.params import LIVE_VIEW
from sensor_msgs.msg import JointState

#: How a full-rate stream is queued between two ticks (best effort: overwritten beyond).
_PLOTTED = rclpy_qos(qos.QosProfileData(
    history=qos.HISTORY['keep_last'], depth=1000, reliability=qos.RELIABILITY['best_effort'],
    durability=qos.DURABILITY['volatile']))
_QOS = {LATCHED: rclpy_qos(qos.DESIGNS), EVENT: DIAGNOSTICS_QOS}
#: The most messages one stream gives at one tick (its queue holds no more).
_TAKE_LIMIT = 1000


class NodeParameters:
    """The graph nodes' parameters, through their parameter services (the server's backend)."""

    def __init__(self, node: Node, nodes: Sequence[str], timeout: float) -> None:
        """Create a parameter client of each node (full names)."""
        self.timeout = timeout
        self.clients = {name: AsyncParameterClient(node, name) for name in nodes}

    def _wait(self, node: str, future: Any) -> Any:
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not done.wait(self.timeout):
            future.cancel()
            raise TimeoutError(f'{node} did not answer within {self.timeout} s')
        return future.result()

    def _by_node(self, names: Sequence[str]) -> dict[str, list[str]]:
        groups: dict[str, list[str]] = {}
        for full in names:
            node, name = split_parameter_name(full)
            if node in self.clients:
                groups.setdefault(node, []).append(name)
        return groups

    def get_values(self, names: Sequence[str]) -> dict[str, Any]:
        """Return the values of ``names`` (empty: every parameter of every node)."""
        groups = self._by_node(names) if names else {}
        if not names:
            for node, client in self.clients.items():
                if client.services_are_ready():
                    listed = self._wait(node, client.list_parameters())
                    groups[node] = sorted(listed.result.names)
        values = {}
        for node, wanted in groups.items():
            answer = self._wait(node, self.clients[node].get_parameters(wanted))
            for name, value in zip(wanted, answer.values):
                if value.type != ParameterValue().type:  # NOT_SET: no such parameter
                    values[f'{node}.{name}'] = parameter_value_to_python(value)
        return values

    def set_values(self, values: Mapping[str, Any]) -> dict[str, str]:
        """Set ``values`` at their nodes; return the reasons of those refused."""
        refused = {}
        for node, names in self._by_node(list(values)).items():
            parameters = [Parameter(name, value=values[f'{node}.{name}']) for name in names]
            answer = self._wait(node, self.clients[node].set_parameters(parameters))
            for name, result in zip(names, answer.results):
                if not result.successful:
                    refused[f'{node}.{name}'] = result.reason
        for full in values:
            if full not in refused and split_parameter_name(full)[0] not in self.clients:
                refused[full] = 'not a node of this live view (parameter_nodes)'
        return refused


class _Stream:
    """One served topic: its subscription (taken at the ticks) and how it goes out."""

    def __init__(self, node: Node, helper: Node, topic: str, type_name: str, kind: str,
                 every: bool) -> None:
        self.topic = node.resolve_topic_name(topic)
        self.every = every or kind != STREAM
        qos_profile = _QOS.get(kind) or (_PLOTTED if every else rclpy_qos(qos.SAMPLED))
        self.subscription = helper.create_subscription(
            message_class(type_name), self.topic, lambda _: None, qos_profile, raw=True)
        self.source = message_source(self.subscription)

    def take(self) -> list[tuple[bytes, int]]:
        """Return what arrived since the last tick (the latest only, unless ``every``)."""
        taken = [(data, received) for data, received, *_ in self.source(_TAKE_LIMIT)]
        return taken if self.every or len(taken) < 2 else taken[-1:]


class LiveViewNode(Node):
    """Serves the graph's display topics, /tf and its parameters to Foxglove clients."""

    def __init__(self) -> None:
        """Declare the parameters, start the server and subscribe."""
        super().__init__('live_view')
        self.values = values = declare_parameters(self, LIVE_VIEW)
        try:
            check_exposure(values['host'], values['allow_parameters'],
                           values['allow_remote_parameters'])
        except ValueError as error:
            raise ValueError(f'live_view: {error}') from None
        self.arm = arm_from(values)
        self.base = values['frame_id']
        self.joint_names = list(values['joint_names'])
        #: The indices of joints 1..3 in a joint state, by the state's names.
        self.joint_order: dict[tuple[str, ...], list[int] | None] = {}
        self.helper = Node('_live_view_streams', namespace=self.get_namespace(),
                           context=self.context, use_global_arguments=False,
                           enable_rosout=False, start_parameter_services=False)
        namespace = self.get_namespace().rstrip('/')
        self.parameters = NodeParameters(
            self, [f'{namespace}/{name}' for name in values['parameter_nodes']],
            values['parameter_timeout'])
        try:
            self.server = LiveServer(values['host'], values['port'],
                                     f'resonant_ctrl {self.get_fully_qualified_name()}',
                                     self.parameters, values['allow_parameters'],
                                     self._warn)
        except RuntimeError as error:
            raise ValueError(f'live_view: {error}') from None
        full_rate = {self.resolve_topic_name(t) for t in values['full_rate_topics']}
        self.streams = []
        for live in LIVE_TOPICS:
            topic = self.resolve_topic_name(live.topic)
            stream = _Stream(self, self.helper, live.topic, live.type_name, live.kind,
                             topic in full_rate)
            self.server.add_topic(stream.topic, live.type_name,
                                  message_definition(live.type_name), live.kind == LATCHED)
            self.streams.append(stream)
        self.states_topic = self.resolve_topic_name('joint_states')
        self.tf_topic, self.tf_static_topic = (self.resolve_topic_name(t) for t in TF_TOPICS)
        definition = message_definition(TF_TYPE)
        self.server.add_topic(self.tf_topic, TF_TYPE, definition)
        self.server.add_topic(self.tf_static_topic, TF_TYPE, definition, latched=True)
        self.server.publish(self.tf_static_topic, tf_message_cdr(
            0, static_transforms(self.arm, values['tip_frame'])), time.time_ns())
        self.bad_states = 0
        #: The process's CPU time [s] and the wall time, at the last diagnostics, and summed
        #: over the periods in which some client was subscribed (the budget, measured).
        self.cpu_mark = (time.process_time(), time.monotonic(), 0)
        self.serving_cpu = self.serving_wall = 0.0
        self.create_timer(1.0 / values['display_rate'], until_shutdown(self, self._tick))
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                 DIAGNOSTICS_QOS)
        self.create_timer(values['diagnostics_period'],
                          until_shutdown(self, self._publish_diagnostics))
        self.get_logger().info(
            f'serving ws://{values["host"]}:{self.server.port} (Foxglove WebSocket, '
            f'{len(self.streams) + 2} topics, parameters of '
            f'{", ".join(values["parameter_nodes"]) or "no node"} '
            f'{"settable" if values["allow_parameters"] else "read only"})')

    def _warn(self, line: str) -> None:
        self.get_logger().warning(line)

    def _tick(self) -> None:
        for stream in self.streams:
            taken = stream.take()
            for data, received_ns in taken:
                self.server.publish(stream.topic, data, received_ns)
            if stream.topic == self.states_topic and taken:
                self._transforms(taken)

    def _transforms(self, states: list[tuple[bytes, int]]) -> None:
        """Publish /tf of each served joint state; tell the clients the graph's time."""
        if self.server.subscribed(self.tf_topic):
            for data, received_ns in states:
                message = deserialize_message(data, JointState)
                order = self._order(tuple(message.name))
                if order is None or len(message.position) < len(message.name):
                    self.bad_states += 1
                    continue
                q = [message.position[i] for i in order]
                stamp = header_stamp_ns(data)
                self.server.publish(self.tf_topic, tf_message_cdr(
                    stamp, joint_transforms(self.arm, q, self.base)), received_ns)
        self.server.broadcast_time(header_stamp_ns(states[-1][0]))

    def _order(self, names: tuple[str, ...]) -> list[int] | None:
        if names not in self.joint_order:
            self.joint_order[names] = (
                [names.index(name) for name in self.joint_names]
                if all(name in names for name in self.joint_names) else None)
        return self.joint_order[names]

    def _publish_diagnostics(self) -> None:
        counts = self.server.counts
        cpu, wall, sent = time.process_time(), time.monotonic(), sum(counts.sent.values())
        last_cpu, last_wall, last_sent = self.cpu_mark
        self.cpu_mark = (cpu, wall, sent)
        cores = (cpu - last_cpu) / max(wall - last_wall, 1e-9)
        if sent - last_sent > 0:
            self.serving_cpu += cpu - last_cpu
            self.serving_wall += wall - last_wall
        values: dict[str, Any] = {f'sent {topic}': n for topic, n in counts.sent.items()}
        values['cpu cores'] = cores
        values.update({'parameters set': counts.parameters_set,
                       'parameters refused': counts.parameters_refused,
                       'joint states without joints 1-3': self.bad_states})
        self.diagnostics.publish(diagnostics_array(
            self, 'live view', DiagnosticStatus.OK,
            f'serving port {self.server.port}', values))

    def destroy_node(self) -> None:
        """Say what serving cost, stop the server, then the subscriptions."""
        server = getattr(self, 'server', None)
        if server is not None:
            self.get_logger().info(
                f'served {sum(server.counts.sent.values())} messages; CPU while a client was '
                f'subscribed: {self.serving_cpu / max(self.serving_wall, 1e-9):.3f} cores over '
                f'{self.serving_wall:.1f} s')
            server.stop()
        helper = getattr(self, 'helper', None)
        if helper is not None:
            helper.destroy_node()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the live view node."""
    return run_node(LiveViewNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
