"""
Reliability on the real nodes (docs/reliability.md has the table of the cases).

Bad configuration, bad messages, stale data, saturation, dead nodes, recording faults and the
network scope. Each test runs real node processes in its own ROS domain. Messages are injected
and observed by a probe: an rclpy node in this test process, with its own context in the
test's domain.
"""

from collections import defaultdict
import contextlib
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import warnings

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from resonant_ctrl.bag.reader import BagReader
from resonant_ctrl.config import (
    bank_settings, effective_values, load_params_file, motor_bank, RunConfig,
    start_joint_positions)
from resonant_ctrl.controller.bank import ControllerBank
from resonant_ctrl.kinematics.arm import ArmGeometry
from resonant_ctrl.nodes.common import REALTIME_STREAM_QOS, STREAM_QOS
from resonant_ctrl.study import simulate_config
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from support import ROOT
from support.ros import (
    CONFIG, domain_id, PDEATHSIG, resonant_ctrl, ros_env, start_node, start_run, stop,
    wait_for_line)
import yaml

pytestmark = pytest.mark.graph

JOINTS = ['joint1', 'joint2', 'joint3']
#: What the probe publishes and subscribes with: the lockstep streams' QoS.
QOS = STREAM_QOS
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
MS = 1_000_000
ERROR = DiagnosticStatus.ERROR


