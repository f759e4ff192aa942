"""
The typed run configuration: read once, shared quantities declared once, one ω0, namespaces.

No ROS here: the configuration, the plan of a run (its params file and command lines) and the
closed-loop simulation that the graph tests compare against.
"""

import ast
from pathlib import Path

import pytest
from resonant_ctrl.config import ConfigError, load_params_file, load_run_config, RunConfig
from resonant_ctrl.config.files import node_parameters, section_applies
from resonant_ctrl.config.run import check_run, Layer
from resonant_ctrl.graph.plan import normalize_namespace, plan_graph
from resonant_ctrl.params import GRAPH_NODES, graph_topic, NODE_PARAMETERS, SHARED_PARAMETERS
from resonant_ctrl.study import simulate_config
from support import ROOT
import yaml

CONFIG = ROOT / 'config' / 'tracking.yaml'


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_the_default_configuration_is_typed_and_shared_values_agree():
    run = load_run_config(CONFIG)
    assert isinstance(run, RunConfig)
    assert run.mode == 'lockstep' and run.ts == 0.001 and run.elbow == 'up'
    assert run.ellipse.speed == 0.2 and run.arm.upper_arm == 0.4
    assert [p.gear_ratio for p in run.plants] == [185.0, 632.0, 140.0]
    assert run.controller.lambdas == (0.056409,) * 3
    for name in SHARED_PARAMETERS:
        values = {repr(run.parameters[node][name]) for node in GRAPH_NODES
                  if name in run.parameters[node]}
        assert len(values) == 1, name
    with pytest.raises(TypeError):
        run.parameters['controller']['ts'] = 0.002  # read-only


def test_a_shared_quantity_given_to_one_node_is_refused_naming_both_places(tmp_path):
    # The issue: -p trajectory:path.speed:=0.3 ran a 3.23 s trajectory against a 4.84 s
    # simulator.
    with pytest.raises(ConfigError) as error:
        load_run_config(CONFIG, {'trajectory': {'path.speed': 0.3}})
    message = str(error.value)
    # ik draws the reference ellipse (its markers), so it shares the ellipse too.
    assert 'path.speed is shared by trajectory, ik and motor_sim' in message
    assert 'trajectory gets 0.3 from -p, section trajectory' in message
    assert f'ik gets 0.2 from params file {CONFIG}, section /**' in message
    assert 'under /** (or -p path.speed:=VALUE)' in message
    # The same in a file: both sections are named.
    path = write(tmp_path / 'two.yaml', 'ik:\n  ros__parameters:\n    arm: {forearm: 0.5}\n'
                 'motor_sim:\n  ros__parameters:\n    arm: {forearm: 0.45}\n')
    # The trajectory checks a path switched at run time against the arm: it shares it too.
    with pytest.raises(ConfigError, match=r'arm.forearm is shared by trajectory, ik and '
                                          r'motor_sim .* trajectory gets 0.4 from the default, '
                                          r'ik gets 0.5 from params file .*two.yaml, section '
                                          r'ik'):
        load_run_config(path)
    # Set per node but alike is no disagreement.
    same = write(tmp_path / 'same.yaml', 'controller:\n  ros__parameters:\n    ts: 0.002\n'
                 'motor_sim:\n  ros__parameters:\n    ts: 0.002\n')
    assert load_run_config(same).ts == 0.002


def test_a_shared_quantity_set_once_reaches_every_node_and_the_simulation():
    run = load_run_config(CONFIG, {'/**': {'path.speed': 0.3}})
    assert run.parameters['trajectory']['path.speed'] == 0.3
    assert run.parameters['motor_sim']['path.speed'] == 0.3
    assert run.period == pytest.approx(3.2294827, abs=1e-6)
    # The closed-loop simulation (the graph's oracle) runs the same period.
    result, period = simulate_config(CONFIG, 1, overrides={'/**': {'path.speed': 0.3}})
    assert period == run.period and len(result.time) == run.steps(1)


def test_omega0_is_resolved_once():
    run = load_run_config(CONFIG)
    assert run.omega0 == run.ellipse.omega0 == pytest.approx(1.2970468, abs=1e-7)
    assert run.bank_settings().omega0 == run.omega0
    fixed = run.with_overrides({'controller': {'omega0': 1.677 ** 0.5}}, '-p')
    assert fixed.omega0 == 1.677 ** 0.5 and fixed.bank_settings().omega0 == fixed.omega0
    with pytest.raises(ConfigError, match=r'omega0 = 1001 is invalid: must be a finite number '
                                          r'>= 0 and <= 1000'):
        run.with_overrides({'controller': {'omega0': 1001}}, '-p')


def test_overrides_are_checked_once_and_layers_keep_their_order(tmp_path):
    with pytest.raises(ConfigError, match=r"-p: controller: unknown parameter 'lamda'"):
        load_run_config(CONFIG, {'controller': {'lamda': 0.03}})
    run = load_run_config(CONFIG, {'controller': {'joint1.lambda': 0.03}},
                          {'controller': {'joint1.lambda': 0.02}})
    assert run.controller.lambdas[0] == 0.03  # -p last
    assert [layer.source for layer in run.layers] == [f'params file {CONFIG}',
                                                      "the run's settings", '-p']
    assert run.source == f"params file {CONFIG} with the run's settings and -p"


