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


#: A params file of before the rename (ellipse.center, yaw, speed, start_phase set every path).
OLD_NAMES = """
/**:
  ros__parameters:
    ellipse: {semi_major: 0.2, semi_minor: 0.1, center: [0.0, 0.45, 0.2], yaw: 0.1,
              speed: 0.15, start_phase: 0.5}
    path: {kind: circle}
"""


def test_the_old_placement_names_are_read_as_path_names_with_a_warning(tmp_path, capsys):
    from resonant_ctrl.config.files import parse_params
    old = tmp_path / 'old.yaml'
    old.write_text(OLD_NAMES)
    new = tmp_path / 'new.yaml'
    new.write_text(OLD_NAMES.replace('center: [0.0, 0.45, 0.2], yaw: 0.1,\n              speed: '
                                     '0.15, start_phase: 0.5}', '}').replace(
        'path: {kind: circle}', 'path: {kind: circle, center: [0.0, 0.45, 0.2], yaw: 0.1, '
                                'speed: 0.15, start_phase: 0.5}'))
    assert 'ellipse.speed' not in new.read_text() and 'speed: 0.15' in new.read_text()
    assert load_run_config(old).trajectory == load_run_config(new).trajectory
    err = capsys.readouterr().err
    for name in ('center', 'yaw', 'speed', 'start_phase'):
        assert (f'warning: params file {old}: /**: deprecated parameter ellipse.{name}: read as '
                f'path.{name}; rename it') in err
    # A bag's recorded params file is read by the same reader.
    data = parse_params(OLD_NAMES, 'the recorded params file')
    assert data['/**']['ros__parameters']['path'] == {
        'kind': 'circle', 'center': [0.0, 0.45, 0.2], 'yaw': 0.1, 'speed': 0.15,
        'start_phase': 0.5}
    assert data['/**']['ros__parameters']['ellipse'] == {'semi_major': 0.2, 'semi_minor': 0.1}


def test_an_old_name_on_the_command_line_sets_the_new_one_and_both_are_refused(capsys):
    from resonant_ctrl.config import ConfigError
    from resonant_ctrl.config.files import parse_params
    assert parse_assignment('trajectory:ellipse.speed:=0.3') == ('trajectory', 'path.speed', 0.3)
    config = load_run_config(default_config(), parse_overrides(['ellipse.speed:=0.3']))
    assert config.trajectory.speed == 0.3
    assert 'deprecated parameter ellipse.speed: read as path.speed' in capsys.readouterr().err
    with pytest.raises(ConfigError, match='ellipse.speed and path.speed are both set; '
                                          'ellipse.speed is the old name of path.speed'):
        parse_params('/**:\n  ros__parameters:\n    ellipse: {speed: 0.2}\n'
                     '    path: {speed: 0.3}\n', 'a file')
