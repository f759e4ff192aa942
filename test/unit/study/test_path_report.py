"""Tests of the every-path report: the harmonic fit and the three tunings (no ROS)."""

import math

import numpy as np
import pytest
from resonant_ctrl.config import default_config
from resonant_ctrl.config.run import load_run_config
from resonant_ctrl.study.path_report import (
    format_table, harmonic_fit, main, path_case, path_overrides)
from resonant_ctrl.study.simulation import simulate_run


def test_the_fit_recovers_a_synthetic_signals_harmonics_exactly():
    period = 4.8
    omega0 = 2 * math.pi / period
    t = np.arange(1.3, 1.3 + period, 1e-3)  # one whole period, not starting at 0
    # A vector signal: harmonic 7 of amplitude 3 (an ellipse of semi-axes 3 and 1 in x, y),
    # harmonic 2 of amplitude 1.5 along z, harmonic 40 of 0.5 along x, and an offset.
    values = np.column_stack([
        3.0 * np.cos(7 * omega0 * t + 0.4) + 0.5 * np.sin(40 * omega0 * t) + 0.2,
        1.0 * np.sin(7 * omega0 * t + 0.4),
        1.5 * np.cos(2 * omega0 * t - 1.0)])
    fit = harmonic_fit(t, values, omega0, 40)
    assert fit.dominant == 7
    assert fit.dominant_amplitude == pytest.approx(3.0, abs=1e-10)
    assert fit.amplitudes[2] == pytest.approx(1.5, abs=1e-10)
    assert fit.amplitudes[40] == pytest.approx(0.5, abs=1e-10)
    assert fit.amplitudes[0] == pytest.approx(0.2, abs=1e-10)
    others = [a for k, a in enumerate(fit.amplitudes) if k not in (0, 2, 7, 40)]
    assert max(others) < 1e-10 and fit.residual < 1e-10 and fit.residual_share < 1e-10
    assert fit.peak == pytest.approx(np.linalg.norm(values, axis=1).max())
    assert fit.share == pytest.approx(3.0 / fit.peak)
    # A scalar signal: the amplitude is hypot(a, b).
    scalar = harmonic_fit(t, 0.3 * np.cos(5 * omega0 * t) - 0.4 * np.sin(5 * omega0 * t),
                          omega0, 10)
    assert scalar.dominant == 5 and scalar.dominant_amplitude == pytest.approx(0.5, abs=1e-12)
    assert scalar.to_dict()['dominant'] == 5


def test_the_fit_refuses_bad_input():
    t = np.linspace(0.0, 1.0, 50)
    with pytest.raises(ValueError, match='omega0 must be'):
        harmonic_fit(t, t, 0.0)
    with pytest.raises(ValueError, match='one sample per instant'):
        harmonic_fit(t, t[:-1], 1.0, 2)
    with pytest.raises(ValueError, match='cannot determine'):
        harmonic_fit(t, t, 1.0, 40)
    with pytest.raises(ValueError, match='path.kind must be one of'):
        path_overrides('square', 'constant')
    with pytest.raises(ValueError, match='speed.law must be one of'):
        path_overrides('circle', 'sine')


@pytest.fixture(scope='module')
def circle():
    # jobs=1: the tuner's sweep in this process (the unit tier starts no process).
    return path_case(default_config(), 'circle', 'constant', factors=(3.0,), loops=2, jobs=1)


def test_the_pick_is_feasible_and_no_worse_than_the_paper(circle):
    assert circle.kind == 'circle' and circle.law == 'constant'
    assert circle.period_s == pytest.approx(2 * math.pi * 0.1 / 0.2)
    assert circle.candidate_count == 4  # λ/T in (3, 10) × H in (1, 2)
    paper, two, pick = (circle.result(label).candidate for label in ('paper', 'H=2', 'pick'))
    assert (paper.harmonics, paper.lambda_factor) == (1, 10.0)
    assert (two.harmonics, two.lambda_factor) == (2, 10.0)
    assert pick.feasible and pick.ms <= 1.6 and not pick.saturated
    assert paper.feasible  # Ms 1.36
    assert pick.steady_error_mm <= paper.steady_error_mm
    for result in circle.results:
        c, fit = result.candidate, result.harmonics
        # The fit's peak is loop 2's largest error, one of the loops the figure covers.
        assert fit.peak == pytest.approx(c.max_error_mm[1], rel=1e-12)
        assert 1 <= fit.dominant <= 40 and 0.0 < fit.share <= 1.0
    # The constant-speed circle's tip reference is harmonic 1 alone; the IK puts 2 ω0 into
    # the joints, and that is what the paper's controller leaves.
    assert circle.result('paper').harmonics.dominant == 2
    table = format_table([circle])
    assert table.count('\n| circle | constant |') == 3
    # The smooth circle's error is its first 40 harmonics to well within 1 %.
    assert circle.result('paper').harmonics.residual_share < 0.01
    assert circle.to_dict()['results'][2]['label'] == 'pick'


def test_the_paper_row_of_the_default_ellipse_is_simulate_run():
    case = path_case(default_config(), 'ellipse', 'constant', factors=(10.0,),
                     harmonics=(1,), loops=2, jobs=1)
    paper = case.result('paper').candidate
    run = simulate_run(load_run_config(default_config()), 2)
    expected = [e * 1e3 for e in run.max_error_per_loop(case.period_s)]
    assert list(paper.max_error_mm) == expected
    assert paper.steady_error_mm == pytest.approx(0.0071367, abs=5e-8)
    assert paper.peak_voltage_v == float(np.abs(run.voltages).max())


def test_the_cosine_law_and_the_command(capsys):
    config = load_run_config(default_config(), path_overrides('lemniscate', 'cosine'))
    assert config.path_kind == 'lemniscate' and config.speed_law == 'cosine'
    assert main(['--kinds', 'circle', '--laws', 'cosine', '--factors', '10',
                 '--harmonics', '1', '--loops', '2', '--json', '--jobs', '1']) == 0
    import json
    data = json.loads(capsys.readouterr().out)
    assert data['cosine'] == {'speed.amplitude': 0.3, 'speed.harmonic': 1}
    (case,) = data['cases']
    assert (case['kind'], case['law']) == ('circle', 'cosine')
    # The cosine law's period: L / (v0 sqrt(1 - a²)).
    assert case['period_s'] == pytest.approx(2 * math.pi * 0.1 / (0.2 * math.sqrt(1 - 0.09)))
    assert [r['label'] for r in case['results']] == ['paper', 'H=2', 'pick']
    assert main(['--loops', '1', '--kinds', 'circle', '--jobs', '1']) == 2
    assert 'loops must be >= 2' in capsys.readouterr().err
