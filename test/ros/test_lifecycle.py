"""
The loop nodes are managed (lifecycle) nodes: what ``ros2 lifecycle get/set`` does to them.

A controller process started with ``autostart:=false`` is driven by a client in another
process, through the services and the transition events that ``ros2 lifecycle`` uses: it is
unconfigured (no ``/motor_commands`` publisher), configure designs, an inactive controller
answers nothing (lockstep: it holds the pair, answered at activation), an active one answers
each lockstep pair, deactivate publishes zero volts once,
cleanup removes its publishers, shutdown finalizes it; a standalone node (``autostart`` by
default) comes up active, and a configuration it cannot run with fails the start-up (exit 2,
naming the parameter).
"""

import json
import signal
import subprocess
import sys
import textwrap

import pytest
from support import ROOT
from support.ros import domain_id, ros_env, start_node, stop, wait_for_line

pytestmark = pytest.mark.graph

#: What ``ros2 lifecycle get`` and ``set`` send, for the client scripts below (their ``node``).
LIFECYCLE_CALLS = textwrap.dedent("""
    from lifecycle_msgs.srv import ChangeState, GetState

    def call(service_type, name, request):
        client = node.create_client(service_type, name)
        assert client.wait_for_service(timeout_sec=60.0), name
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=120.0)
        assert future.done(), f'{name}: no answer'
        return future.result()

    def state(name='controller'):
        return call(GetState, f'/{name}/get_state', GetState.Request()).current_state.label

    def change(label):
        request = ChangeState.Request()
        request.transition.label = label
        return call(ChangeState, '/controller/change_state', request).success
""")


def with_calls(script):
    """Return a client script with :data:`LIFECYCLE_CALLS` where it says ``# LIFECYCLE_CALLS``."""
    return script.replace('# LIFECYCLE_CALLS\n', LIFECYCLE_CALLS)


#: A ``ros2 lifecycle`` client and a lockstep peer of the controller, in one process.
DRIVE = textwrap.dedent("""
    import json, sys, time
    import rclpy
    from lifecycle_msgs.msg import TransitionEvent
    from lifecycle_msgs.srv import GetAvailableTransitions
    from rclpy.duration import Duration
    from resonant_ctrl.nodes.common import LATCHED_QOS, STREAM_QOS, DESIGNS_QOS
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, String

    rclpy.init()
    node = rclpy.create_node('lifecycle_client')
    events, commands, designs = [], [], []
    node.create_subscription(TransitionEvent, '/controller/transition_event',
                             lambda m: events.append(m.goal_state.label), 10)
    node.create_subscription(JointState, '/motor_commands', lambda m: commands.append(
        (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, list(m.effort))), STREAM_QOS)
    node.create_subscription(String, '/controller/design',
                             lambda m: designs.append(json.loads(m.data)), DESIGNS_QOS)
    omega0 = node.create_publisher(Float64, '/trajectory/omega0', LATCHED_QOS)
    omega0.publish(Float64(data=1.2970469))
    setpoints = node.create_publisher(JointState, '/joint_setpoints', STREAM_QOS)
    states = node.create_publisher(JointState, '/joint_states', STREAM_QOS)
    # LIFECYCLE_CALLS

    def spin_until(condition, what, timeout=60.0):
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, f'timed out waiting for {what}'
            rclpy.spin_once(node, timeout_sec=0.05)

    def pair(stamp_ns):
        for publisher, q in ((setpoints, 0.01), (states, 0.0)):
            msg = JointState(name=['joint1', 'joint2', 'joint3'], position=[q, q, q],
                             velocity=[0.0, 0.0, 0.0])
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10**9)
            publisher.publish(msg)
        for publisher in (setpoints, states):  # in the controller's queue before what follows
            assert publisher.wait_for_all_acked(Duration(seconds=60))

    out = {'initial': state()}
    out['transitions'] = [t.transition.label for t in call(
        GetAvailableTransitions, '/controller/get_available_transitions',
        GetAvailableTransitions.Request()).available_transitions]
    out['publishers_unconfigured'] = node.count_publishers('/motor_commands')
    out['configure'] = change('configure')
    out['after_configure'] = state()
    spin_until(lambda: designs, 'the design')
    spin_until(lambda: setpoints.get_subscription_count() and states.get_subscription_count(),
               'the controller subscribing')
    pair(1_000_000)  # inactive: held, not answered
    rclpy.spin_once(node, timeout_sec=0.1)
    out['commands_inactive'] = len(commands)
    out['activate'] = change('activate')
    out['after_activate'] = state()
    pair(2_000_000)
    spin_until(lambda: len(commands) >= 2, 'the answers')
    out['commands_active'] = list(commands)
    out['deactivate'] = change('deactivate')
    out['after_deactivate'] = state()
    spin_until(lambda: len(commands) > 2, 'the zero-volt command')
    out['command_deactivated'] = commands[2]
    out['cleanup'] = change('cleanup')
    out['after_cleanup'] = state()
    spin_until(lambda: not node.count_publishers('/motor_commands'), 'the publisher leaving')
    out['shutdown'] = change('shutdown')
    out['after_shutdown'] = state()
    spin_until(lambda: events and events[-1] == 'finalized', 'the finalized event')
    out['events'] = [e for e in events if e in ('unconfigured', 'inactive', 'active',
                                                'finalized')]
    out['designs'] = [d['what'] for d in designs]
    print(json.dumps(out))
    rclpy.shutdown()
""")


