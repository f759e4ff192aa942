"""
The tip path in the run configuration: ``path.kind``, ``path.*``, ``speed.*`` (issue 14).

Each kind parses into the trajectory the run uses (its period and ω0 follow it), the shared
values are refused when two nodes would disagree, a bad value or an unreachable path is named
before a run starts, and the closed loop converges on a non-ellipse path.
"""

import math

import pytest
from resonant_ctrl.config import ConfigError, load_run_config, run_config_from_text
from resonant_ctrl.config.factories import PATH_CLASSES, trajectory_from
from resonant_ctrl.config.record import design_figures, read_run_record, recorded_run_config
from resonant_ctrl.config.run import check_run, start_joint_positions
from resonant_ctrl.params import PATH_KIND_PARAMETERS, PATH_KINDS, SHARED_PARAMETERS
from resonant_ctrl.study import simulate_run
from resonant_ctrl.trajectory import (
    Circle, CosineSpeed, Ellipse, Lemniscate, Lissajous12, PathTrajectory, PlaneEllipse,
    RoundedRectangle)
from support import ROOT
import yaml

CONFIG = ROOT / 'config' / 'tracking.yaml'
CLASSES = {'plane_ellipse': PlaneEllipse, 'circle': Circle, 'lemniscate': Lemniscate,
           'rounded_rectangle': RoundedRectangle, 'lissajous': Lissajous12}


def run_with(**shared):
    """Return the shipped config with ``/**`` overrides (dots written as __)."""
    return load_run_config(CONFIG, {'/**': {k.replace('__', '.'): v for k, v in shared.items()}})


def test_the_default_is_the_papers_ellipse_object():
    run = load_run_config(CONFIG)
    assert run.path_kind == 'ellipse' and run.speed_law == 'constant'
    assert type(run.trajectory) is Ellipse
    assert run.trajectory == Ellipse(a=0.2, b=0.1, center=(0.0, 0.5, 0.2), speed=0.2)
    assert run.ellipse is run.trajectory
    assert run.period == run.trajectory.period and run.omega0 == run.trajectory.omega0


@pytest.mark.parametrize('law', ['constant', 'cosine'])
@pytest.mark.parametrize('kind', PATH_KINDS)
def test_each_kind_parses_checks_and_sets_the_period(kind, law):
    run = run_with(path__kind=kind, speed__law=law)
    trajectory = run.trajectory
    if kind == 'ellipse' and law == 'constant':
        assert isinstance(trajectory, Ellipse)
    else:
        assert isinstance(trajectory, PathTrajectory)
        assert isinstance(trajectory.path, CLASSES.get(kind, PlaneEllipse))
        assert isinstance(trajectory.speed_law, CosineSpeed) == (law == 'cosine')
        assert trajectory.path.center == (0.0, 0.5, 0.2)
    assert run.period == trajectory.period
    assert run.omega0 == pytest.approx(2 * math.pi / run.period, rel=1e-15)
    assert run.steps(2) == round(2 * run.period / run.ts)
    check_run(run)  # the defaults of every kind are within the default arm's reach
    start = trajectory.state(0.0).position
    assert run.arm.forward(run.start_positions()) == pytest.approx(start, abs=1e-12)
    # The node's start pose is the run's.
    assert start_joint_positions(run.values('motor_sim')) == run.start_positions()
    # The params file of the run carries the path, and reads back to the same trajectory.
    document = run.document()
    assert document['/**']['ros__parameters']['path']['kind'] == kind
    again = run_config_from_text(yaml.safe_dump(document), 'the document')
    assert again.trajectory == trajectory


def test_the_path_is_placed_and_timed_by_the_ellipse_parameters():
    run = run_with(path__kind='circle', path__circle__radius=0.12, path__normal=[0.0, 1.0, 1.0],
                   path__center=[0.1, 0.45, 0.25], path__yaw=0.3, path__speed=0.15,
                   path__start_phase=math.pi, speed__law='cosine', speed__amplitude=-0.4,
                   speed__harmonic=3)
    trajectory = run.trajectory
    assert trajectory.path == Circle(radius=0.12, center=(0.1, 0.45, 0.25),
                                     normal=(0.0, 1.0, 1.0), rotation=0.3)
    assert trajectory.speed_law == CosineSpeed(v0=0.15, amplitude=-0.4, cycles=3)
    # start_phase: the loop angle for the kinds other than the ellipses.
    assert trajectory.start_arc_length == pytest.approx(0.5 * trajectory.perimeter, rel=1e-15)
    assert run.period == pytest.approx(2 * math.pi * 0.12 / (0.15 * math.sqrt(1 - 0.16)),
                                       rel=1e-14)
    # The ellipses keep the parametric angle; the cosine law's ellipse is the same curve.
    ellipse = run_with(path__start_phase=1.0, path__yaw=0.4)
    cosine = run_with(path__start_phase=1.0, path__yaw=0.4, speed__law='cosine')
    assert cosine.trajectory.state(0.0).position == pytest.approx(
        ellipse.trajectory.state(0.0).position, abs=1e-15)


