"""
The controller against a robot: config/real_arm.yaml, docs/ros2.md's stand-alone example.

A real controller process, and a peer with the upstream message types and default QoS in the
roles of a ros2_control robot: a joint_state_broadcaster (``sensor_msgs/JointState`` at
depth 10, reliable and volatile, the robot's names in its own order, one joint more than the
arm's), a forward_command_controller (``std_msgs/Float64MultiArray`` on
``/forward_voltage_controller/commands``, depth 10) and a JointState listener. The setpoints come
from the same peer, where ik would publish them. The voltages are the library's
(``ControllerBank``) for the states and setpoints sent, in the order of ``command_joints``.
"""

import json
import subprocess
import sys
import textwrap

import pytest
from resonant_ctrl.config.run import load_run_config
from resonant_ctrl.controller.bank import ControllerBank
from support import ROOT
from support.peer import OMEGA0
from support.ros import domain_id, PDEATHSIG, ros_env, stop

pytestmark = pytest.mark.graph

REAL_ARM = ROOT / 'config' / 'real_arm.yaml'
#: The robot's names of joints 1..3, and the order of its forward_command_controller.
ROBOT_JOINTS = ['shoulder', 'elbow', 'wrist']
COMMAND_JOINTS = ['wrist', 'shoulder', 'elbow']
#: What the peer's broadcaster publishes: the robot's joints in its own order, and a gripper.
BROADCAST_NAMES = ['gripper', 'wrist', 'elbow', 'shoulder']
CYCLES = 12

ROBOT = textwrap.dedent("""
    import json, sys, time
    import rclpy
    from sensor_msgs.msg import JointState
    from geometry_msgs.msg import PointStamped
    from rclpy.qos import qos_profile_sensor_data
    from std_msgs.msg import Float64MultiArray
    cycles, names = int(sys.argv[1]), json.loads(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node('robot')
    # Default QoS everywhere (depth 10: reliable, volatile), as the upstream nodes.
    states = node.create_publisher(JointState, '/my_arm/joint_states', 10)
    setpoints = node.create_publisher(JointState, '/joint_setpoints', 10)
    arrays, commands, tips = [], [], []
    node.create_subscription(PointStamped, '/tip/actual', lambda m: tips.append(
        {'stamp': m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
         'point': [m.point.x, m.point.y, m.point.z]}), qos_profile_sensor_data)
    node.create_subscription(Float64MultiArray, '/forward_voltage_controller/commands',
                             lambda m: arrays.append(list(m.data)), 10)
    node.create_subscription(JointState, '/motor_commands', lambda m: commands.append(
        {'stamp': m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
         'name': list(m.name), 'effort': list(m.effort)}), 10)

    def spin_until(done, timeout):
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        return done()

    # The controller is there when it subscribes to both and publishes both outputs; ik when
    # it reads the states too (2 readers) and publishes /tip/actual.
    assert spin_until(lambda: states.get_subscription_count() >= 2
                      and node.count_publishers('/tip/actual') > 0
                      and setpoints.get_subscription_count() > 0
                      and node.count_publishers('/forward_voltage_controller/commands') > 0
                      and node.count_publishers('/motor_commands') > 0, 60.0), 'no loop'
    t0 = time.time_ns() // 10**6 * 10**6

    def setpoint(k):
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t0 + k * 10**6, 10**9)
        msg.name = ['joint1', 'joint2', 'joint3']
        msg.position = [0.1 + 1e-3 * k, 0.2 - 1e-3 * k, 0.3 + 2e-3 * k]
        msg.velocity = [1.0, -1.0, 2.0]
        return msg

    ahead = 5
    for k in range(ahead):
        setpoints.publish(setpoint(k))
    sent = []
    # Until ik's /tip/actual has reached us too: its writer may match this reader after the
    # first states (discovery is not symmetric), and it samples the states at 100 Hz.
    deadline = time.monotonic() + 60.0
    k = -1
    while time.monotonic() < deadline:
        k += 1
        if len(commands) >= cycles and tips:
            break
        setpoints.publish(setpoint(k + ahead))
        state = JointState()
        state.header.stamp = setpoint(k).header.stamp
        by_name = {'shoulder': 0.1 + 1.5e-3 * k, 'elbow': 0.2 - 0.5e-3 * k,
                   'wrist': 0.3 + 1e-3 * k, 'gripper': 0.05}
        state.name = names
        state.position = [by_name[n] for n in names]
        states.publish(state)
        sent.append({'stamp': t0 + k * 10**6, 'positions': by_name,
                     'setpoint': list(setpoint(k).position)})
        # The first states may find no setpoint yet (discovery): the next one is sent then.
        before = len(commands)
        spin_until(lambda: len(commands) > before and len(arrays) >= len(commands), 0.5)
    spin_until(lambda: len(arrays) >= len(commands) and tips, 10.0)
    print(json.dumps({'sent': sent, 'arrays': arrays, 'commands': commands, 'tips': tips}))
    rclpy.shutdown()
""")


