"""The parameter table: validation, the shipped config, and the generated docs."""

import math

import pytest
from resonant_ctrl.graph.plan import load_params_file, node_parameters
from resonant_ctrl.params import NODE_PARAMETERS, parameters_markdown, ParamSpec, spec_table
from support import ROOT


def test_docs_parameters_md_is_generated_from_the_specs():
    assert (ROOT / 'docs' / 'parameters.md').read_text().strip() == (
        parameters_markdown().strip()), 'regenerate: resonant-ctrl params > docs/parameters.md'


def test_no_parameter_name_is_also_a_group_of_others():
    # A params file nests dotted names: `experiment` and `experiment.start` cannot both be
    # written (one replaces the other), so a value would be lost on its way to the node.
    for node, specs in NODE_PARAMETERS.items():
        names = {spec.name for spec in specs}
        for name in names:
            groups = [other for other in names if other.startswith(name + '.')]
            assert not groups, f'{node}: {name} is also the group of {groups}'


def test_shipped_config_uses_only_known_parameters_with_valid_values():
    data = load_params_file(ROOT / 'config' / 'tracking.yaml')
    known = set().union(*(spec_table(specs) for specs in NODE_PARAMETERS.values()))
    for section in data:
        for name in node_parameters({section: data[section]}, section):
            assert name in known, f'{section}: unknown key {name}'
    for node, specs in NODE_PARAMETERS.items():
        table = spec_table(specs)
        for name, value in node_parameters(data, node).items():
            if name in table:
                table[name].validate(value)


def test_defaults_are_valid():
    for specs in NODE_PARAMETERS.values():
        for spec in specs:
            assert spec.validate(spec.default) == spec.default


@pytest.mark.parametrize('spec, value, message', [
    (ParamSpec('x', 1.0, '', low=0.0, exclusive_low=True), 0.0, 'x = 0.0 is invalid: must be '
     'a finite number > 0'),
    (ParamSpec('x', 1.0, ''), math.nan, 'must be a finite number'),
    (ParamSpec('x', 1.0, ''), 'a', "x = 'a' is invalid"),
    (ParamSpec('m', 'a', '', choices=('a', 'b')), 'c', 'must be one of a, b'),
    (ParamSpec('v', [0.0, 0.0, 0.0], '', length=3), [1.0], 'a list of 3 numbers'),
    (ParamSpec('n', 1, '', low=0, high=5), 6, 'an integer >= 0 and <= 5'),
    (ParamSpec('b', False, ''), 1, 'true or false'),
])
def test_validation_messages_name_value_and_allowed(spec, value, message):
    with pytest.raises(ValueError, match=message.replace('(', r'\(')):
        spec.validate(value)


def test_the_command_order_maps_the_robots_joints_or_joint1_to_3():
    from resonant_ctrl.params import command_indices, JOINT_NAMES_PARAM
    robot = ['shoulder', 'elbow', 'wrist']
    assert command_indices(robot, ['wrist', 'shoulder', 'elbow']) == [2, 0, 1]
    assert command_indices(robot, ['joint1', 'joint2', 'joint3']) == [0, 1, 2]
    assert command_indices(['joint1', 'joint2', 'joint3'], ['joint3', 'joint1', 'joint2']) == [
        2, 0, 1]
    for bad in (['wrist', 'shoulder', 'hand'], ['wrist', 'joint3', 'elbow']):
        with pytest.raises(ValueError, match='command_joints'):
            command_indices(robot, bad)
    with pytest.raises(ValueError, match='3 distinct'):
        JOINT_NAMES_PARAM.validate(['a', 'a', 'b'])
    with pytest.raises(ValueError, match='3 distinct'):
        JOINT_NAMES_PARAM.validate(['a', 'b'])


def test_the_real_arm_configuration_is_a_realtime_driver_run():
    from resonant_ctrl.config.run import check_run, load_run_config
    run = load_run_config(ROOT / 'config' / 'real_arm.yaml')
    check_run(run)
    control = run.parameters['controller']
    assert run.mode == 'realtime'
    assert control['input_qos'] == 'driver'
    assert control['command_output'] == 'float64_multi_array'
    assert control['command_topic'] == '/forward_voltage_controller/commands'
    default = load_run_config(ROOT / 'config' / 'tracking.yaml').parameters['controller']
    assert (default['input_qos'], default['command_output']) == ('graph', 'joint_state')
