"""
The trajectory node's run-time path switch, in-process (its callbacks called directly).

``path.kind`` and the other path and speed parameters set at run time: validated (a refused
change names the parameter and what is allowed, and the old path stays), and when accepted
the references follow the new path and the new ω0 is on the latched ``/trajectory/omega0``.
"""

import math

import pytest
from resonant_ctrl.config.run import load_run_config
from support import ROOT
from support.ros import ros_domain

CONFIG = ROOT / 'config' / 'tracking.yaml'


@pytest.fixture
def node():
    """Yield a lockstep trajectory node of the shipped config, with a latched ω0 listener."""
    import rclpy
    from resonant_ctrl.nodes.common import LATCHED_QOS
    from resonant_ctrl.nodes.trajectory import TrajectoryNode
    from rclpy.lifecycle import TransitionCallbackReturn
    SUCCESS = TransitionCallbackReturn.SUCCESS
    from std_msgs.msg import Float64
    with ros_domain() as domain:
        rclpy.init(args=['--ros-args', '--params-file', str(CONFIG)], domain_id=domain)
        trajectory = listener = None
        try:
            trajectory = TrajectoryNode()
            # Active (lockstep: no loop thread); the tests call its callbacks.
            assert trajectory.trigger_configure() == trajectory.trigger_activate() == SUCCESS
            listener = rclpy.create_node('omega0_listener')
            received: list[float] = []
            listener.create_subscription(Float64, 'trajectory/omega0',
                                         lambda msg: received.append(msg.data), LATCHED_QOS)
            trajectory.omega0_received = received
            trajectory.listener = listener
            yield trajectory
        finally:
            for each in (listener, trajectory):
                if each is not None:
                    each.destroy_node()
            rclpy.try_shutdown()


def latest_omega0(node, expected):
    """Spin the listener until the latched topic holds ``expected`` (at most 20 s)."""
    import rclpy
    for _ in range(400):
        rclpy.spin_once(node.listener, timeout_sec=0.05)
        if node.omega0_received and node.omega0_received[-1] == expected:
            return node.omega0_received[-1]
    return node.omega0_received[-1] if node.omega0_received else None


def set_values(node, **values):
    """Set parameters atomically (dots as __); return (successful, reason)."""
    from rclpy.parameter import Parameter
    result = node.set_parameters_atomically(
        [Parameter(name.replace('__', '.'), value=value) for name, value in values.items()])
    return result.successful, result.reason


def test_a_path_switch_changes_the_references_and_republishes_omega0(node):
    default = load_run_config(CONFIG)
    assert node.scheduler.trajectory == default.trajectory
    assert latest_omega0(node, default.trajectory.omega0) == default.trajectory.omega0
    ok, reason = set_values(node, path__kind='lemniscate', speed__law='cosine')
    assert ok, reason
    expected = load_run_config(CONFIG, {'/**': {'path.kind': 'lemniscate',
                                                'speed.law': 'cosine'}}).trajectory
    assert node.scheduler.trajectory == expected
    assert node.scheduler.switches == 1
    assert latest_omega0(node, expected.omega0) == expected.omega0
    assert not math.isclose(expected.omega0, default.trajectory.omega0, rel_tol=1e-3)
    first = node.scheduler.on_clock(1_000_000).references[0]  # the next reference: on the new path
    assert first[1].position == expected.state(1e-3).position
    # Setting the same path again is no switch.
    ok, _ = set_values(node, path__kind='lemniscate')
    assert ok and node.scheduler.switches == 1


@pytest.mark.parametrize('values, named, allowed', [
    ({'path__kind': 'square'}, 'path.kind', 'one of ellipse, plane_ellipse, circle'),
    ({'speed__amplitude': 1.5}, 'speed.amplitude', 'Max: 0.99'),  # rclpy's range check
    ({'path__kind': 'rounded_rectangle', 'path__rounded_rectangle__corner_radius': 0.15},
     'path.rounded_rectangle.corner_radius', 'must be <= min(length, width) / 2'),
    ({'path__kind': 'lissajous', 'path__lissajous__phase': math.pi / 2},
     'path.lissajous.phase', '|cos phase| >= 0.05'),
    ({'path__kind': 'circle', 'path__circle__radius': 0.7}, 'path.kind circle',
     'not reachable by the arm'),
    ({'path__kind': 'plane_ellipse', 'path__normal': [0.0, 0.0, 0.0]}, 'path.normal',
     'non-zero'),
])
def test_a_refused_change_names_the_parameter_and_keeps_the_old_path(
        node, values, named, allowed):
    before = node.scheduler.trajectory
    ok, reason = set_values(node, **values)
    assert not ok
    assert named in reason and allowed in reason, reason
    assert node.scheduler.trajectory is before and node.scheduler.switches == 0
    # rclpy's own range check (of the descriptor) comes before the node's guard.
    assert node.guard.rejected == (0 if allowed.startswith('Max') else 1)
    assert node.get_parameter('path.kind').value == 'ellipse'


def test_a_switch_after_the_start_blends_into_the_new_path_without_a_jump(node):
    import numpy as np
    from resonant_ctrl.trajectory import SwitchedTrajectory
    from rosgraph_msgs.msg import Clock
    references = []
    node.publisher.publish = lambda msg: references.append(
        (msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec,
         (msg.point.x, msg.point.y, msg.point.z)))

    def tick(t_ns):
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(t_ns, 10**9)
        node._on_clock(clock)

    step = node.scheduler.step_ns
    for k in range(200):
        tick(k * step)
    at_ns = node.scheduler.next_ns  # the first reference not yet out
    ok, reason = set_values(node, path__kind='circle')
    assert ok, reason
    new = load_run_config(CONFIG, {'/**': {'path.kind': 'circle'}}).trajectory
    switched = node.scheduler.trajectory
    assert isinstance(switched, SwitchedTrajectory) and switched.new == new
    assert switched.switch_time == pytest.approx(at_ns * 1e-9, abs=1e-12)
    assert latest_omega0(node, new.omega0) == new.omega0
    end_ns = int((switched.blend_end + 0.5) * 1e9)
    for t_ns in range(200 * step, end_ns, step):
        tick(t_ns)
    stamps = np.array([s for s, _ in references])
    points = np.array([p for _, p in references])
    assert np.all(np.diff(stamps) == step)  # one reference per step, none twice
    # No jump at the switch nor at the blend's end: each step moves the tip at most what the
    # paths' speed (with the blend's margin) covers in one step.
    speed = load_run_config(CONFIG).values('trajectory')['path.speed']
    moves = np.linalg.norm(np.diff(points, axis=0), axis=1)
    assert moves.max() <= 1.5 * speed * step * 1e-9, moves.max()
    # After the blend the reference is the new path (entered at the blend's phase).
    late = stamps * 1e-9 > switched.blend_end
    expected = np.array([switched.settled.state(t).position for t in stamps[late] * 1e-9])
    assert np.max(np.abs(points[late] - expected)) < 1e-12
    assert np.max(np.abs(points[late] - [new.state(t).position for t in stamps[late] * 1e-9])
                  ) > 1e-3  # not the new path on the old time base