def test_the_controller_drives_a_ros2_control_robot_with_default_qos():
    domain = domain_id()
    controller = subprocess.Popen(
        PDEATHSIG + [sys.executable, '-m', 'resonant_ctrl.nodes.controller', '--ros-args',
                     '--params-file', str(REAL_ARM),
                     '-p', f'controller:omega0:={OMEGA0!r}',
                     '-p', 'controller:rt_priority:=0',
                     # The peer waits up to 0.5 s for an answer on a loaded machine: no
                     # stale-input safe output in between: test/graph/test_reliability.py.
                     '-p', 'controller:stale_timeout:=30.0',
                     '-p', f'controller:joint_names:=[{",".join(ROBOT_JOINTS)}]',
                     '-p', 'controller:command_output:=both',
                     '-p', f'controller:command_joints:=[{",".join(COMMAND_JOINTS)}]',
                     '-r', 'joint_states:=/my_arm/joint_states'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        env=ros_env(domain), start_new_session=True)
    ik = subprocess.Popen(
        PDEATHSIG + [sys.executable, '-m', 'resonant_ctrl.nodes.ik', '--ros-args',
                     '--params-file', str(REAL_ARM), '-p', 'ik:rt_priority:=0',
                     '-p', f'ik:joint_names:=[{",".join(ROBOT_JOINTS)}]',
                     '-r', 'joint_states:=/my_arm/joint_states',
                     '-r', 'joint_setpoints:=/unused_setpoints'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        env=ros_env(domain), start_new_session=True)
    try:
        robot = subprocess.run([sys.executable, '-c', ROBOT, str(CYCLES),
                                json.dumps(BROADCAST_NAMES)],
                               capture_output=True, text=True, env=ros_env(domain), timeout=120)
    finally:
        code = stop(controller)
        stop(ik)
    log = controller.stdout.read() if controller.stdout else ''
    ik_log = ik.stdout.read() if ik.stdout else ''
    assert robot.returncode == 0, robot.stderr + log
    assert code in (0, 130), log
    assert 'incompatible QoS' not in log and 'dropped' not in log, log
    result = json.loads(robot.stdout.strip().splitlines()[-1])
    commands, arrays = result['commands'], result['arrays']
    assert len(commands) >= CYCLES and len(arrays) == len(commands), result
    # The voltages are the library's for what was sent: the states read by the robot's names
    # (the gripper ignored), each answered with the setpoint of its instant.
    run = load_run_config(REAL_ARM, {'controller': {'omega0': OMEGA0}})
    bank = ControllerBank(run.bank_settings())
    sent = {cycle['stamp']: cycle for cycle in result['sent']}
    for command, array in zip(commands, arrays):
        cycle = sent[command['stamp']]
        state = [cycle['positions'][name] for name in ROBOT_JOINTS]
        expected = bank.update(cycle['setpoint'], state)
        assert command['name'] == ROBOT_JOINTS
        assert command['effort'] == pytest.approx(expected, rel=1e-12, abs=1e-12)
        # forward_command_controller's order: wrist, shoulder, elbow.
        assert array == pytest.approx([expected[2], expected[0], expected[1]], rel=1e-12,
                                      abs=1e-12)
    assert any(abs(v) > 1e-3 for command in commands for v in command['effort'])
    # ik reads the same states by the robot's names: /tip/actual is the arm's tip for them.
    assert result['tips'], ik_log
    assert 'dropped' not in ik_log, ik_log
    for tip in result['tips']:
        cycle = sent[tip['stamp']]
        state = [cycle['positions'][name] for name in ROBOT_JOINTS]
        assert tip['point'] == pytest.approx(list(run.arm.forward(state)), abs=1e-12)


TOPIC_PUB = textwrap.dedent("""
    import json, math, sys, time
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from geometry_msgs.msg import PointStamped
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    wanted = int(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('topic_pub')
    # As `ros2 topic pub -r 10 /my_arm/joint_states sensor_msgs/msg/JointState
    # "{header: auto, name: [...], position: [...]}"`: default QoS, stamped now, 10 Hz.
    states = node.create_publisher(JointState, '/my_arm/joint_states', 10)
    arrays, tips = [], []
    node.create_subscription(Float64MultiArray, '/forward_voltage_controller/commands',
                             lambda m: arrays.append(list(m.data)), 10)
    # /tip/actual is a realtime stream (best effort): subscribed as `ros2 topic echo` would.
    node.create_subscription(PointStamped, '/tip/actual', lambda m: tips.append(
        [m.point.x, m.point.y, m.point.z]), qos_profile_sensor_data)

    def publish():
        msg = JointState()
        msg.header.stamp = node.get_clock().now().to_msg()
        msg.name = ['joint1', 'joint2', 'joint3']
        msg.position = [0.0, 0.3, 0.5]
        states.publish(msg)
    node.create_timer(0.1, publish)
    deadline = time.monotonic() + 60.0
    while (len(arrays) < wanted or not tips) and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(json.dumps({'arrays': arrays, 'tips': tips[:1]}))
    rclpy.shutdown()
""")


def test_the_readmes_stand_alone_example_answers_ros2_topic_pub():
    domain = domain_id()
    remap = ['-r', 'joint_states:=/my_arm/joint_states']
    nodes = [subprocess.Popen(
        PDEATHSIG + [sys.executable, '-m', f'resonant_ctrl.nodes.{name}', '--ros-args',
                     '--params-file', str(REAL_ARM), '-p', f'{name}:rt_priority:=0', *extra],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        env=ros_env(domain), start_new_session=True)
        for name, extra in [('trajectory', []), ('ik', remap), ('controller', remap)]]
    try:
        peer = subprocess.run([sys.executable, '-c', TOPIC_PUB, '5'], capture_output=True,
                              text=True, env=ros_env(domain), timeout=120)
    finally:
        codes = [stop(node) for node in nodes]
    logs = [node.stdout.read() if node.stdout else '' for node in nodes]
    assert peer.returncode == 0, peer.stderr + ''.join(logs)
    assert all(code in (0, 130) for code in codes), (codes, logs)
    assert not any('incompatible QoS' in log for log in logs), logs
    result = json.loads(peer.stdout.strip().splitlines()[-1])
    # The controller answers the states of an ordinary publisher (and ik reads them too).
    assert len(result['arrays']) >= 5, (result, logs)
    assert all(len(a) == 3 and all(abs(v) <= 24.0 for v in a) for a in result['arrays'])
    assert any(abs(v) > 0.0 for a in result['arrays'] for v in a)
    assert result['tips'], logs