class Probe:
    """An rclpy node in the test process, in the given domain, that records what it hears."""

    def __init__(self, domain):
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('probe', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = defaultdict(list)
        self.publishers = {}

    def listen(self, topic, msg_type, qos=QOS):
        """Record every message on ``topic`` into ``received[topic]``."""
        self.node.create_subscription(msg_type, topic, self.received[topic].append, qos)

    def publisher(self, topic, msg_type, qos=QOS):
        """Create the publisher of ``topic`` once; return it."""
        if topic not in self.publishers:
            self.publishers[topic] = self.node.create_publisher(msg_type, topic, qos)
        return self.publishers[topic]

    def spin(self, seconds):
        """Process callbacks for ``seconds``."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def until(self, condition, what, timeout=30.0):
        """Spin until ``condition()`` holds and return its value; fail after ``timeout``."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            value = condition()
            if value:
                return value
            self.executor.spin_once(timeout_sec=0.01)
        raise AssertionError(f'timed out waiting for {what}')

    def status(self, name, since=0, level=None):
        """Return the last /diagnostics status ``name`` (of ``level``) after index ``since``."""
        found = None
        for array in self.received['/diagnostics'][since:]:
            for status in array.status:
                if status.name == name and (level is None or status.level == level):
                    found = status
        return found

    def close(self):
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@contextlib.contextmanager
def probe_in(domain):
    """Yield a :class:`Probe` in ``domain`` and close it afterwards."""
    probe = Probe(domain)
    try:
        yield probe
    finally:
        probe.close()


def values_of(status):
    """Return the key-value pairs of a diagnostics status as a dict."""
    return {kv.key: kv.value for kv in status.values} if status is not None else {}


def joint_state(stamp_ns, positions, names=JOINTS):
    """Return a JointState with ``position`` (or, for commands, use ``effort=``)."""
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.name = list(names)
    msg.position = [float(p) for p in positions]
    return msg


def clock(stamp_ns):
    """Return a /clock message."""
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


def stamp_ns(msg):
    """Return the header stamp of ``msg`` in ns."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def kill_all(*processes, timeout=15):
    """Stop every process that still runs (SIGINT, then SIGKILL)."""
    for process in processes:
        if process is not None and process.poll() is None:
            process.send_signal(signal.SIGINT)
    for process in processes:
        if process is not None:
            try:
                process.wait(timeout)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def wait_for_all(process, needles, timeout=60.0):
    """Read the output until every needle has been seen, in any order; return the lines."""
    lines, missing = [], set(needles)
    while missing:
        needle = sorted(missing)[0]
        try:
            lines += wait_for_line(process, needle, timeout=timeout)
        except AssertionError:
            raise AssertionError(f'{sorted(missing)} not seen; output:\n' + ''.join(lines))
        missing = {n for n in missing if not any(n in line for line in lines)}
    return lines


def children_of(pid):
    """Return ``{node name: pid}`` of the node processes ``resonant-ctrl run`` started."""
    found = {}
    for child in subprocess.run(['pgrep', '-P', str(pid)], capture_output=True,
                                text=True).stdout.split():
        with contextlib.suppress(OSError):
            command = Path(f'/proc/{child}/cmdline').read_bytes().split(b'\0')
            for part in command:
                if part.startswith(b'resonant_ctrl.nodes.'):
                    found[part.decode().rsplit('.', 1)[1]] = int(child)
    return found


def running(pid):
    """Return whether ``pid`` runs (exists and is not a zombie waiting to be reaped)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return False
    return not stat.rsplit(') ', 1)[-1].startswith('Z')


def reap(pids):
    """SIGKILL whichever of ``pids`` still runs (a test that failed half-way); return them."""
    alive = [pid for pid in pids if running(pid)]
    for pid in alive:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    return alive


def write_config(path, change):
    """Write config/tracking.yaml with ``change(data)`` applied; return the path."""
    data = yaml.safe_load(CONFIG.read_text())
    change(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


# -- case 1: configuration ----------------------------------------------------------------------


def _section(name):
    return lambda data: data[name]['ros__parameters']


BAD_CONFIGS = {
    'missing file': (None, 'cannot read params file', 'No such file'),
    'not yaml': ('controller:\n  ros__parameters:\n    a: [1, 2.0\n', 'is not valid YAML',
                 'line 4'),
    'mixed list': ('/**:\n  ros__parameters:\n    path:\n      center: [0, 0.5, 0.2]\n',
                   'path.center = [0, 0.5, 0.2] mixes float and int', 'write 0.0'),
    'unknown key': (lambda d: _section('controller')(d)['joint2'].update(lamda=0.03),
                    "controller: unknown parameter 'joint2.lamda'",
                    "did you mean 'joint2.lambda'"),
    'unknown section': (lambda d: d.update(controler={'ros__parameters': {'omega0': 1.0}}),
                        "unknown node section 'controler'", "did you mean 'controller'"),
    'wrong type': (lambda d: _section('controller')(d).update(method=3),
                   'controller: method = 3 is invalid', 'one of tustin_prewarp'),
    'out of range': (lambda d: _section('controller')(d)['joint2'].update({'lambda': -1.0}),
                     'controller: joint2.lambda = -1.0 is invalid', '> 0 and <= 10 [s]'),
    'outside the reach': (
        lambda d: _section('/**')(d)['path'].update(center=[0.0, 0.9, 0.2]),
        'leaves the reach of the arm', 'point (0.2, 0.9, 0.2) m is 0.927362 m from the '
        'shoulder (0, 0, 0.3); reach is 0 to 0.8 m'),
    'joint limit on the path': (
        lambda d: _section('/**')(d)['arm'].update(upper_limits=[1.5, 1.6, 2.6]),
        'the path violates the joint limits', 'joint1 = 1.5001 rad outside [-2.9, 1.5]'),
    'start pose past a limit': (
        lambda d: _section('motor_sim')(d).update(initial_offset=[0.0, 1.0, 0.0]),
        'motor_sim: the start pose', 'joint2 = 1.63306 rad outside [-1.6, 1.6]'),
    'shared ts set for one node': (
        lambda d: _section('controller')(d).update(ts=0.002),
        'ts is shared by controller and motor_sim and must be set once, under /**',
        'controller gets 0.002 from params file'),
}


#: Cases run as a real ``resonant-ctrl run`` process; the others call the same command
#: in-process (it starts nothing before the check, so the outcome is the same, and faster).
SUBPROCESS_CASES = ('missing file', 'outside the reach', 'mixed list')


@pytest.mark.parametrize('case', sorted(BAD_CONFIGS))
def test_run_refuses_a_bad_config_before_starting_anything(case, tmp_path, capsys):
    from resonant_ctrl.cli.main import main
    content, *expected = BAD_CONFIGS[case]
    path = tmp_path / 'bad.yaml'
    if isinstance(content, str):
        path.write_text(content)
    elif content is not None:
        write_config(path, content)
    bag = tmp_path / 'bag'
    arguments = ['run', '--config', path, '--loops', 1, '--bag', bag]
    if case in SUBPROCESS_CASES:
        result = resonant_ctrl(*arguments, check=False, timeout=60)
        code, out, err = result.returncode, result.stdout, result.stderr
    else:
        code = main([str(a) for a in arguments])
        out, err = capsys.readouterr()
    assert code == 2, out + err
    message = err.strip()
    assert message.count('\n') == 0, message  # one line
    assert str(path) in message and all(part in message for part in expected), message
    assert out == '', 'nothing was started'
    assert not bag.exists()


@pytest.mark.parametrize('node, arguments, expected', [
    ('controller', ['--params-file', '/no/such.yaml'],
     'cannot read params file /no/such.yaml: No such file or directory'),
    ('controller', ['-p', 'controller:joint2.lambda:=abc'],
     "-p controller:joint2.lambda:=abc: controller: joint2.lambda = 'abc' is invalid: must be "
     'a finite number > 0 and <= 10 [s]'),
    ('trajectory', ['-p', 'trajectory:path.speed:=-0.2'],
     'path.speed = -0.2 is invalid: must be a finite number > 0 and <= 10 [m/s]'),
    ('ik', ['-p', 'ik:arm.elbow:=sideways'],
     "arm.elbow = 'sideways' is invalid: must be one of up, down"),
    ('motor_sim', ['-p', 'motor_sim:noise:=0.1'], "motor_sim: unknown parameter 'noise'"),
])
def test_node_refuses_bad_parameters_with_one_message(node, arguments, expected):
    process = start_node(node, *arguments, domain=domain_id())
    output, _ = process.communicate(timeout=60)
    assert process.returncode == 2, output
    assert expected in output, output
    assert 'Traceback' not in output, output


def test_node_refuses_an_unknown_key_in_its_own_section(tmp_path):
    path = write_config(tmp_path / 'typo.yaml',
                        lambda d: _section('controller')(d).update(stale_timout=0.5))
    process = subprocess.Popen(
        PDEATHSIG + [sys.executable, '-m', 'resonant_ctrl.nodes.controller', '--ros-args',
                     '--params-file', str(path)], stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, env=ros_env(domain_id()))
    output, _ = process.communicate(timeout=60)
    assert process.returncode == 2, output
    assert f"params file {path}: controller: unknown parameter 'stale_timout'; did you mean " \
           "'stale_timeout'?" in output, output


# -- case 3: bad messages on every input --------------------------------------------------------


def test_controller_drops_bad_messages_and_holds_the_last_good_ones():
    domain = domain_id()
    controller = start_node('controller', '-p', 'controller:use_sim_time:=true', domain=domain)
    steps = 20
    try:
        with probe_in(domain) as probe:
            probe.listen('/motor_commands', JointState)
            probe.listen('/diagnostics', DiagnosticArray, DIAGNOSTICS_QOS)
            omega0 = probe.publisher('/trajectory/omega0', Float64)
            setpoints = probe.publisher('/joint_setpoints', JointState)
            states = probe.publisher('/joint_states', JointState)
            ticks = probe.publisher('/clock', Clock)
            probe.until(lambda: omega0.get_subscription_count() and
                        setpoints.get_subscription_count() and states.get_subscription_count()
                        and ticks.get_subscription_count(), 'the controller to subscribe')
            sim_time = [0]

            def diagnostics_until(key):
                # The diagnostics timer runs on the sim time the probe publishes: a second on.
                def seen():
                    if key in values_of(probe.status('controller: control loop')):
                        return True
                    sim_time[0] += 1000 * MS
                    ticks.publish(clock(sim_time[0]))
                    probe.spin(0.2)
                    return False
                probe.until(seen, f'{key} on the controller diagnostics')

            ticks.publish(clock(0))
            # /trajectory/omega0 is latched (depth 1): one value at a time, each seen on
            # /diagnostics before the next.
            for value, key in ((math.nan, 'dropped_omega0_nonfinite'),
                               (-1.0, 'dropped_omega0_range')):
                omega0.publish(Float64(data=value))
                diagnostics_until(key)
            omega0.publish(Float64(data=1.3))
            rng = np.random.default_rng(1)
            good_setpoints = [(0.9 + 0.01 * k, 0.6, -1.5 - 0.01 * k) for k in range(steps)]
            good_states = [tuple(np.array(s) + rng.normal(0, 1e-3, 3)) for s in good_setpoints]
            for k in range(steps):
                t = k * MS
                if k == 3:
                    setpoints.publish(joint_state(t, good_setpoints[k], ['a', 'b', 'c']))
                if k == 6:
                    setpoints.publish(joint_state(t, (math.inf, 0.0, 0.0)))
                if k == 8:
                    setpoints.publish(joint_state(2 * MS, good_setpoints[2]))
                    setpoints.publish(joint_state(t + 10_000 * MS, good_setpoints[k]))
                if k == 2:  # a valid permutation of the names: reordered, not dropped
                    setpoints.publish(joint_state(t, good_setpoints[k][::-1], JOINTS[::-1]))
                else:
                    setpoints.publish(joint_state(t, good_setpoints[k]))
                if k == 1:
                    states.publish(joint_state(t, (0.1, math.nan, 0.2)))
                if k == 4:
                    states.publish(joint_state(t, (0.1, 0.2)))
                if k == 5:
                    states.publish(joint_state(t, (0.1, 1e6, 0.2)))
                states.publish(joint_state(t, good_states[k]))
                if k == 7:
                    states.publish(joint_state(3 * MS, good_states[3]))
                    states.publish(joint_state(t + 10_000 * MS, good_states[k]))
            probe.until(lambda: len(probe.received['/motor_commands']) >= steps,
                        'the commands answering the good pairs')
            diagnostics_until('dropped_states_future')
            commands = list(probe.received['/motor_commands'])
            counts = values_of(probe.status('controller: control loop'))
    finally:
        kill_all(controller)
    assert [stamp_ns(c) for c in commands] == [k * MS for k in range(steps)]
    bank = ControllerBank(bank_settings(effective_values(load_params_file(CONFIG),
                                                         'controller'), 1.3))
    expected = [list(bank.update(sp, st)) for sp, st in zip(good_setpoints, good_states)]
    assert np.array_equal(np.array([list(c.effort) for c in commands]), np.array(expected))
    assert all(math.isfinite(v) for c in commands for v in c.effort)
    assert {key: int(value) for key, value in counts.items() if key.startswith('dropped')} == {
        'dropped_setpoints': 4, 'dropped_setpoints_names': 1, 'dropped_setpoints_nonfinite': 1,
        'dropped_setpoints_out_of_order': 1, 'dropped_setpoints_future': 1,
        'dropped_states': 5, 'dropped_states_nonfinite': 1, 'dropped_states_length': 1,
        'dropped_states_range': 1, 'dropped_states_out_of_order': 1,
        'dropped_states_future': 1,
        'dropped_omega0': 2, 'dropped_omega0_nonfinite': 1, 'dropped_omega0_range': 1}


def test_ik_drops_bad_references_and_states():
    domain = domain_id()
    ik = start_node('ik', '-p', 'ik:use_sim_time:=true', '-p', 'ik:diagnostics_period:=0.05',
                    domain=domain)
    arm = ArmGeometry()
    good = [(0.2 - 0.002 * k, 0.5 + 0.001 * k, 0.2) for k in range(10)]
    good_state = (1.19, 0.63, -1.63)
    try:
        with probe_in(domain) as probe:
            probe.listen('/joint_setpoints', JointState)
            probe.listen('/tip/actual', PointStamped)
            probe.listen('/diagnostics', DiagnosticArray, DIAGNOSTICS_QOS)
            references = probe.publisher('/tip/reference', PointStamped)
            states = probe.publisher('/joint_states', JointState)
            ticks = probe.publisher('/clock', Clock)
            probe.until(lambda: references.get_subscription_count() and
                        states.get_subscription_count() and ticks.get_subscription_count(),
                        'ik to subscribe')
            ticks.publish(clock(0))

            def reference(t, point, frame='base_link'):
                msg = PointStamped()
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 1_000_000_000)
                msg.header.frame_id = frame
                msg.point.x, msg.point.y, msg.point.z = point
                return msg

            for k, point in enumerate(good):
                t = k * MS
                bad = {1: reference(t, (math.nan, 0.5, 0.2)),
                       2: reference(t, (0.0, 0.95, 0.2)),           # beyond the reach
                       3: reference(t, (0.0, 0.0, 0.9)),            # q2 past its limit
                       4: reference(t, point, 'map'),
                       5: reference(1 * MS, good[1]),
                       6: reference(t + 10_000 * MS, point)}.get(k)
                if bad is not None:
                    references.publish(bad)
                references.publish(reference(t, point))
            probe.until(lambda: len(probe.received['/joint_setpoints']) >= len(good),
                        'the setpoints')

            # The states are sampled (tip_actual_rate, 100 Hz of sim time): one at a time, and
            # the clock moves on until its sample shows, as a tip or as a drop counted.
            now = [1000 * MS]

            def dropped(key):
                return int(values_of(probe.status('ik: kinematics')).get(key, 0))

            def offer(msg, shown, what):
                states.publish(msg)

                def moved_on():
                    now[0] += 20 * MS
                    ticks.publish(clock(now[0]))
                    probe.spin(0.02)
                    return shown()
                probe.until(moved_on, what)

            offer(joint_state(now[0], (0.1, 0.2), JOINTS[:2]),
                  lambda: dropped('dropped_states_length') == 1, 'the short state dropped')
            offer(joint_state(now[0], (0.1, 0.2, 0.3), ['x', 'joint2', 'joint3']),
                  lambda: dropped('dropped_states_names') == 1, 'the misnamed state dropped')
            published = []
            for k in range(len(good)):
                published.append(now[0])
                offer(joint_state(now[0], good_state),
                      lambda: len(probe.received['/tip/actual']) > k, f'tip {k}')
            # Until its diagnostics count every reference sent (the good ones and the six bad):
            # then whatever setpoint ik published has been counted there, and received here.
            probe.until(lambda: values_of(probe.status('ik: kinematics')).get(
                'references_in') == str(len(good) + 6), 'the ik diagnostics')
            setpoints = list(probe.received['/joint_setpoints'])
            tips = list(probe.received['/tip/actual'])
            counts = values_of(probe.status('ik: kinematics'))
    finally:
        kill_all(ik)
    assert counts['setpoints_out'] == str(len(good)), counts
    assert [stamp_ns(s) for s in setpoints] == [k * MS for k in range(len(good))]
    q = None
    for setpoint, point in zip(setpoints, good):
        q = arm.inverse(point, q_prev=q)
        assert list(setpoint.position) == list(q)
    assert [stamp_ns(tip) for tip in tips] == published
    for tip in tips:
        assert (tip.point.x, tip.point.y, tip.point.z) == tuple(arm.forward(good_state))
    assert {key: int(value) for key, value in counts.items() if key.startswith('dropped')} == {
        'dropped_references': 6, 'dropped_references_nonfinite': 1,
        'dropped_references_unreachable': 2, 'dropped_references_frame': 1,
        'dropped_references_out_of_order': 1, 'dropped_references_future': 1,
        'dropped_states': 2, 'dropped_states_length': 1, 'dropped_states_names': 1}


def test_motor_sim_drops_bad_commands():
    domain = domain_id()
    sim = start_node('motor_sim', '-p', 'motor_sim:wait_for_subscribers:=1', domain=domain)
    steps = 6
    try:
        with probe_in(domain) as probe:
            probe.listen('/joint_states', JointState)
            probe.listen('/diagnostics', DiagnosticArray, DIAGNOSTICS_QOS)
            commands = probe.publisher('/motor_commands', JointState)

            def command(t, volts, names=JOINTS):
                msg = joint_state(t, [], names)
                msg.effort = [float(v) for v in volts]
                return msg

            for k in range(steps):
                probe.until(lambda: len(probe.received['/joint_states']) > k, f'state {k}')
                t = k * MS
                bad = {0: [command(t, (math.nan, 0.0, 0.0)), command(t, (1.0, 2.0)),
                           command(t, (1.0, 2.0, 3.0), ['a', 'b', 'c']),
                           command(t, (1.0, 1e5, 0.0))],
                       1: [command(t + MS, (1.0, 1.0, 1.0))],        # the next step: future
                       2: [command(t - MS, (1.0, 1.0, 1.0))]}.get(k, [])   # old: out of order
                for msg in bad:
                    commands.publish(msg)
                commands.publish(command(t, (1.0, -2.0, 3.0), [] if k == 3 else JOINTS))
            probe.until(lambda: len(probe.received['/joint_states']) > steps, 'the last state')

            def after_the_last_step():
                # A status published before the last command was handled lacks later drops.
                counts = values_of(probe.status('motor_sim: simulation'))
                return counts if int(counts.get('steps', -1)) >= steps else None

            counts = probe.until(after_the_last_step, 'the diagnostics after the last step')
            states = list(probe.received['/joint_states'])
    finally:
        kill_all(sim)
    values = effective_values(load_params_file(CONFIG), 'motor_sim')
    motors = motor_bank(values)
    motors.reset_joints(start_joint_positions(values))
    for k, state in enumerate(states[:steps + 1]):
        assert stamp_ns(state) == k * MS
        assert list(state.position) == [m.measured_joint_position for m in motors.motors]
        motors.step([1.0, -2.0, 3.0])
    assert {key: int(value) for key, value in counts.items() if key.startswith('dropped')} == {
        'dropped_commands': 6, 'dropped_commands_nonfinite': 1, 'dropped_commands_length': 1,
        'dropped_commands_names': 1, 'dropped_commands_range': 1,
        'dropped_commands_future': 1, 'dropped_commands_out_of_order': 1}


def test_trajectory_survives_clock_jumps_and_restarts():
    domain = domain_id()
    trajectory = start_node('trajectory', '-p', 'trajectory:use_sim_time:=true', domain=domain)
    try:
        with probe_in(domain) as probe:
            probe.listen('/tip/reference', PointStamped)
            probe.listen('/diagnostics', DiagnosticArray, DIAGNOSTICS_QOS)
            ticks = probe.publisher('/clock', Clock)
            probe.until(lambda: ticks.get_subscription_count(), 'the trajectory to subscribe')
            ticks.publish(clock(0))
            probe.until(lambda: len(probe.received['/tip/reference']) >= 51, 'references 0..50')
            ticks.publish(clock(10 * MS))
            probe.until(lambda: len(probe.received['/tip/reference']) >= 61, 'references ..60')
            ticks.publish(clock(10 ** 6 * 1000 * MS))   # 1e6 s ahead: resynchronised there
            probe.until(lambda: len(probe.received['/tip/reference']) >= 112, 'the resync')
            sim_time = [0]
            ticks.publish(clock(0))                      # and back: restarted

            def restart_reported():
                # The diagnostics timer runs on sim time: move it on, 0.2 s at a time.
                if values_of(probe.status('trajectory: reference')).get('clock_restarts') == '1':
                    return True
                sim_time[0] += 200 * MS
                ticks.publish(clock(sim_time[0]))
                probe.spin(0.2)
                return False
            probe.until(restart_reported, 'the trajectory diagnostics')
            references = list(probe.received['/tip/reference'])
            counts = values_of(probe.status('trajectory: reference'))
    finally:
        kill_all(trajectory)
    stamps = [stamp_ns(r) for r in references]
    assert stamps[:61] == [k * MS for k in range(61)]
    assert stamps[61:112] == [10 ** 9 * 10 ** 6 + k * MS for k in range(51)]
    assert stamps[112:163] == [k * MS for k in range(51)]
    assert counts['clock_jumps'] == '1' and counts['clock_restarts'] == '1'
    assert all(math.isfinite(r.point.x) for r in references)


# -- cases 4 and 6: stale data, dead nodes, restarts (realtime, nodes started one by one) -------

REALTIME = {name: ['-p', f'{name}:mode:=realtime'] for name in
            ('trajectory', 'ik', 'controller', 'motor_sim')}


class RealtimeGraph:
    """The four nodes in realtime mode, each its own process, and a probe watching them."""

    def __init__(self, domain, probe):
        self.domain = domain
        self.probe = probe
        self.processes = {}
        probe.listen('/motor_commands', JointState, REALTIME_STREAM_QOS)  # best effort
        probe.listen('/diagnostics', DiagnosticArray, DIAGNOSTICS_QOS)
        for name in REALTIME:
            self.start(name)

    def start(self, name):
        """Start (or restart) one node."""
        self.processes[name] = start_node(name, *REALTIME[name], domain=self.domain)

    def kill(self, name):
        """SIGKILL one node and reap it."""
        process = self.processes.pop(name)
        process.kill()
        process.wait(10)

    def trailing_zeros(self):
        """Return how many of the last commands received are zero volts, in a row."""
        count = 0
        for command in reversed(self.probe.received['/motor_commands']):
            if any(command.effort):
                break
            count += 1
        return count

    def commands_since(self, index):
        """Return the commands received after ``index``."""
        return self.probe.received['/motor_commands'][index:]

    def wait_for_control(self, what):
        """Wait until non-zero commands flow and the controller reports no error."""
        start = len(self.probe.received['/motor_commands'])
        diagnostics = len(self.probe.received['/diagnostics'])
        self.probe.until(lambda: sum(any(c.effort) for c in self.commands_since(start)) > 200
                         and self.level('controller: control loop', diagnostics) in (0, 1),
                         what, timeout=60)  # OK, or WARN for late cycles on a busy machine

    def level(self, name, since=0):
        """Give the severity (0 OK, 1 WARN, 2 ERROR) of the last status ``name``, or None."""
        status = self.probe.status(name, since)
        return None if status is None else status.level[0] if isinstance(
            status.level, bytes) else int(status.level)

    def close(self):
        """Stop every node."""
        kill_all(*self.processes.values())


@pytest.fixture(scope='class')
def realtime_graph():
    domain = domain_id()
    with probe_in(domain) as probe:
        graph = RealtimeGraph(domain, probe)
        try:
            graph.wait_for_control('the realtime graph to control the arm')
            yield graph
        finally:
            graph.close()
    assert all(math.isfinite(v) for c in probe.received['/motor_commands'] for v in c.effort)


class TestRealtimeStaleAndRestarts:
    """One realtime graph (torn down after these tests), its nodes killed and restarted."""

    def test_stale_setpoints_give_zero_volts_and_error_until_they_return(self, realtime_graph):
        graph, probe = realtime_graph, realtime_graph.probe
        graph.kill('trajectory')
        diagnostics = len(probe.received['/diagnostics'])
        probe.until(lambda: probe.status('controller: control loop', diagnostics, ERROR),
                    'the controller to report the stale setpoints')
        status = probe.status('controller: control loop', diagnostics, ERROR)
        assert 'setpoints stale' in status.message and 'zero volts' in status.message
        # Every answer is zero volts from some point on (setpoints still queued when the watchdog
        # tripped may give a few more normal answers first, on a busy machine).
        probe.until(lambda: graph.trailing_zeros() > 100, 'a hundred zero-volt answers in a row')
        graph.start('trajectory')
        graph.wait_for_control('control to resume with fresh setpoints')

    def test_stale_states_give_one_zero_command_and_a_restarted_simulator_resumes(
            self, realtime_graph):
        graph, probe = realtime_graph, realtime_graph.probe
        graph.kill('motor_sim')
        diagnostics = len(probe.received['/diagnostics'])

        def joint_states_stale():
            # The last ERROR status: it names every stale input (on a busy machine the
            # setpoints can be late too, which the status then says as well).
            status = probe.status('controller: control loop', diagnostics, ERROR)
            return status is not None and 'joint states stale' in status.message
        try:
            probe.until(joint_states_stale, 'the controller to report the stale joint states')
        except AssertionError:
            graph.start('motor_sim')  # leave the graph whole for the next test
            raise
        # The last command is zero volts, and stays the last one (states still queued when the
        # watchdog tripped may give a few more answers first, on a busy machine).
        probe.until(lambda: graph.trailing_zeros() >= 1 and probe.status(
            'controller: control loop', diagnostics, ERROR), 'a final zero-volt command')
        count = len(probe.received['/motor_commands'])
        probe.spin(0.5)
        assert len(probe.received['/motor_commands']) == count
        assert graph.trailing_zeros() >= 1, 'the simulator would hold the last command'
        restart = len(probe.received['/diagnostics'])
        graph.start('motor_sim')
        graph.wait_for_control('control to resume with the restarted simulator')
        # And the restarted simulator applies the commands (its subscription matched too).
        probe.until(lambda: values_of(probe.status('motor_sim: simulation', restart)).get(
            'voltages', '0 0 0') != '0 0 0', 'the restarted simulator to apply the commands')

    def test_a_killed_controller_leaves_zero_volts_and_its_restart_resumes(self, realtime_graph):
        graph, probe = realtime_graph, realtime_graph.probe
        graph.kill('controller')
        diagnostics = len(probe.received['/diagnostics'])
        try:
            probe.until(lambda: probe.status('motor_sim: simulation', diagnostics, ERROR),
                        'the simulator to apply zero volts')
        except AssertionError as error:
            last = values_of(probe.status('motor_sim: simulation', diagnostics))
            raise AssertionError(
                f'{error}; publishers of /motor_commands left: '
                f'{probe.node.count_publishers("/motor_commands")}; the simulator says {last}'
            ) from None
        status = probe.status('motor_sim: simulation', diagnostics, ERROR)
        assert 'no motor commands: zero volts applied' in status.message
        assert values_of(status)['voltages'] == '0 0 0'
        graph.start('controller')
        graph.wait_for_control('control to resume with the restarted controller')
        diagnostics = len(probe.received['/diagnostics'])
        # One status with the amplifier watchdog cleared (OK or WARN) that applies the
        # restarted controller's voltages; a single status may carry a zero answer of the
        # controller (stale setpoints for a moment on a loaded machine), so wait for it.

        def applying():
            status = probe.status('motor_sim: simulation', diagnostics)
            return (status is not None and graph.level('motor_sim: simulation', diagnostics)
                    in (0, 1) and values_of(status)['voltages'] != '0 0 0')
        probe.until(applying, 'the simulator to take and apply commands again', timeout=60)


def test_controller_warns_not_errs_when_the_joint_states_publisher_leaves():
    # The end of a simulation: its publisher goes away with it (a killed one stays for the
    # DDS lease and gives the ERROR, as in TestRealtimeStaleAndRestarts).
    domain = domain_id()
    controller = start_node('controller', *REALTIME['controller'], domain=domain)
    try:
        with probe_in(domain) as probe:
            omega0 = probe.publisher('/trajectory/omega0', Float64)
            setpoints = probe.publisher('/joint_setpoints', JointState)
            states = probe.publisher('/joint_states', JointState)
            probe.until(lambda: omega0.get_subscription_count() and
                        setpoints.get_subscription_count() and states.get_subscription_count(),
                        'the controller to subscribe')
            omega0.publish(Float64(data=1.3))

            def publish(seconds, with_states):
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    now = time.time_ns()
                    setpoints.publish(joint_state(now, (0.9, 0.6, -1.5)))
                    if with_states:
                        states.publish(joint_state(now, (0.9, 0.6, -1.5)))
                    probe.spin(0.005)
            publish(1.0, True)
            probe.node.destroy_publisher(states)
            publish(1.5, False)  # fresh setpoints: only the joint states end
        lines = wait_for_line(controller, 'joint states stale', timeout=30)
    finally:
        stop(controller)
    output = ''.join(lines)
    assert 'zero volts (no publisher left)' in lines[-1] and '[WARN]' in lines[-1], output
    assert '[ERROR]' not in output, output


def call(probe, service_type, name, request):
    """Call a service from the probe and return the response."""
    client = probe.node.create_client(service_type, name)
    try:
        probe.until(client.service_is_ready, f'the service {name}')
        future = client.call_async(request)
        probe.until(future.done, f'the answer of {name}')
        return future.result()
    finally:
        probe.node.destroy_client(client)


def set_parameters(probe, node, values):
    """Set parameters of ``node`` one call each; return the SetParametersResults."""
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    results = []
    for name, value in values.items():
        request = SetParameters.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg()]
        results += call(probe, SetParameters, f'/{node}/set_parameters', request).results
    return results