def test_the_path_parameters_are_shared_and_a_disagreement_names_both_places(tmp_path):
    for name in ('path.kind', 'path.normal', 'path.lemniscate.half_length', 'speed.law',
                 'speed.amplitude', 'speed.harmonic'):
        assert name in SHARED_PARAMETERS
    with pytest.raises(ConfigError) as error:
        load_run_config(CONFIG, {'trajectory': {'path.kind': 'lemniscate'}})
    message = str(error.value)
    assert 'path.kind is shared by trajectory, ik and motor_sim' in message
    assert "trajectory gets 'lemniscate' from -p, section trajectory" in message
    assert f"ik gets 'ellipse' from params file {CONFIG}, section /**" in message
    file = tmp_path / 'two.yaml'
    file.write_text('trajectory:\n  ros__parameters:\n    speed: {law: cosine}\n'
                    'motor_sim:\n  ros__parameters:\n    speed: {law: constant}\n')
    with pytest.raises(ConfigError, match=r'speed.law is shared by trajectory, ik and '
                                          r"motor_sim .* trajectory gets 'cosine' from params "
                                          r'file .*two.yaml, section trajectory, ik gets '
                                          r"'constant' from the default"):
        load_run_config(file)


@pytest.mark.parametrize('values, message', [
    ({'path.kind': 'square'}, "path.kind = 'square' is invalid: must be one of ellipse, "
     'plane_ellipse, circle, lemniscate, rounded_rectangle, lissajous'),
    ({'speed.law': 'sine'}, "speed.law = 'sine' is invalid: must be one of constant, cosine"),
    ({'speed.amplitude': 1.0}, 'speed.amplitude = 1.0 is invalid: must be a finite number >= '
     '-0.99 and <= 0.99'),
    ({'speed.harmonic': 0}, 'speed.harmonic = 0 is invalid: must be an integer >= 1'),
    ({'path.circle.radius': 0.0}, 'path.circle.radius = 0.0 is invalid: must be a finite '
     'number > 0'),
    ({'path.normal': [0.0, 1.0]}, 'path.normal = [0.0, 1.0] is invalid: must be a list of 3'),
    ({'path.kind': 'rounded_rectangle', 'path.rounded_rectangle.corner_radius': 0.15},
     'path.kind rounded_rectangle: path.rounded_rectangle.corner_radius must be <= '
     'min(length, width) / 2 = 0.1 m, got 0.15'),
    ({'path.kind': 'lissajous', 'path.lissajous.phase': 1.55},
     'path.kind lissajous: path.lissajous.phase must have |cos phase| >= 0.05'),
    ({'path.kind': 'plane_ellipse', 'path.normal': [0.0, 0.0, 0.0]},
     'path.kind plane_ellipse: path.normal must be a non-zero vector'),
    ({'path.kind': 'plane_ellipse', 'ellipse.semi_minor': 0.3},
     'path.kind plane_ellipse: ellipse.semi_major (semi-major axis) must be >= b'),
])
def test_a_bad_value_is_named_with_what_is_allowed(values, message):
    with pytest.raises(ConfigError) as error:
        load_run_config(CONFIG, {'/**': values})
    assert message in str(error.value)


@pytest.mark.parametrize('values, message', [
    ({'path.kind': 'circle', 'path.circle.radius': 0.7},
     r'the path \(path.kind circle: path.center, path.yaw, path.circle.radius, '
     r'path.normal, path.speed, path.start_phase, speed.law\) leaves the reach of the arm'),
    ({'path.kind': 'lemniscate', 'path.lemniscate.half_length': 1.2, 'speed.law': 'cosine'},
     r'path.kind lemniscate: .*speed.amplitude, speed.harmonic\) leaves the reach'),
    # Tilted into the vertical plane through the base: the tip passes over the shoulder.
    ({'path.kind': 'rounded_rectangle', 'path.normal': [1.0, 0.0, 0.0],
      'path.center': [0.0, 0.0, 0.75], 'path.rounded_rectangle.length': 0.5},
     r'path.kind rounded_rectangle'),
])
def test_an_unreachable_path_is_refused_before_the_run(values, message):
    run = load_run_config(CONFIG, {'/**': values})
    with pytest.raises(ConfigError, match=message):
        check_run(run)


def test_every_kind_documents_what_it_reads():
    assert set(PATH_KIND_PARAMETERS) == set(PATH_KINDS) == set(PATH_CLASSES)
    defaults = load_run_config(CONFIG).values('trajectory')
    for kind, names in PATH_KIND_PARAMETERS.items():
        for name in names:
            assert name in defaults, name
            changed = dict(defaults, **{'path.kind': kind, 'speed.law': 'cosine'})
            value = changed[name]
            changed[name] = [v * 0.9 + 0.05 for v in value] if isinstance(value, list) \
                else value * 0.8 + 0.011
            assert trajectory_from(changed) != trajectory_from(
                dict(changed, **{name: value})), f'{kind} ignores {name}'


def test_the_bag_record_of_a_lemniscate_run(tmp_path):
    run = run_with(path__kind='lemniscate')
    file = tmp_path / 'run.yaml'
    file.write_text(yaml.safe_dump(run.document()))
    record, config = read_run_record(file, '0')
    assert config is not None and config.trajectory == run.trajectory
    assert float(record['omega0']) == run.trajectory.omega0
    assert record['omega0_source'] == 'path.kind lemniscate, speed.law constant'
    assert recorded_run_config(record).trajectory == run.trajectory
    assert design_figures(load_run_config(CONFIG))['omega0_source'] == 'ellipse'
    with pytest.raises(ValueError, match='path.kind lemniscate .* use RunConfig.trajectory'):
        run.ellipse


def test_the_closed_loop_converges_on_the_lemniscate():
    """The paper's tuning on the figure eight: loop >= 2 within 0.003 mm (measured 0.0022051)."""
    run = run_with(path__kind='lemniscate')
    errors = [e * 1e3 for e in simulate_run(run, 3).max_error_per_loop(run.period)]
    assert len(errors) == 3
    assert errors[0] > 0.5
    assert errors[1] < 0.003 and errors[2] < 0.003
    assert f'{errors[1]:.4g}' == f'{errors[2]:.4g}'  # the steady state of the resonant loop
