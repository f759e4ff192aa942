"""
The live view's server (resonant_ctrl.live), ROS-free, as a Foxglove client sees it.

A real foxglove-sdk server on a free port, a protocol client (``websockets``, subprotocol
``foxglove.sdk.v1``), and a dictionary of parameters standing in for the nodes' parameter
services, which validates as a node does.
"""

import struct

import pytest
from resonant_ctrl.live.server import (
    check_exposure, coerce_value, LiveServer, SET_PARAMETERS_OFF, split_parameter_name)
from resonant_ctrl.live.topics import header_stamp_ns, LIVE_TOPICS
from support.foxglove import FoxgloveClient

DEFINITION = 'string data\n'


class Parameters:
    """Parameters of two nodes; ``joint1.lambda`` must be a float > 0, as the controller says."""

    def __init__(self):
        self.values = {'/controller.joint1.lambda': 0.05, '/controller.harmonics': 1,
                       '/ik.arm.elbow': 'up'}
        self.sets = []

    def get_values(self, names):
        return {n: v for n, v in self.values.items() if not names or n in names}

    def set_values(self, values):
        self.sets.append(dict(values))
        refused = {}
        for name, value in values.items():
            if name.endswith('lambda') and not (isinstance(value, float) and value > 0):
                refused[name] = f'{value!r} is invalid: must be a finite number > 0'
            else:
                self.values[name] = value
        return refused


def cdr_string(text):
    data = text.encode() + b'\x00'
    return b'\x00\x01\x00\x00' + struct.pack('<I', len(data)) + data


@pytest.fixture
def served():
    parameters = Parameters()
    reported = []
    server = LiveServer('127.0.0.1', 0, 'test', parameters, allow_set=True,
                        report=reported.append)
    server.add_topic('/robot_description', 'std_msgs/msg/String', DEFINITION, latched=True)
    server.add_topic('/chatter', 'std_msgs/msg/String', DEFINITION)
    client = FoxgloveClient(f'ws://127.0.0.1:{server.port}')
    client.wait_for(lambda: len(client.channels) == 2, 30, 'advertisements')
    yield server, client, parameters, reported
    client.close()
    server.stop()


def test_server_info_and_channels(served):
    server, client, _, _ = served
    assert set(client.server_info['capabilities']) >= {'parameters', 'time'}
    channel = client.channels['/robot_description']
    assert (channel['encoding'], channel['schemaName'], channel['schemaEncoding'],
            channel['schema']) == ('cdr', 'std_msgs/msg/String', 'ros2msg', DEFINITION)


def test_a_latched_message_reaches_a_client_that_subscribes_later(served):
    server, client, _, _ = served
    server.publish('/robot_description', cdr_string('<robot/>'), 5)
    server.publish('/chatter', cdr_string('lost'), 6)  # nobody subscribed: not kept
    client.subscribe(['/robot_description', '/chatter'])
    client.wait_for(lambda: '/robot_description' in client.messages, 30, 'the description')
    server.publish('/chatter', cdr_string('now'), 7)
    client.wait_for(lambda: '/chatter' in client.messages, 30, 'chatter')
    assert [m.data for _, m in client.decoded('/robot_description')] == ['<robot/>']
    assert client.decoded('/chatter') == [(7, client.decoded('/chatter')[0][1])]
    assert client.decoded('/chatter')[0][1].data == 'now'
    server.broadcast_time(123_000_000)
    client.wait_for(lambda: client.times, 30, 'the time')
    assert client.times == [123_000_000]