def test_a_controller_is_driven_through_its_lifecycle_as_ros2_lifecycle_does():
    domain = domain_id()
    controller = start_node('controller', '-p', 'autostart:=false', domain=domain)
    try:
        wait_for_line(controller, 'autostart is false', timeout=60)
        client = subprocess.run([sys.executable, '-c', with_calls(DRIVE)], capture_output=True,
                                text=True, cwd=ROOT, env=ros_env(domain, tool=True), timeout=600)
        assert client.returncode == 0, client.stderr[-3000:]
        out = json.loads(client.stdout.strip().splitlines()[-1])
        assert controller.poll() is None
    finally:
        code = stop(controller, signal.SIGINT, timeout=60)
    assert code == 0
    assert out['initial'] == 'unconfigured' and out['publishers_unconfigured'] == 0
    assert 'configure' in out['transitions'] and 'activate' not in out['transitions']
    assert out['configure'] and out['after_configure'] == 'inactive'
    assert out['activate'] and out['after_activate'] == 'active'
    # The lockstep pair sent while inactive was held, and answered at the activation, before
    # the pair sent while active: the loop resumes where it stopped.
    assert out['commands_inactive'] == 0
    assert [stamp for stamp, _ in out['commands_active']] == [1_000_000, 2_000_000]
    assert all(any(abs(v) > 0 for v in voltages) for _, voltages in out['commands_active'])
    assert out['deactivate'] and out['after_deactivate'] == 'inactive'
    assert out['command_deactivated'] == [2_000_000, [0.0, 0.0, 0.0]]
    assert out['cleanup'] and out['after_cleanup'] == 'unconfigured'
    assert out['shutdown'] and out['after_shutdown'] == 'finalized'
    assert out['events'] == ['inactive', 'active', 'inactive', 'unconfigured', 'finalized']
    # Deactivation resets the controller states: the reset is on ~/design for the analysis.
    assert out['designs'] == ['initial design', 'reset after the cycle stamped 2000000 ns']


def test_a_standalone_node_comes_up_active_and_a_bad_configuration_fails_its_start():
    domain = domain_id()
    trajectory = start_node('trajectory', domain=domain)
    try:
        lines = wait_for_line(trajectory, 'period 4.844224 s', timeout=60)
        assert not any('autostart is false' in line for line in lines)
    finally:
        assert stop(trajectory, signal.SIGINT, timeout=60) == 0
    # Valid values one by one, but no loop with them: configure refuses, the process exits 2.
    bad = start_node('trajectory', '-p', 'mode:=realtime', '-p', 'publish_period:=0.2',
                     domain=domain)
    output, _ = bad.communicate(timeout=120)
    assert bad.returncode == 2, output
    assert 'configure failed: publish_period = 0.2 s must be shorter than the lookahead' in output


#: What ``ros2 lifecycle get`` and ``set`` do beside a run: every node's state, then the
#: controller deactivated and activated again.
BESIDE_A_RUN = textwrap.dedent("""
    import json
    import rclpy

    rclpy.init()
    node = rclpy.create_node('lifecycle_tool')
    # LIFECYCLE_CALLS
    out = {name: state(name) for name in ('trajectory', 'ik', 'controller', 'motor_sim')}
    out['deactivate'] = change('deactivate')
    out['activate'] = change('activate')
    print(json.dumps(out))
    rclpy.shutdown()
""")


def progress(line):
    """Return the sim time of a ``[run] loop ...`` progress line, or None."""
    if '[run] loop' not in line or 'sim time' not in line:
        return None
    return float(line.split('sim time ')[1].split(' s')[0])


def test_the_run_brings_the_graph_up_and_sees_a_transition_made_beside_it():
    from support.ros import start_run
    domain = domain_id()
    run = start_run('--loops', '0', domain=domain)
    try:
        lines = wait_for_line(run, '[run] lifecycle: controller, ik, trajectory, motor_sim '
                              'active', timeout=120)
        # Configured and activated before the simulator published its first step: the run
        # says so as soon as the last activation (the simulator's) returned, before the lines
        # that came meanwhile; a simulator that stepped earlier would have said so before it.
        assert not any('graph ready' in line for line in lines)
        lines += wait_for_line(run, 'real-time factor', timeout=60)
        tool = subprocess.run([sys.executable, '-c', with_calls(BESIDE_A_RUN)],
                              capture_output=True, text=True, cwd=ROOT,
                              env=ros_env(domain, tool=True), timeout=600)
        assert tool.returncode == 0, tool.stderr[-3000:]
        out = json.loads(tool.stdout.strip().splitlines()[-1])
        after = wait_for_line(run, '[run] controller is active (a lifecycle transition from '
                              'outside the run)', timeout=60)
        assert any('[run] controller is inactive (a lifecycle transition from outside the '
                   'run)' in line for line in after)
        # Lockstep resumes where it stopped: the simulated time goes on.
        before = max(t for t in map(progress, lines + after) if t is not None)
        later = []
        while not any((progress(line) or 0.0) > before for line in later):
            later += wait_for_line(run, 'real-time factor', timeout=60)
        assert run.poll() is None
    finally:
        code = stop(run, signal.SIGINT, timeout=90)
    assert code == 130
    assert out == {'trajectory': 'active', 'ik': 'active', 'controller': 'active',
                   'motor_sim': 'active', 'deactivate': True, 'activate': True}
