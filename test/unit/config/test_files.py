"""The syntax of a configuration: values read as rcl reads them (params files and ``-p``)."""

import pytest
from resonant_ctrl.config import default_config
from resonant_ctrl.config import load_params_file, load_run_config
from resonant_ctrl.config.files import load_yaml, parse_assignment, parse_overrides


@pytest.mark.parametrize('text, value', [
    ('5e-2', 0.05), ('1e3', 1000.0), ('1E-3', 0.001), ('-2e-1', -0.2), ('1.5e+2', 150.0),
    ('0.03', 0.03), ('.5', 0.5), ('12', 12), ('true', True),
    ("'5e-2'", '5e-2'), ('5e', '5e'), ('e5', 'e5'), ('[1e-3, 1e-3, 1e-3]', [0.001] * 3),
])
def test_scalars_read_as_rcl_reads_them(text, value):
    # rcl takes a plain scalar that strtod reads whole as a double; YAML 1.1 alone reads 5e-2
    # as text. Quoted scalars stay text in both.
    assert load_yaml(f'x: {text}') == {'x': value}
    assert parse_assignment(f'controller:x:={text}') == ('controller', 'x', value)


def test_an_exponent_without_a_dot_sets_a_double_parameter(tmp_path):
    overrides = parse_overrides(['controller:joint1.lambda:=5e-2',
                                 'rigid.rotor_inertia:=[1e-3,1e-3,1e-3]'])
    config = load_run_config(default_config(), overrides)
    assert config.values('controller')['joint1.lambda'] == 0.05
    assert config.values('motor_sim')['rigid.rotor_inertia'] == [0.001] * 3
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    ts: 1e-3\n')
    assert load_params_file(params)['/**']['ros__parameters']['ts'] == 0.001