def test_parameters_are_listed_set_and_refused_with_the_nodes_reason(served):
    server, client, parameters, reported = served
    assert client.get_parameters([]) == parameters.values
    # JSON's 1 is the double 1.0 for a double parameter (ROS would refuse an integer).
    assert client.set_parameters({'/controller.joint1.lambda': 1}) == {
        '/controller.joint1.lambda': 1.0}
    assert parameters.sets[-1] == {'/controller.joint1.lambda': 1.0}
    assert client.set_parameters({'/controller.joint1.lambda': -1.0}) == {
        '/controller.joint1.lambda': 1.0}  # refused: the old value stays
    client.wait_for(lambda: client.statuses, 30, 'a status')
    status = client.statuses[-1]
    assert status['level'] == 2 and 'must be a finite number > 0' in status['message']
    assert '/controller.joint1.lambda refused' in reported[-1]
    assert server.counts.parameters_set == 1 and server.counts.parameters_refused == 1


def test_setting_is_off_unless_asked_for():
    parameters = Parameters()
    server = LiveServer('127.0.0.1', 0, 'test', parameters, allow_set=False)
    client = FoxgloveClient(f'ws://127.0.0.1:{server.port}')
    try:
        assert client.set_parameters({'/controller.joint1.lambda': 0.2}) == {
            '/controller.joint1.lambda': 0.05}
        client.wait_for(lambda: client.statuses, 30, 'a status')
        assert client.statuses[-1]['message'] == SET_PARAMETERS_OFF
        assert parameters.sets == []
    finally:
        client.close()
        server.stop()


def test_a_port_in_use_is_refused_by_name(served):
    server = served[0]
    with pytest.raises(RuntimeError, match=f'cannot serve on 127.0.0.1:{server.port}'):
        LiveServer('127.0.0.1', server.port, 'second')


def test_exposure_beyond_the_loopback_needs_consent():
    check_exposure('127.0.0.1', True, False)
    check_exposure('localhost', True, False)
    check_exposure('0.0.0.0', False, False)  # read only: fine anywhere
    check_exposure('0.0.0.0', True, True)
    with pytest.raises(ValueError, match="host '0.0.0.0' is reachable beyond this machine"):
        check_exposure('0.0.0.0', True, False)


def test_names_values_and_stamps():
    node, name = split_parameter_name('/arm1/controller.joint1.lambda')
    assert (node, name) == ('/arm1/controller', 'joint1.lambda')
    for bad in ('controller.x', '/controller', '/.x'):
        with pytest.raises(ValueError, match='is not /NODE.PARAMETER'):
            split_parameter_name(bad)
    assert coerce_value(1, 0.5) == 1.0 and isinstance(coerce_value(1, 0.5), float)
    assert coerce_value([1, 2, 3], [0.1, 0.2, 0.3]) == [1.0, 2.0, 3.0]
    assert coerce_value(True, 0.5) is True  # left to the node to refuse
    assert coerce_value(2, 1) == 2
    header = b'\x00\x01\x00\x00' + struct.pack('<iI', 12, 345)
    assert header_stamp_ns(header + b'\x00' * 8) == 12_000_000_345
    with pytest.raises(ValueError):
        header_stamp_ns(b'\x00\x00\x00\x00' + header[4:] + b'\x00' * 8)  # big endian
    assert len({t.topic for t in LIVE_TOPICS}) == len(LIVE_TOPICS)


def test_the_layout_names_only_topics_the_live_view_offers():
    """config/foxglove_layout.json works live: each topic it reads is a live channel."""
    import json
    import re

    from resonant_ctrl.live.topics import TF_TOPICS
    from support import ROOT

    layout = json.loads((ROOT / 'config' / 'foxglove_layout.json').read_text())
    text = json.dumps(layout)
    named = set(re.findall(r'"(/[a-z_/]+)', text))  # topics, and the plots' message paths
    named |= {m.split('.')[0] for m in re.findall(r'"value": "(/[a-z_/]+\.[^"]*)"', text)}
    offered = {'/' + t.topic.lstrip('/') for t in LIVE_TOPICS} | {f'/{t}' for t in TF_TOPICS}
    assert {'/robot_description', '/joint_states', '/markers', '/tip/error',
            '/motor_commands'} <= named
    assert named <= offered, named - offered
