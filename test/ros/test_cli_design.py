"""``resonant-ctrl design`` as a user runs it: a real subprocess of the installed command."""

import json
import math
import os
import subprocess
import sys

import pytest
from resonant_ctrl.config import load_run_config
from resonant_ctrl.config.record import design_figures
from support import ROOT


def design(*args):
    return subprocess.run([sys.executable, '-m', 'resonant_ctrl.cli.main', 'design', *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=60,
                          env=dict(os.environ, MPLBACKEND='Agg'))


def test_json_has_the_documented_fields():
    result = design('--preset', 'paper', '--lambda-factor', '10', '--json')
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    for key in ('zeros', 'poles', 'gain', 'partial_fractions', 'Ms', 'Mp', 'Mn', 'discrete'):
        assert key in data
    poles = sorted(complex(*p).imag for p in data['poles'])
    assert poles[0] == pytest.approx(-math.sqrt(1.677), rel=1e-12)
    assert poles[-1] == pytest.approx(math.sqrt(1.677), rel=1e-12)
    assert 1.355 < data['Ms'] < 1.365 and 1.47 <= data['Mp'] <= 1.48
    pf = data['partial_fractions']
    assert set(pf) == {'integrator', 'lag', 'resonant', 'harmonics'}
    assert pf['harmonics'] == []
    assert pf['resonant']['den'] == [1.0, 0.0, pytest.approx(1.677)]
    assert data['discrete']['method'] == 'tustin_prewarp' and data['discrete']['ts'] == 0.001
    unit = [abs(complex(*p)) for p in data['discrete']['poles']]
    assert sum(abs(r - 1) < 1e-12 for r in unit) == 3  # integrator and the resonant pair


def test_the_defaults_are_the_run_configuration_s_design(tmp_path):
    # No preset: joint2 of the run configuration, designed for the graph's ω0 (the ellipse's,
    # 1.2970 rad/s, not the paper's 1.2950), with the figures the recorder stores in a bag.
    run = load_run_config(ROOT / 'config' / 'tracking.yaml')
    figures = design_figures(run)
    data = json.loads(design('--joint', 'joint2', '--json').stdout)
    assert data['omega0'] == pytest.approx(run.omega0, rel=1e-15)
    assert run.omega0 == pytest.approx(2 * math.pi / run.period)
    assert abs(run.omega0 - 1.2970) < 1e-4
    assert data['Ms'] == pytest.approx(figures['joint2']['Ms'], rel=1e-9)
    assert data['discrete']['ts'] == run.ts and data['discrete']['method'] == 'tustin_prewarp'
    # Another configuration moves the defaults with it.
    slow = tmp_path / 'slow.yaml'
    slow.write_text('/**:\n  ros__parameters:\n    ellipse: {speed: 0.1}\n'
                    'controller:\n  ros__parameters:\n    joint1: {lambda: 0.03}\n')
    data = json.loads(design('--config', str(slow), '--json').stdout)
    assert data['omega0'] == pytest.approx(run.omega0 / 2, rel=1e-12)
    assert data['lambda'] == pytest.approx(0.03)


def test_human_report_and_plot(tmp_path):
    plot = tmp_path / 'bode.png'
    result = design('--preset', 'paper-printed', '--plot', str(plot))
    assert result.returncode == 0, result.stderr
    assert '(s + 183.161)' in result.stdout
    assert 'Ms = 1.360' in result.stdout
    assert plot.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_period_and_method_options():
    by_period = json.loads(design('--period', '4.844224', '--method', 'zoh', '--json').stdout)
    assert by_period['omega0'] == pytest.approx(2 * math.pi / 4.844224)
    assert by_period['discrete']['method'] == 'zoh'


@pytest.mark.parametrize('args, message', [
    (['--lambda', '-0.1'], 'lambda must be > 0'),
    (['--T', '0'], 'T must be a finite number > 0 [s], got 0.0'),
    (['--K', '0'], 'K must be a finite non-zero number [rad/(V s)]'),
    (['--omega0', '-1'], 'omega0 must be > 0'),
    (['--ts', '0.02'], 'too large for this design'),
    (['--lambda-factor', 'nan'], 'must be a finite number > 0'),
    (['--method', 'euler'], 'invalid choice'),
    (['--voltage-limit', '-5'], '--voltage-limit must be a finite number > 0'),
])
def test_bad_input_exits_2_with_the_reason(args, message):
    result = design(*args)
    assert result.returncode == 2
    assert message in result.stderr
    assert result.stdout == ''


def test_three_to_five_harmonics_are_designed_as_a_cascade_and_six_is_refused():
    data = json.loads(design('--harmonics', '5', '--json').stdout)
    assert data['discrete']['structure'] == 'cascade' and len(data['etas']) == 12
    assert list(data['discrete']['sections']) == [
        'integrator', 'lag', 'resonant', 'harmonic2', 'harmonic3', 'harmonic4', 'harmonic5']
    unit = [complex(*p) for p in data['discrete']['poles'] if abs(abs(complex(*p)) - 1) < 1e-12]
    angles = sorted(round(abs(math.atan2(p.imag, p.real)) / (data['omega0'] * 1e-3), 9)
                    for p in unit)
    assert angles == [0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0, 4.0, 4.0, 5.0, 5.0]
    assert 2.17 < data['Ms'] < 2.19
    human = design('--harmonics', '3').stdout
    assert 'cascade: C(z) = lag + integrator · resonant · harmonic2 · harmonic3' in human
    result = design('--harmonics', '6')
    assert result.returncode == 2
    assert 'harmonics must be an integer from 1 to 5, got 6' in result.stderr
