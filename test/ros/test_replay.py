"""
``resonant-ctrl replay`` in real processes: same messages, same order, recorded timing and QoS.

A bag is written with ``BagWriter`` from exact CDR bytes; ``python -m resonant_ctrl.cli.replay``
republishes it while a listener process records the raw bytes and source timestamps.
"""

from __future__ import annotations

import json
from pathlib import Path
import re
import subprocess

import pytest
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from resonant_ctrl.bag.qos import QosProfileData  # noqa: I100 - the package, the test helpers
from resonant_ctrl.bag.writer import BagWriter
from resonant_ctrl.cli import main as umbrella
from resonant_ctrl.cli import replay
from support import ROOT
from support.bags import cdr
from support.peer import joint_state, LATCHED_TOPIC, OMEGA0, SCRIPT, tip_point
from support.ros import Process, processes, python, ros_domain

WALL = 1_700_000_000_000_000_000
PER_TOPIC = 500
STEP_NS = 2_000_000  # 2 ms between samples: the recording spans 1 s
TOPICS = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/tip/reference': 'geometry_msgs/msg/PointStamped',
    '/tip/actual': 'geometry_msgs/msg/PointStamped',
}


def write_bag(path: Path) -> list[tuple[str, bytes]]:
    """Write the test bag; return ``(topic, bytes)`` in log-time order."""
    rows: list[tuple[int, str, bytes]] = [(WALL - 5_000_000, LATCHED_TOPIC,
                                           cdr(Float64(data=OMEGA0)))]
    for k in range(PER_TOPIC):
        t = WALL + k * STEP_NS
        rows.append((t + 10_000, '/tip/reference', cdr(tip_point(k, actual=False))))
        rows.append((t + 20_000, '/joint_states', cdr(joint_state(k), ('js',))))
        rows.append((t + 30_000, '/tip/actual', cdr(tip_point(k, actual=True))))
    with BagWriter(path, chunk_size=32 * 1024) as writer:
        writer.add_topic(LATCHED_TOPIC, 'std_msgs/msg/Float64', QosProfileData.latched())
        for topic, type_name in TOPICS.items():
            writer.add_topic(topic, type_name, QosProfileData())  # reliable, volatile
        # Written topic after topic, not in log-time order: replay must sort.
        for log_ns, topic, data in sorted(rows, key=lambda r: (r[1], r[0])):
            writer.write(topic, data, log_ns, log_ns - 5_000)
    rows.sort(key=lambda r: r[0])
    return [(topic, data) for _, topic, data in rows]


def listen_command(out: Path, expect: int, clock: bool) -> list[str]:
    """Return the command line of the listener."""
    specs = [f'{t}:{ty}:vol' for t, ty in TOPICS.items()]
    specs.append(f'{LATCHED_TOPIC}:std_msgs/msg/Float64:tl')
    if clock:
        specs.append('/clock:rosgraph_msgs/msg/Clock:vol')
    return python(SCRIPT, 'listen', '--topics', *specs,
                  '--expect', str(expect), '--out', str(out), '--timeout', '20')


def read_received(path: Path) -> tuple[dict, list[dict]]:
    """Return the listener's publisher durabilities and received messages."""
    lines = path.read_text().splitlines()
    return json.loads(lines[0])['publisher_durability'], [json.loads(x) for x in lines[1:]]


def test_replay_same_messages_same_order_timing_qos_clock(tmp_path):
    bag = tmp_path / 'recorded'
    expected = write_bag(bag)
    out = tmp_path / 'received.jsonl'
    rate = 2.0
    with ros_domain() as domain, processes() as procs:
        listener = Process(listen_command(out, len(expected), clock=True), domain, tmp_path,
                           'listener')
        procs.append(listener)
        assert listener.wait_for('READY', 30), listener.output()
        player = Process(python('-m', 'resonant_ctrl.cli.replay', str(bag), '--rate',
                                str(rate), '--clock', '50', '--wait-for-subscribers', '1',
                                '--delay', '0'), domain, tmp_path, 'replay')
        procs.append(player)
        assert player.wait(40) == 0, player.output()
        assert listener.wait(40) == 0, listener.output()
    assert f'published {len(expected)} messages' in player.output()
    durability, received = read_received(out)
    messages = [m for m in received if m['topic'] != '/clock']
    clocks = [m for m in received if m['topic'] == '/clock']

    # Same messages, byte for byte, in the same order per topic and, by send time, overall.
    assert len(messages) == len(expected)
    for topic in [*TOPICS, LATCHED_TOPIC]:
        assert [m['data'] for m in messages if m['topic'] == topic] == [
            d.hex() for t, d in expected if t == topic], topic
    by_send = sorted(messages, key=lambda m: m['source_ns'])
    assert [(m['topic'], m['data']) for m in by_send] == [(t, d.hex()) for t, d in expected]

    # Recorded timing at --rate 2: the 1 s recording replays in 0.5 s, no message before its
    # instant (how late on a busy machine is a benchmark figure, not a test; 50 ms for the
    # first message's own delay). That the rate is applied, the /clock count shows below.
    stream = [m['source_ns'] for m in by_send if m['topic'] != LATCHED_TOPIC]
    span = (stream[-1] - stream[0]) * 1e-9
    assert span > 0.45, span

    # The latched topic is published transient local, the streams volatile (as recorded).
    assert durability[LATCHED_TOPIC] == [1]
    assert durability['/joint_states'] == [2]

    # /clock carries the recording's log times, monotonic, ending at the last message.
    times = []
    for m in clocks:
        msg = deserialize_message(bytes.fromhex(m['data']), Clock)
        times.append(msg.clock.sec * 1_000_000_000 + msg.clock.nanosec)
    # The first and the last, and one each 20 ms of wall time in between: at rate 2, 40 ms of
    # the recording per clock at least (late ones are skipped, never sent in a burst), so at
    # most 2 + 1.005 s / 40 ms of them; rate 1 would give twice as many.
    recording_s = ((PER_TOPIC - 1) * STEP_NS + 30_000 + 5_000_000) * 1e-9
    assert 3 <= len(times) <= 2 + int(recording_s / rate / 0.02), times
    assert times == sorted(times)
    assert times[0] >= WALL - 5_000_000
    assert times[-1] == WALL + (PER_TOPIC - 1) * STEP_NS + 30_000