def get_parameters(probe, node, names):
    """Return the current values of parameters of ``node``."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    response = call(probe, GetParameters, f'/{node}/get_parameters',
                    GetParameters.Request(names=list(names)))
    return {name: parameter_value_to_python(value) for name, value in zip(names,
                                                                          response.values)}


def test_lockstep_simulator_names_the_missing_topic_when_the_controller_dies():
    domain = domain_id()
    processes = {}
    try:
        for name in ('trajectory', 'ik', 'controller', 'motor_sim'):
            sim_time = [] if name == 'motor_sim' else ['-p', f'{name}:use_sim_time:=true']
            processes[name] = start_node(name, *sim_time, domain=domain)
        wait_for_line(processes['motor_sim'], 'graph ready', timeout=60)
        with probe_in(domain) as probe:  # a short timeout once running (start-up takes longer)
            assert set_parameters(probe, 'motor_sim', {'timeout': 1.0})[0].successful
        wait_for_line(processes['motor_sim'], 'progress step=', timeout=60)
        processes['controller'].kill()
        output, _ = processes['motor_sim'].communicate(timeout=60)
        assert processes['motor_sim'].returncode == 3, output
        assert 'lockstep timeout: no /motor_commands message answering step' in output, output
        assert 'after 1 s' in output
    finally:
        kill_all(*processes.values())


def test_realtime_simulator_gives_up_when_the_loop_never_closes(tmp_path):
    # No controller: the simulator samples (no subscriber awaited) and no command ever comes.
    # The run must end, naming what is missing, not wait for ever (a DDS match that never
    # happened did that once: docs/performance.md).
    domain = domain_id()
    params = tmp_path / 'alone.yaml'  # after the config: the node's own entries win
    params.write_text('motor_sim:\n  ros__parameters:\n    mode: realtime\n'
                      '    wait_for_subscribers: 0\n    first_command_timeout: 2.0\n'
                      '    rt_priority: 0\n')
    simulator = start_node('motor_sim', '--params-file', str(params), domain=domain)
    try:
        output, _ = simulator.communicate(timeout=120)
        assert simulator.returncode == 3, output
        assert 'no /motor_commands message 2 s after the first sample' in output, output
        assert 'the loop never closed' in output
    finally:
        kill_all(simulator)


# -- case 2: run-time parameter changes ---------------------------------------------------------

INVALID_CHANGES = [
    # (name, value, what the reason must contain)
    ('joint2.lambda', -1.0, ['joint2.lambda', '-1.0', 'Min: 5e-324, Max: 10.0']),
    ('joint2.lambda', 0.0, ['joint2.lambda', 'value: 0.0', 'Min: 5e-324']),  # λ > 0
    ('joint2.lambda', 'abc', ["joint2.lambda = 'abc' is invalid"]),
    ('joint2.lambda', 0.0005, ['joint2.lambda = 0.0005 refused: joint2: ts = 0.001 s is too '
                               'large for this design']),
    ('method', 'foo', ["method = 'foo' is invalid: must be one of tustin_prewarp"]),
    ('omega0', 5000.0, ['omega0', '5000.0', 'Max: 1000.0']),
    ('ts', 0.002, ['read-only parameter: ts']),
    ('stale_timeout', 1.0, ['read-only parameter: stale_timeout']),
]
VALID_CHANGES = [('joint2.lambda', 0.03), ('omega0', 1.35), ('method', 'zoh')]


def test_parameter_changes_rejected_or_switched_without_a_bump(tmp_path):
    import copy
    domain = domain_id()
    bag = tmp_path / 'retune'
    run = start_run('--loops', 0, '--bag', bag, domain=domain)
    switches = []
    try:
        wait_for_line(run, 'graph ready', timeout=60)
        with probe_in(domain) as probe:
            names = sorted({name for name, _, _ in INVALID_CHANGES})
            before = get_parameters(probe, 'controller', names)
            results = [set_parameters(probe, 'controller', {name: value})[0]
                       for name, value, _ in INVALID_CHANGES]
            assert get_parameters(probe, 'controller', names) == before, 'old values kept'
            for name, value in VALID_CHANGES:
                assert set_parameters(probe, 'controller', {name: value})[0].successful
                line = wait_for_line(run, 're-designed after the cycle stamped', timeout=60)[-1]
                switches.append(int(line.split('stamped ')[1].split(' ns')[0]))
        wait_for_line(run, 'real-time factor', timeout=30)
    finally:
        code = stop(run, signal.SIGINT, timeout=60)
    assert code == 130
    for result, (name, value, expected) in zip(results, INVALID_CHANGES):
        assert not result.successful, (name, value)
        assert all(part in result.reason for part in expected), (name, value, result.reason)

    # Replay the recorded pairs through the library: the commands are reproduced exactly, so
    # the rejected changes did not disturb the loop, and each switch is bumpless.
    series = BagReader(bag).series(['/joint_setpoints', '/joint_states', '/motor_commands',
                                    '/trajectory/omega0'])
    commands = series['/motor_commands']
    by_stamp = {name: dict(zip(series[name].stamp_ns, series[name].values['position']))
                for name in ('/joint_setpoints', '/joint_states')}
    values = effective_values(load_params_file(CONFIG), 'controller')
    omega0 = float(series['/trajectory/omega0'].values['data'][-1])
    bank = ControllerBank(bank_settings(values, omega0))
    settings = []
    for name, value in VALID_CHANGES:
        values = dict(values, **{name: value})
        settings.append(bank_settings(values, values['omega0'] or omega0))
    bumps, bounds = [], []
    previous = None
    # The recording stops where it is: its last commands may answer states still unread in
    # the recorder's queue of /joint_states (one topic in order, no gaps: only at the end).
    last_state = max(by_stamp['/joint_states'])
    for stamp, recorded in zip(commands.stamp_ns, commands.values['effort']):
        if stamp > last_state:
            break
        setpoint = tuple(by_stamp['/joint_setpoints'][stamp])
        state = tuple(by_stamp['/joint_states'][stamp])
        if previous in switches:
            old = copy.deepcopy(bank)
            bank = bank.retuned(settings[switches.index(previous)])
            bounds.append(max(bank.feedthrough_bound(old, setpoint, state)))
            bumps.append(float(np.max(np.abs(np.array(old.update(setpoint, state))
                                             - recorded))))
        expected = bank.update(setpoint, state)
        assert np.max(np.abs(np.array(expected) - recorded)) <= 1e-9, stamp
        previous = stamp
    assert len(bumps) == len(VALID_CHANGES)
    assert max(bumps) <= 1e-9, (bumps, bounds)   # the output at each switch is the old one
    print(f'bumps at the switches {bumps} V; without handover {bounds} V')


# -- case 5: saturation -------------------------------------------------------------------------

OFFSET = [0.2, 0.2, 0.2]
#: Documented bound (docs/reliability.md): overshoot of the joint error past zero, relative to
#: the initial offset, with back-calculation anti-windup and the default tuning.
OVERSHOOT_BOUND = 0.17


def test_saturated_start_overshoots_within_the_bound_then_reaches_the_floor(tmp_path):
    from resonant_ctrl.analysis.report import analyze
    config = write_config(tmp_path / 'offset.yaml',
                          lambda d: _section('motor_sim')(d).update(initial_offset=OFFSET))
    bag = tmp_path / 'saturated'
    resonant_ctrl('run', '--loops', 3, '--config', config, '--bag', bag, '--no-analysis')
    series = BagReader(bag).series(['/joint_states', '/joint_setpoints', '/motor_commands'])
    volts = series['/motor_commands'].values['effort']
    error = series['/joint_setpoints'].values['position'] - series['/joint_states'].values[
        'position']
    assert np.max(np.abs(volts)) == 24.0, 'the start saturates the voltage'
    for joint in range(3):
        sign = np.sign(error[0, joint])
        overshoot = max(0.0, float(np.max(-sign * error[:, joint]))) / abs(error[0, joint])
        assert overshoot <= OVERSHOOT_BOUND, (joint, overshoot)
    run, period = simulate_config(config, 3)
    assert np.max(np.abs(volts - run.voltages[:len(volts)])) <= 1e-9, 'graph = oracle'
    normal, _ = simulate_config(CONFIG, 3)
    floor = normal.max_error_per_loop(period)[2] * 1e3
    errors = [loop.max_error_mm for loop in analyze(bag).table.loops]
    assert len(errors) == 3 and errors[0] > 100 * floor
    assert errors[2] == pytest.approx(floor, rel=1e-6)


# -- case 6: a node dies during a run; case 8: the network scope of the run ----------------------


@pytest.mark.parametrize('victim', ['controller', 'motor_sim'])
def test_run_reports_a_dead_node_stops_the_rest_and_keeps_the_bag(victim, tmp_path):
    domain = domain_id()
    bag = tmp_path / 'dead'
    by_name = {}
    env = ros_env(domain)
    env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE')  # the run sets LOCALHOST by itself
    run = start_run('--mode', 'realtime', '--loops', 0, '--bag', bag, domain=domain, env=env)
    try:
        # Control runs (the design, the logger recording the commands, the path started and
        # the loop closed), then two seconds more.
        lines = wait_for_all(run, ['initial design: omega0=', 'recording /motor_commands',
                                   'the loop is closed'])
        for _ in range(2):  # progress lines come each second
            lines += wait_for_line(run, 'real-time factor', timeout=60)
        by_name = children_of(run.pid)
        for pid in by_name.values():
            environ = dict(item.split('=', 1) for item in Path(
                f'/proc/{pid}/environ').read_bytes().decode().split('\0') if '=' in item)
            assert environ['ROS_DOMAIN_ID'] == str(domain)
            assert environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
        assert set(by_name) == {'trajectory', 'ik', 'controller', 'motor_sim', 'mcap_logger'}
        os.kill(by_name[victim], signal.SIGKILL)
        lines += wait_for_line(run, f'FAILED: {victim} was killed by SIGKILL', timeout=60)
        code = run.wait(60)
        lines += run.stdout.readlines()
    finally:
        kill_all(run, timeout=60)
        left = reap(by_name.values())
    output = ''.join(lines)
    assert not left, f'node processes left running: {left}'

    assert code == 1, output
    assert f'ROS_DOMAIN_ID={domain}, discovery LOCALHOST' in output
    assert f'[run] {victim} stopped during the run: stopping the graph' in output
    assert 'mcap_logger: closed' in output, 'the logger finalised the bag'
    reader = BagReader(bag)
    assert not reader.truncated
    assert reader.topics['/motor_commands'].count > 100
    assert all(math.isfinite(v) for _, m in reader.decoded(['/motor_commands'])
               for v in m.effort)


def test_run_stops_the_controller_when_the_simulator_says_finished(tmp_path):
    # Its process takes a while to exit (here 2 s): the controller must not wait for that,
    # or its watchdog (stale_timeout 0.2 s) reports the joint states stale at every end.
    import io
    from resonant_ctrl.graph.plan import GraphPlan, NodeLaunch
    from resonant_ctrl.graph.supervisor import Supervisor
    node = ('import signal, sys, time\n'
            'def done(*_):\n'
            '    open(sys.argv[1], "w").write(repr(time.time()))\n'
            '    sys.exit(0)\n'
            'signal.signal(signal.SIGINT, done)\n'
            'print("up", flush=True)\n'
            'time.sleep(60)\n')
    sim = ('import sys, time\n'
           'time.sleep(1.0)\n'
           'print("[INFO] finished: 1000 steps, sim_time=1.000 s, wall=1.0 s", flush=True)\n'
           'time.sleep(2.0)\n'
           'open(sys.argv[1], "w").write(repr(time.time()))\n')
    names = ('trajectory', 'ik', 'controller', 'motor_sim')
    nodes = [NodeLaunch(name, [sys.executable, '-c', sim if name == 'motor_sim' else node,
                               str(tmp_path / name)], dict(os.environ)) for name in names]
    plan = GraphPlan(nodes=nodes, params_file=tmp_path / 'params.yaml', parameters={},
                     config=RunConfig.from_layers([]), namespace='/', period=1.0, loops=1,
                     duration=1.0, mode='realtime', bag=None)
    out = io.StringIO()
    assert Supervisor(plan, out).run() == 0, out.getvalue()
    stopped = {name: float((tmp_path / name).read_text()) for name in names}
    assert stopped['controller'] < stopped['motor_sim'] - 1.0, out.getvalue()
    assert 'did not' not in out.getvalue() and 'FAILED' not in out.getvalue()


#: A node of a fake graph: writes the time it got SIGINT to argv[1], prints ``LINES`` lines
#: (its last output), exits 0.
FAKE_NODE = ('import os, signal, sys, time\n'
             'def done(*_):\n'
             '    open(sys.argv[1], "w").write(repr(time.time()))\n'
             '    for k in range(int(os.environ.get("LINES", "0"))):\n'
             '        print(f"[INFO] last words {k}")\n'
             '    sys.stdout.flush()\n'
             '    os._exit(0)\n'
             'signal.signal(signal.SIGINT, done)\n'
             'print("up", flush=True)\n'
             'if os.environ.get("RECORDED_AFTER"):\n'
             '    time.sleep(float(os.environ["RECORDED_AFTER"]))\n'
             '    open(sys.argv[1] + ".recorded", "w").write(repr(time.time()))\n'
             '    print("[INFO] recorded every step: 1000 on /joint_states", flush=True)\n'
             'time.sleep(60)\n')
FAKE_SIM = ('import time\n'
            'time.sleep(0.5)\n'
            'print("[INFO] finished: 1000 steps, sim_time=1.000 s, wall=0.5 s", flush=True)\n')


def fake_lockstep_graph(tmp_path, logger_env):
    """Return the plan of a fake lockstep graph with a recorder (``logger_env``: its env)."""
    from resonant_ctrl.graph.plan import GraphPlan, NodeLaunch
    names = ('mcap_logger', 'trajectory', 'ik', 'controller', 'motor_sim')
    nodes = [NodeLaunch(name, [sys.executable, '-c', FAKE_SIM if name == 'motor_sim' else
                               FAKE_NODE, str(tmp_path / name)],
                        dict(os.environ, **(logger_env if name == 'mcap_logger' else {})))
             for name in names]
    return GraphPlan(nodes=nodes, params_file=tmp_path / 'params.yaml', parameters={},
                     config=RunConfig.from_layers([]), namespace='/', period=1.0, loops=1,
                     duration=1.0, mode='lockstep', bag=tmp_path / 'bag')


def test_lockstep_run_stops_the_publishers_once_the_recorder_has_every_step(tmp_path):
    # A reliable publisher that goes takes what the recorder has not acknowledged with it:
    # the graph runs on until the recorder says it has every step (here 2 s after the end),
    # and every line the recorder prints as it stops is in the output.
    import io
    from resonant_ctrl.graph.supervisor import Supervisor
    plan = fake_lockstep_graph(tmp_path, {'RECORDED_AFTER': '2.0', 'LINES': '300'})
    out = io.StringIO()
    assert Supervisor(plan, out).run() == 0, out.getvalue()
    recorded = float((tmp_path / 'mcap_logger.recorded').read_text())
    stopped = {name: float((tmp_path / name).read_text())
               for name in ('trajectory', 'ik', 'controller', 'mcap_logger')}
    assert min(stopped.values()) > recorded, out.getvalue()
    assert stopped['mcap_logger'] == max(stopped.values()), 'the recorder stops last'
    output = out.getvalue()
    assert all(f'last words {k}\n' in output for k in range(300)), output[-2000:]
    assert 'FAILED' not in output and 'has not received' not in output


def test_lockstep_run_stops_the_graph_when_the_recorder_never_has_every_step(
        tmp_path, monkeypatch):
    import io
    from resonant_ctrl.graph import supervisor
    monkeypatch.setattr(supervisor, 'RECORDING_TIMEOUT', 1.0)
    out = io.StringIO()
    # The supervisor itself exits 0: resonant-ctrl run then finds the missing steps in the bag.
    assert supervisor.Supervisor(fake_lockstep_graph(tmp_path, {}), out).run() == 0
    assert ('[run] the recorder has not received every step 1 s after the simulator '
            'finished: stopping the graph') in out.getvalue()
    assert all((tmp_path / name).is_file() for name in ('controller', 'mcap_logger'))


def test_node_environment_keeps_discovery_on_this_host_by_default(monkeypatch):
    from resonant_ctrl.graph.plan import node_environment
    from resonant_ctrl.graph.transport import describe_transport
    monkeypatch.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    monkeypatch.delenv('ROS_DOMAIN_ID', raising=False)
    monkeypatch.delenv('FASTDDS_DEFAULT_PROFILES_FILE', raising=False)
    monkeypatch.delenv('FASTDDS_BUILTIN_TRANSPORTS', raising=False)
    env = node_environment(42)
    # LOCALHOST, written as the graph's own Fast DDS profile (resonant_ctrl.graph.transport)
    assert describe_transport(env) == 'LOCALHOST (UDPv4, no shared memory)'
    assert env['ROS_DOMAIN_ID'] == '42'
    assert node_environment(42, graph=False)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_DOMAIN_ID' not in node_environment(None)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    monkeypatch.setenv('ROS_DOMAIN_ID', '7')
    env = node_environment(None)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET' and env['ROS_DOMAIN_ID'] == '7'
    assert env['FASTDDS_BUILTIN_TRANSPORTS'].startswith('UDPv4?sockets_size=')
    launch = (ROOT / 'launch' / 'tracking.launch.py').read_text()
    assert "SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE'" in launch
    assert "default_value='LOCALHOST'" in launch


def test_launch_file_takes_a_domain_id_as_run_does():
    # launch and launch_ros are not installed here: check the source and its own function.
    import ast
    launch = (ROOT / 'launch' / 'tracking.launch.py').read_text()
    compile(launch, 'tracking.launch.py', 'exec')
    assert "DeclareLaunchArgument('domain_id'" in launch
    assert "EnvironmentVariable('ROS_DOMAIN_ID',\n" in launch and "default_value='0')" in launch
    assert 'domain_id=_domain_id(' in launch and 'additional_env=' in launch
    tree = ast.parse(launch)
    function = next(n for n in tree.body if getattr(n, 'name', '') == '_domain_id')
    scope = {}
    exec(compile(ast.Module(body=[function], type_ignores=[]), 'launch', 'exec'), scope)
    assert [scope['_domain_id'](text) for text in ('42', ' 7 ', '', '0', '232')] == [
        42, 7, 0, 0, 232]
    for bad in ('233', '-1', 'x'):
        with pytest.raises(ValueError, match='domain_id must be 0..232'):
            scope['_domain_id'](bad)


def test_launch_file_runs_the_graph_in_a_namespace():
    # launch_ros is not installed here (no wheel): the source, and its own _namespace function
    # with launch's two objects it reads stood in for (a PushROSNamespace is the context's
    # 'ros_namespace' launch configuration).
    import ast
    from resonant_ctrl.graph.plan import graph_remaps, normalize_namespace
    launch = (ROOT / 'launch' / 'tracking.launch.py').read_text()
    assert "DeclareLaunchArgument('namespace'" in launch
    assert 'namespace=namespace,' in launch and 'namespace=plan.namespace' in launch
    assert 'remappings=graph_remaps(plan.namespace)' in launch
    function = next(n for n in ast.parse(launch).body if getattr(n, 'name', '') == '_namespace')

    class Context:
        def __init__(self, pushed, given):
            self.launch_configurations = {'ros_namespace': pushed, 'namespace': given}

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context.launch_configurations[self.name]

    scope = {'LaunchConfiguration': LaunchConfiguration,
             'normalize_namespace': normalize_namespace}
    exec(compile(ast.Module(body=[function], type_ignores=[]), 'launch', 'exec'), scope)
    assert scope['_namespace'](Context('', '')) == '/'
    assert scope['_namespace'](Context('/robots', 'arm1')) == '/robots/arm1'
    assert scope['_namespace'](Context('arm2', '')) == '/arm2'
    assert graph_remaps('/arm2') == [('/clock', '/arm2/clock'),
                                     ('/diagnostics', '/arm2/diagnostics')]


def test_domain_ids_are_leased_until_the_test_ends():
    from support.ros import DOMAIN_HIGH, DOMAIN_LOW, lease_domain, leases_per_test
    with leases_per_test():
        domain = domain_id()
        assert DOMAIN_LOW <= domain <= DOMAIN_HIGH
        # A lock per open file: another lease, in this process or any other, cannot take it.
        with pytest.raises(RuntimeError, match=f'no free ROS domain id in {domain}..{domain}'):
            with lease_domain(domain, domain):
                pass
        assert domain_id() != domain
    with lease_domain(domain, domain) as again:  # released with the block
        assert again == domain
    with pytest.raises(ValueError, match='within 1..232'):
        with lease_domain(0, 10):
            pass


def test_run_refuses_a_domain_id_out_of_range():
    result = resonant_ctrl('run', '--domain-id', 233, '--loops', 1, check=False, timeout=60)
    assert result.returncode == 2
    assert '--domain-id must be 0..232, got 233' in result.stderr


# -- case 7: recording faults -------------------------------------------------------------------


def test_run_refuses_an_unwritable_bag_folder_before_starting(tmp_path):
    result = resonant_ctrl('run', '--loops', 1, '--bag', '/proc/x', check=False, timeout=60)
    assert result.returncode == 2 and result.stdout == ''
    assert 'cannot create the bag /proc/x: /proc is not writable' in result.stderr
    existing = tmp_path / 'exists'
    existing.mkdir()
    result = resonant_ctrl('run', '--loops', 1, '--bag', existing, check=False, timeout=60)
    assert result.returncode == 2 and f'bag {existing} already exists' in result.stderr


@contextlib.contextmanager
def tmpfs(path, options):
    """Mount a tmpfs at ``path`` (skip the test where that is not allowed)."""
    path.mkdir()
    mounted = subprocess.run(['mount', '-t', 'tmpfs', '-o', options, 'tmpfs', str(path)],
                             capture_output=True, text=True)
    if mounted.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs here: {mounted.stderr.strip()}')
    try:
        yield path
    finally:
        subprocess.run(['umount', '-l', str(path)], check=False)


def test_run_refuses_a_read_only_folder(tmp_path):
    with tmpfs(tmp_path / 'ro', 'ro,size=1m') as folder:
        result = resonant_ctrl('run', '--loops', 1, '--bag', folder / 'bag', check=False,
                               timeout=60)
    assert result.returncode == 2 and result.stdout == ''
    assert f'{folder} is not writable (Read-only file system)' in result.stderr


def test_full_disk_is_reported_and_the_bag_so_far_stays_readable(tmp_path):
    with tmpfs(tmp_path / 'small', 'size=2m') as folder:
        (folder / 'filler').write_bytes(b'\0' * (850 * 1024))  # leaves ~1.1 MiB
        bag = folder / 'bag'
        result = resonant_ctrl('run', '--loops', 2, '--bag', bag, '--no-analysis',
                               check=False, timeout=180)  # about 2.8 MiB
        output = result.stdout + result.stderr
        assert result.returncode == 1, output
        assert '[run] warning: only ' in output and f' MiB free for the bag {bag}' in output
        assert f'[run] ERROR: the file system of the bag {bag} is full' in output
        assert f'FAILED: recording: the file system of {bag} is full' in output
        reader = BagReader(bag)
        assert reader.truncated and reader.topics['/joint_states'].count > 1000
        assert f'the bag {bag} was not closed cleanly' in output


def test_a_full_disk_at_an_idle_flush_is_reported_as_a_failed_recording(tmp_path):
    # The disk fills up on whichever write closes the chunk that does not fit. Here a burst of
    # messages ends well before a chunk closes by size or by log time (flush_interval 3 s),
    # so the recorder's idle flush (wall time) writes it, and must report it as the supervisor
    # recognises a failed recording; so must the close that follows.
    from resonant_ctrl.status import RECORDING_FAILED as _RECORDING_FAILED
    from support.peer import SCRIPT
    from support.ros import Process, processes, python, ros_domain
    with tmpfs(tmp_path / 'small', 'size=64k') as folder:
        bag = folder / 'bag'
        with ros_domain() as domain, processes() as procs:
            logger = Process(python('-m', 'resonant_ctrl.nodes.mcap_logger', '--ros-args',
                                    '-p', f'bag_path:={bag}', '-p', 'discovery_period:=0.1',
                                    '-p', 'compression:=none', '-p', 'flush_interval:=3.0',
                                    '-p', 'chunk_size:=100000000'),
                             domain, tmp_path, 'logger')
            procs.append(logger)
            publisher = Process(python(SCRIPT, 'publish',
                                       '--count', '2000', '--rate', '100000'),
                                domain, tmp_path, 'publisher')
            procs.append(publisher)
            assert publisher.wait(60) == 0, publisher.output() + logger.output()
            assert logger.wait_for('recording failed: cannot write', 60), logger.output()
            code = logger.stop(signal.SIGINT)
        output = logger.output()
    assert code == 1, output
    failures = [_RECORDING_FAILED.search(line).group(1) for line in output.splitlines()
                if _RECORDING_FAILED.search(line)]
    assert len(failures) == 2, output
    assert failures[0].startswith(f'cannot write {bag}/bag_0.mcap: No space left on device')
    assert failures[1].startswith(f'cannot close {bag}: bag {bag} is incomplete: cannot write')
    assert 'flush failed' not in output


def test_bag_writer_reports_an_unwritable_path():
    from resonant_ctrl.bag.writer import BagWriteError, BagWriter
    with pytest.raises(BagWriteError, match='cannot create bag directory /proc/x/bag'):
        BagWriter('/proc/x/bag')


def test_bag_writer_stops_at_a_full_disk_and_keeps_what_it_wrote(tmp_path):
    from rclpy.serialization import serialize_message
    from resonant_ctrl.bag.writer import BagWriteError, BagWriter
    messages = [serialize_message(joint_state(k * 1_000_000, [k + i for i in range(120)]))
                for k in range(1000)]  # about 1 KiB each: 1 MiB against 256 KiB
    with tmpfs(tmp_path / 'tiny', 'size=256k') as folder:
        bag = folder / 'bag'
        writer = BagWriter(bag, compression='none', chunk_size=16 * 1024)
        compressed = []
        compress = writer._compress
        writer._compress = lambda raw: compressed.append(len(raw)) or compress(raw)
        writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
        errors = []
        for k, data in enumerate(messages):
            try:
                writer.write('/joint_states', data, k * 1_000_000)
            except BagWriteError as error:
                errors.append((k, error, len(compressed)))
        assert len(errors) == 1, 'the error is raised once, when the write fails'
        failed_at, error, compressions = errors[0]
        assert f'cannot write {bag}/bag_0.mcap: No space left on device' in str(error)
        assert 100 < failed_at < 900
        assert len(compressed) == compressions, 'the failed chunk is not compressed again'
        kept = writer.flushed_count
        assert kept > 100 and kept + writer.refused_count == len(messages)
        assert writer.counts == {'/joint_states': kept}
        writer.flush()  # nothing left to write: quiet
        with pytest.raises(BagWriteError) as closing:
            writer.close()
        assert str(closing.value) == (
            f'bag {bag} is incomplete: cannot write {bag}/bag_0.mcap: No space left on device; '
            f'{kept} messages were written before it (readable up to the last complete chunk), '
            f'{len(messages) - kept} refused after it')
        writer.close()  # idempotent
        assert not (bag / 'metadata.yaml').exists()
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            reader = BagReader(bag)
            assert reader.truncated and reader.topics['/joint_states'].count == kept
            read = [bytes(m.data) for m in reader.messages(['/joint_states'])]
        assert read == messages[:kept], 'every message before the failed chunk reads back'


@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGKILL], ids=['SIGTERM', 'SIGKILL'])
def test_killing_run_stops_every_node_and_closes_the_bag(sig, tmp_path):
    domain = domain_id()
    bag = tmp_path / 'terminated'
    run = start_run('--loops', 0, '--bag', bag, domain=domain)
    nodes = {}
    try:
        wait_for_line(run, 'graph ready', timeout=60)
        nodes = children_of(run.pid)
        assert len(nodes) == 5, nodes
        code = stop(run, sig, timeout=60)
        output = run.stdout.read()
        end = time.monotonic() + 60
        while any(running(pid) for pid in nodes.values()) and time.monotonic() < end:
            time.sleep(0.1)
    finally:
        kill_all(run, timeout=60)
        left = reap(nodes.values())
    assert not left, f'node processes left running: {left}'
    if sig == signal.SIGTERM:  # handled like Ctrl-C: the graph stopped in order
        assert code == 130, output
        assert '[run] interrupted: stopping the graph' in output
        assert 'mcap_logger: closed' in output
    else:  # no chance to stop anything: each node got SIGTERM from the kernel (pdeathsig)
        assert code == -signal.SIGKILL
    assert not BagReader(bag).truncated


def test_launch_file_composes_the_graph_as_run_does():
    # launch_ros is not installed here: the source runs the plan's composed process as the
    # container with its nodes as arguments, which keep their own names.
    launch = (ROOT / 'launch' / 'tracking.launch.py').read_text()
    assert "DeclareLaunchArgument('compose', default_value='false'" in launch
    assert "compose=_flag(LaunchConfiguration('compose').perform(context))" in launch
    assert "executable='container' if launch.members else launch.name" in launch
    assert 'arguments=list(launch.members)' in launch
    assert "**({} if launch.members else {'name': launch.name})" in launch