def test_sections_apply_as_rcl_reads_them_and_relative_to_a_namespaced_graph():
    assert section_applies('/**', 'controller', '/arm1')
    assert section_applies('/**/controller', 'controller', '/arm1')
    assert section_applies('/arm1/controller', 'controller', '/arm1')
    assert not section_applies('/arm2/controller', 'controller', '/arm1')
    # rcl: a bare name is the root namespace's node; a user's file for a namespaced graph
    # (relative) means this graph's.
    assert not section_applies('controller', 'controller', '/arm1')
    assert section_applies('controller', 'controller', '/arm1', relative=True)
    assert not section_applies('ik', 'controller', '/')
    data = {'/**': {'ros__parameters': {'ts': 0.002}},
            '/**/controller': {'ros__parameters': {'ts': 0.003}}}
    assert node_parameters(data, 'controller') == {'ts': 0.003}
    assert node_parameters(data, 'motor_sim') == {'ts': 0.002}


def test_the_plan_writes_one_params_file_for_any_namespace(tmp_path):
    plan = plan_graph(CONFIG, tmp_path / 'work', 'lockstep', 1, tmp_path / 'bag',
                      namespace='arm1')
    data = yaml.safe_load(plan.params_file.read_text())
    assert list(data) == ['/**'] + [f'/**/{node}' for node in ('mcap_logger',) + GRAPH_NODES]
    shared = data['/**']['ros__parameters']
    assert shared['ts'] == 0.001 and shared['path']['speed'] == 0.2
    for node in GRAPH_NODES:  # each node section holds only its own quantities
        own = data[f'/**/{node}']['ros__parameters']
        assert 'ts' not in own and 'ellipse' not in own and 'arm' not in own
    assert data['/**/motor_sim']['ros__parameters']['duration'] == plan.duration == 4.844
    assert data['/**/controller']['ros__parameters']['use_sim_time'] is True
    assert plan.namespace == '/arm1'
    for node in plan.nodes:
        assert node.command[node.command.index('--ros-args') + 1:][:6] == [
            '-r', '__ns:=/arm1', '-r', '/clock:=/arm1/clock', '-r',
            '/diagnostics:=/arm1/diagnostics']
    # The file reads back as the same run.
    again = RunConfig.from_layers([Layer('the plan', load_params_file(plan.params_file))])
    assert again.parameters == plan.config.parameters
    root = plan_graph(CONFIG, tmp_path / 'root', 'lockstep', 1, None)
    assert '__ns:=/arm1' not in ' '.join(root.nodes[0].command)
    assert '/clock:=' not in ' '.join(root.nodes[0].command)


@pytest.mark.parametrize('namespace, expected', [('', '/'), ('/', '/'), ('arm1', '/arm1'),
                                                 ('/robots/arm_2/', '/robots/arm_2')])
def test_namespaces_are_normalised(namespace, expected):
    assert normalize_namespace(namespace) == expected


@pytest.mark.parametrize('namespace', ['1arm', 'arm-1', 'arm 1', 'ärm'])
def test_invalid_namespaces_are_refused(namespace, tmp_path):
    with pytest.raises(ValueError, match='each part must be letters, digits and underscores'):
        plan_graph(CONFIG, tmp_path, namespace=namespace)


def test_graph_topics_resolve_in_the_namespace():
    assert graph_topic('joint_states') == '/joint_states'
    assert graph_topic('joint_states', '/arm1') == '/arm1/joint_states'
    assert graph_topic('/clock', '/arm1') == '/arm1/clock'
    assert graph_topic('/rosout', '/arm1') == '/rosout'


def test_check_run_names_what_is_wrong():
    run = load_run_config(CONFIG, {'trajectory': {'rate': 500.0}})
    with pytest.raises(ConfigError, match=r'trajectory rate = 500.0 Hz must be 1 / ts = 1000 '
                                          'Hz'):
        check_run(run)
    far = load_run_config(CONFIG, {'/**': {'path.center': [0.0, 1.5, 0.2]}})
    with pytest.raises(ConfigError, match='leaves the reach of the arm'):
        check_run(far)


def _imports(folder: Path) -> set[str]:
    names: set[str] = set()
    for path in folder.glob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                names.add(node.module)
            elif isinstance(node, ast.Import):
                names.update(alias.name for alias in node.names)
    return names


def test_layers_bag_knows_no_controller_and_sim_no_config():
    package = ROOT / 'resonant_ctrl'
    bag = _imports(package / 'bag')
    assert not {name for name in bag if name.startswith(('resonant_ctrl.controller',
                                                         'resonant_ctrl.config',
                                                         'resonant_ctrl.params'))}, bag
    sim = _imports(package / 'sim')
    assert not {name for name in sim if name.startswith(('resonant_ctrl.config',
                                                         'resonant_ctrl.params',
                                                         'resonant_ctrl.study'))}, sim
    for folder in ('config', 'controller', 'kinematics', 'trajectory', 'sim', 'bag', 'study'):
        assert not {n for n in _imports(package / folder) if n.startswith('rclpy')}, folder


def test_every_shared_quantity_is_a_parameter_of_at_least_two_nodes():
    for name in SHARED_PARAMETERS:
        holders = [node for node in GRAPH_NODES
                   if any(spec.name == name for spec in NODE_PARAMETERS[node])]
        assert len(holders) >= 2, name