def test_replay_topics_subset_and_loop(tmp_path):
    bag = tmp_path / 'recorded'
    expected = [(t, d) for t, d in write_bag(bag) if t == '/tip/actual']
    out = tmp_path / 'received.jsonl'
    with ros_domain() as domain, processes() as procs:
        listener = Process(listen_command(out, 2 * len(expected), clock=False), domain,
                           tmp_path, 'listener')
        procs.append(listener)
        assert listener.wait_for('READY', 30), listener.output()
        player = Process(python('-m', 'resonant_ctrl.cli.replay', str(bag), '--rate', '4',
                                '--topics', '/tip/actual', '--loop',
                                '--wait-for-subscribers', '1', '--delay', '0'),
                         domain, tmp_path, 'replay')
        procs.append(player)
        assert listener.wait(40) == 0, listener.output()
        assert player.stop() == 0, player.output()
    _, received = read_received(out)
    assert {m['topic'] for m in received} == {'/tip/actual'}
    data = [m['data'] for m in received]
    one = [d.hex() for _, d in expected]
    assert len(data) >= 2 * len(one)
    assert data[:2 * len(one)] == one + one


def test_replay_errors(tmp_path, capsys):
    not_a_bag = tmp_path / 'empty'
    not_a_bag.mkdir()
    assert replay.main([str(not_a_bag)]) == 2
    assert 'not a rosbag2 bag' in capsys.readouterr().err
    assert replay.main([str(tmp_path / 'missing')]) == 2
    assert 'no such bag' in capsys.readouterr().err
    bag = tmp_path / 'recorded'
    write_bag(bag)
    assert replay.main([str(bag), '--topics', '/tip/actual', '/nope', '/also_not']) == 2
    err = capsys.readouterr().err
    assert '/also_not, /nope' in err and '/joint_states' in err
    with pytest.raises(SystemExit):
        replay.main([str(bag), '--rate', '0'])


def test_replay_is_a_subcommand_and_a_module():
    args = umbrella.build_parser().parse_args(['replay', 'somewhere', '--rate', '3'])
    assert args.handler is replay.run and args.rate == 3.0
    result = subprocess.run(python('-m', 'resonant_ctrl.cli.replay', '--help'),
                            capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert result.returncode == 0 and '--clock' in result.stdout


def test_replay_live_serves_the_recording_to_a_foxglove_client(tmp_path):
    """``replay --live``: the bag's streams and /tf, the clients' time on the recorded stamps."""
    from support.foxglove import FoxgloveClient

    bag = tmp_path / 'recorded'
    write_bag(bag)
    with ros_domain() as domain, processes() as procs:
        player = Process(python('-m', 'resonant_ctrl.cli.replay', str(bag), '--live', '0',
                                '--loop', '--delay', '0'), domain, tmp_path, 'replay')
        procs.append(player)
        assert player.wait_for('serving ws://', 120), player.output()
        port = int(re.search(r'ws://127\.0\.0\.1:(\d+)', player.output())[1])
        with FoxgloveClient(f'ws://127.0.0.1:{port}', timeout=60) as client:
            client.wait_for(lambda: {'/joint_states', '/tf'} <= set(client.channels), 60,
                            'advertisements')
            client.subscribe(['/joint_states', '/tf', '/trajectory/omega0'])
            client.wait_for(lambda: len(client.messages.get('/tf', [])) >= 10
                            and len(client.times) >= 10
                            and '/trajectory/omega0' in client.messages, 120,
                            'transforms, times and the latched omega0')
            recorded = {k * 1_000_000 for k in range(PER_TOPIC)}
            # The clients' clock is the recording's (the states' stamps), not the wall clock.
            assert set(client.times) <= recorded
            for _, message in client.decoded('/tf'):
                assert message.transforms[0].header.stamp.nanosec in recorded
            assert client.decoded('/trajectory/omega0')[-1][1].data == OMEGA0
        assert player.stop() == 0, player.output()
    assert 'live_view' in player.output()
