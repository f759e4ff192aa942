"""
The live view (``run --live``) as a Foxglove client sees it: the protocol, /tf, parameters.

A lockstep graph runs in the namespace ``arm1`` with ``--live 0 --live-params`` (the view
serves that graph's topics, ``/arm1/...``, and its nodes' parameters); a client speaking the
Foxglove WebSocket protocol (``websockets``, subprotocol ``foxglove.sdk.v1``: what the Foxglove app
does) reads the advertisements, subscribes to every channel, decodes the CDR of
``/joint_states``, ``/tf`` and ``/tip/actual``, and checks the tip that ``/tf`` and
``/tf_static`` give against ik's ``/tip/actual`` of the same stamp; the robot description,
published long before, arrives after the subscription. Through the protocol it then re-tunes
the controller (λ = -1 refused with the node's reason, the old value kept; 0.04 accepted and
designed) and switches the trajectory's path, after which the markers draw the new path. A
lockstep run with ``--live`` keeps its Table 1 (test_graph.py, the layouts test).
"""

import json
import re
import signal

import numpy as np
import pytest
from resonant_ctrl.live.topics import LIVE_TOPICS, TF_TOPICS
from support.foxglove import FoxgloveClient
from support.ros import domain_id, start_run, stop, wait_for_line

pytestmark = pytest.mark.graph

#: The graph's namespace.
NS = '/arm1'
#: The streams the client compares, at full rate (every state gets its /tf).
FULL_RATE = '[joint_states,tip/actual,tip/error,motor_commands]'


def _matrix(translation, rotation):
    x, y, z, w = rotation.x, rotation.y, rotation.z, rotation.w
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = translation.x, translation.y, translation.z
    return m


def _tip(transforms, base, tip):
    """Return the tip position in ``base`` from a chain of TransformStamped messages."""
    parents = {t.child_frame_id: t for t in transforms}
    chain, frame = [], tip
    while frame != base:
        step = parents[frame]
        chain.append(_matrix(step.transform.translation, step.transform.rotation))
        frame = step.header.frame_id
    pose = np.eye(4)
    for m in reversed(chain):
        pose = pose @ m
    return pose[:3, 3]


def _stamp(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def test_a_foxglove_client_sees_the_arm_live_and_retunes_it():
    run = start_run('--loops', 0, '--namespace', 'arm1', '--live', 0, '--live-params',
                    '-p', 'ik:tip_actual_rate:=1000.0',
                    '-p', f'live_view:full_rate_topics:={FULL_RATE}', domain=domain_id())
    try:
        serving = wait_for_line(run, 'serving ws://', timeout=180)[-1]
        port = int(re.search(r'ws://127\.0\.0\.1:(\d+)', serving)[1])
        with FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=60) as client:
            topics = {NS + '/' + t.topic.lstrip('/') for t in LIVE_TOPICS} | {
                f'{NS}/{t}' for t in TF_TOPICS}
            client.wait_for(lambda: topics <= set(client.channels), 120, 'advertisements')
            assert {'parameters', 'time'} <= set(client.server_info['capabilities'])
            schema = client.channels[NS + '/joint_states']['schemaName']
            assert schema == 'sensor_msgs/msg/JointState'
            client.subscribe(sorted(topics))
            streams = (NS + '/tf', NS + '/tip/actual', NS + '/joint_states')
            client.wait_for(lambda: all(len(client.messages.get(t, [])) >= 300
                                        for t in streams),
                            240, '300 transforms, tips and states')
            client.wait_for(lambda: NS + '/robot_description' in client.messages
                            and NS + '/tf_static' in client.messages, 60, 'the latched topics')

            description = client.decoded(NS + '/robot_description')[-1][1].data
            assert '<robot' in description and 'tip' in description
            fixed = [t for _, m in client.decoded(NS + '/tf_static') for t in m.transforms]
            tips = {_stamp(m.header): np.array([m.point.x, m.point.y, m.point.z])
                    for _, m in client.decoded(NS + '/tip/actual')}
            matched = 0
            for _, message in client.decoded(NS + '/tf'):
                stamp = _stamp(message.transforms[0].header)
                if stamp in tips:
                    position = _tip(list(message.transforms) + fixed, 'base_link', 'tip')
                    assert np.abs(position - tips[stamp]).max() <= 1e-9, stamp
                    matched += 1
            assert matched >= 100, (matched, len(tips))
            states = client.decoded(NS + '/joint_states')
            assert [s.name for _, s in states[:1]] == [['joint1', 'joint2', 'joint3']]
            assert client.times and client.times[-1] >= _stamp(states[0][1].header)

            # Parameters: the controller's own validation decides.
            name = NS + '/controller.joint1.lambda'
            old = client.get_parameters([name])[name]
            assert isinstance(old, float) and old > 0
            assert client.set_parameters({name: -1.0}) == {name: old}
            client.wait_for(lambda: client.statuses, 60, 'the refusal')
            assert client.statuses[-1]['level'] == 2
            assert 'joint1.lambda' in client.statuses[-1]['message']
            assert client.set_parameters({name: 0.04}) == {name: 0.04}
            client.wait_for(lambda: any(
                json.loads(m.data)['values'].get('joint1.lambda') == 0.04
                for _, m in client.decoded(NS + '/controller/design')), 120, 'the new design')

            # A run-time path switch: the markers draw the new path.
            kind = NS + '/trajectory.path.kind'
            assert client.set_parameters({kind: 'circle'}) == {kind: 'circle'}
            values = client.get_parameters([NS + '/trajectory.path.center',
                                            NS + '/trajectory.path.circle.radius'])
            center = np.array(values[NS + '/trajectory.path.center'])
            radius = values[NS + '/trajectory.path.circle.radius']

            def drawn_radii():
                markers = client.latest(NS + '/markers')
                if markers is None:
                    return np.array([0.0])
                reference = [m for m in markers.markers if m.ns == 'reference'][0]
                points = np.array([[p.x, p.y, p.z] for p in reference.points])
                return np.linalg.norm(points - center, axis=1)

            client.wait_for(lambda: np.ptp(drawn_radii()) < 1e-9, 120, 'circle markers')
            assert drawn_radii() == pytest.approx(radius, abs=1e-9)
    finally:
        code = stop(run, signal.SIGINT, timeout=120)
    assert code in (0, 130), code
