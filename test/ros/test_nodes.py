"""
Each node on its own.

Clean exit on SIGINT and SIGTERM; run-time re-tuning of the controller; the parameter
descriptors a running node describes.
"""

import json
import math
import signal
import subprocess
import sys
import textwrap

import pytest
from resonant_ctrl.params import CONTROLLER
from support import ROOT
from support.ros import domain_id, ros_env, start_node, stop, wait_for_line

pytestmark = pytest.mark.graph

NODES = {
    'trajectory': 'period 4.844224 s',
    'ik': 'reach 0 to 0.8 m',
    'controller': None,
    'motor_sim': 'lockstep simulation',
}


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
@pytest.mark.parametrize('name', sorted(NODES))
def test_node_exits_cleanly_on_signal(name, sig):
    # A node-specific override: a plain -p loses against the node's section of the file.
    extra = ['-p', 'controller:omega0:=1.3'] if name == 'controller' else []
    process = start_node(name, *extra, domain=domain_id())
    if name == 'controller':
        wait_for_line(process, 'initial design')
    else:
        wait_for_line(process, NODES[name])
    assert process.poll() is None, process.stdout.read()
    code = stop(process, sig)
    assert code == 0, f'exit {code}; output after start-up:\n{process.stdout.read()}'


SET_PARAMETERS = textwrap.dedent("""
    import json, sys
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    rclpy.init()
    node = rclpy.create_node('retune_client')
    client = node.create_client(SetParameters, '/controller/set_parameters')
    assert client.wait_for_service(timeout_sec=20.0)
    results = []
    for value in json.loads(sys.argv[1]):
        request = SetParameters.Request()
        request.parameters = [Parameter('joint2.lambda', value=value).to_parameter_msg()]
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=20.0)
        result = future.result().results[0]
        results.append({'ok': result.successful, 'reason': result.reason})
    print(json.dumps(results))
    rclpy.shutdown()
""")


def test_lambda_retuned_at_run_time_and_invalid_values_rejected(tmp_path):
    domain = domain_id()
    run = subprocess.Popen(
        [sys.executable, '-m', 'resonant_ctrl.cli.main', 'run', '--loops', '0',
         '--domain-id', str(domain)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, cwd=ROOT, env=ros_env(domain), start_new_session=True)
    try:
        wait_for_line(run, 'graph ready', timeout=60)
        client = subprocess.run([sys.executable, '-c', SET_PARAMETERS,
                                 json.dumps([0.03, -1.0, 0.0, 0.056409])],
                                capture_output=True, text=True, env=ros_env(domain),
                                timeout=90)
        assert client.returncode == 0, client.stderr
        results = json.loads(client.stdout.strip().splitlines()[-1])
        assert [r['ok'] for r in results] == [True, False, False, True]
        # The descriptor's range rejects -1 and 0 (it starts just above 0: λ > 0).
        assert 'joint2.lambda' in results[1]['reason'] and '-1.0' in results[1]['reason']
        assert 'joint2.lambda' in results[2]['reason'] and '0.0' in results[2]['reason']
        lines = wait_for_line(run, 'real-time factor', timeout=30)
        # The run went on after the rejected values: the simulator keeps stepping.
        assert run.poll() is None, ''.join(lines)
    finally:
        code = stop(run, signal.SIGINT, timeout=60)
    output = run.stdout.read() if run.stdout else ''
    assert code == 130
    del output


DESCRIBE = textwrap.dedent("""
    import json, sys
    import rclpy
    from rcl_interfaces.srv import DescribeParameters, SetParameters
    from rclpy.parameter import Parameter
    rclpy.init()
    node = rclpy.create_node('describe_client')

    def call(service_type, name, request):
        client = node.create_client(service_type, name)
        assert client.wait_for_service(timeout_sec=20.0)
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=20.0)
        return future.result()
    names = json.loads(sys.argv[1])
    described = {}
    for d in call(DescribeParameters, '/controller/describe_parameters',
                  DescribeParameters.Request(names=names)).descriptors:
        ranges = list(d.floating_point_range) + list(d.integer_range)
        described[d.name] = {
            'constraints': d.additional_constraints,
            'range': [ranges[0].from_value, ranges[0].to_value] if ranges else None}
    request = SetParameters.Request(
        parameters=[Parameter('joint2.lambda', value=0.0).to_parameter_msg()])
    result = call(SetParameters, '/controller/set_parameters', request).results[0]
    print(json.dumps({'described': described,
                      'zero': {'ok': result.successful, 'reason': result.reason}}))
    rclpy.shutdown()
""")


def test_described_ranges_hold_only_accepted_values_and_exclude_an_exclusive_low():
    # What `ros2 param describe /controller NAME` prints comes from this service: its
    # "Min value" must be a value the node accepts (0 is refused for λ, so 0 is not the minimum).
    specs = {spec.name: spec for spec in CONTROLLER
             if spec.kind in (int, float) and spec.low is not None and spec.high is not None}
    domain = domain_id()
    process = start_node('controller', '-p', 'controller:omega0:=1.3', domain=domain)
    try:
        wait_for_line(process, 'initial design')
        client = subprocess.run([sys.executable, '-c', DESCRIBE, json.dumps(sorted(specs))],
                                capture_output=True, text=True, env=ros_env(domain), timeout=90)
        assert client.returncode == 0, client.stderr
        answer = json.loads(client.stdout.strip().splitlines()[-1])
    finally:
        assert stop(process) == 0
    described = answer['described']
    assert set(described) == set(specs)
    for name, spec in specs.items():
        low, high = described[name]['range']
        assert spec.validate(low) == low and spec.validate(high) == high, name
        if spec.exclusive_low:
            assert low > spec.low and described[name]['constraints'] == f'> {spec.low:g}', name
            with pytest.raises(ValueError):
                spec.validate(spec.low)
        else:
            assert low == spec.low and described[name]['constraints'] == '', name
    lam = described['joint2.lambda']
    assert lam['range'] == [math.nextafter(0.0, math.inf), 10.0]
    assert lam['constraints'] == '> 0'
    # The node's own range refuses 0, naming the parameter and the value.
    assert not answer['zero']['ok']
    assert 'joint2.lambda' in answer['zero']['reason'] and '0.0' in answer['zero']['reason']


def test_a_node_started_by_hand_takes_an_old_parameter_name_with_a_warning(tmp_path):
    # ellipse.speed is path.speed's old name (DEPRECATED_NAMES): the check of the command line
    # and the node both read it as path.speed.
    domain = domain_id()
    node = start_node('trajectory', '-p', 'ellipse.speed:=0.3', domain=domain)
    try:
        lines = wait_for_line(node, 'period ', timeout=60)
    finally:
        assert stop(node, signal.SIGINT, timeout=60) == 0
    text = ''.join(lines)
    assert 'deprecated parameter ellipse.speed: read as path.speed; rename it' in text
    assert 'v0 0.3 m/s: period 3.229483 s' in text
    # And in a params file after the shipped one (whose path.speed it overrides, as rcl orders
    # files): read from a renamed copy.
    old = tmp_path / 'old.yaml'
    old.write_text('/**:\n  ros__parameters:\n    ellipse: {speed: 0.4}\n')
    node = start_node('trajectory', '--params-file', str(old), domain=domain)
    try:
        lines = wait_for_line(node, 'period ', timeout=60)
    finally:
        assert stop(node, signal.SIGINT, timeout=60) == 0
    text = ''.join(lines)
    assert (f'params file {old}: /**: deprecated parameter ellipse.speed: read as '
            'path.speed') in text
    assert 'v0 0.4 m/s: period 2.422112 s' in text
