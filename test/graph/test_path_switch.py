"""
A path switch at run time, end to end: the graph, a parameter service call, the bag, Table 1.

A lockstep run on the paper's ellipse; once it is in its second loop a client sets
``path.kind circle`` on /trajectory through its ``set_parameters`` service (what ``ros2 param
set /trajectory path.kind circle`` does). The references blend into the circle, the
controller re-designs for the new ω0, and the analysis cuts Table 1 into two segments at the
switch. Judged by the issue's targets: no jump of the reference, a voltage step at the switch
≤ 0.1 V, and the circle's own steady error within two of its periods.
"""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from resonant_ctrl.analysis.report import analyze
from resonant_ctrl.bag.reader import BagReader
from resonant_ctrl.config.run import load_run_config
from resonant_ctrl.study import simulate_run
from support.ros import CONFIG, domain_id, ros_env, start_run, wait_for_line

pytestmark = pytest.mark.graph

#: ``ros2 param set /trajectory NAME VALUE`` with rclpy alone (no ros2cli wheel here).
PARAM_SET = textwrap.dedent("""
    import json, sys
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    node_name, name, value = sys.argv[1], sys.argv[2], sys.argv[3]
    rclpy.init()
    node = rclpy.create_node('param_set')
    client = node.create_client(SetParameters, f'/{node_name}/set_parameters')
    assert client.wait_for_service(timeout_sec=60.0), 'no parameter service'
    future = client.call_async(SetParameters.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg()]))
    rclpy.spin_until_future_complete(node, future, timeout_sec=60.0)
    result = future.result().results[0]
    print(json.dumps({'successful': result.successful, 'reason': result.reason}))
    rclpy.shutdown()
""")


def test_a_run_time_switch_to_a_circle_is_smooth_and_reaches_the_circles_steady_error(tmp_path):
    domain = domain_id()
    bag = tmp_path / 'switch'
    run = start_run('--loops', 5, '--bag', bag, domain=domain)
    try:
        wait_for_line(run, 'loop 2 of 5', timeout=240)
        answer = subprocess.run([sys.executable, '-c', PARAM_SET, 'trajectory', 'path.kind',
                                 'circle'], capture_output=True, text=True,
                                env=ros_env(domain), timeout=120)
        assert answer.returncode == 0, answer.stderr
        assert json.loads(answer.stdout.strip().splitlines()[-1])['successful'], answer.stdout
        output, _ = run.communicate(timeout=420)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 0, output[-4000:]
    assert 'switched blending from stamp' in output
    assert 're-designed after the cycle stamped' in output

    circle = load_run_config(CONFIG, {'/**': {'path.kind': 'circle'}})
    table = analyze(bag).table
    assert len(table.segments) == 2, table.segments
    first, second = table.segments
    assert first.omega0_rad_s == pytest.approx(load_run_config(CONFIG).omega0, rel=1e-12)
    assert second.omega0_rad_s == pytest.approx(circle.omega0, rel=1e-12)

    series = BagReader(bag).series(['/tip/reference', '/motor_commands'])
    reference, commands = series['/tip/reference'], series['/motor_commands']
    # No jump: each 1 ms step of the reference moves it at most what the blend's speed covers.
    points = np.asarray(reference.values['point'])
    speed = circle.values('trajectory')['path.speed']
    assert np.max(np.linalg.norm(np.diff(points, axis=0), axis=1)) <= 1.5 * speed * circle.ts
    # The voltage step at the switch (over the blend) against the target of 0.1 V.
    volts = np.asarray(commands.values['effort'])
    t = (np.asarray(commands.stamp_ns) - second.start_ns) * 1e-9
    window = (t >= -0.2) & (t <= 0.5 * circle.period + 0.2)
    steps = np.abs(np.diff(volts, axis=0))[window[1:]]
    assert steps.max() <= 0.1, steps.max()
    # From the circle's second loop on (at most two of its periods after the switch) the
    # error is the circle's own steady error.
    steady = simulate_run(circle, 3).max_error_per_loop(circle.period)[1] * 1e3
    later = [loop.max_error_mm for loop in second.loops[1:] if loop.complete]
    assert later, second.loops
    assert max(later) <= 1.1 * steady, (later, steady)
    print(f'voltage step at the switch {steps.max():.4f} V; circle loops 2+ {later} mm '
          f'(steady {steady:.6g} mm)')
