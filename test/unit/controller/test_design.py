"""The analytic design: interpolation conditions, eq. (5)-(10), robustness figures."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from resonant_ctrl.controller import (
    closed_form_etas, design_resonant, design_robustness, MotorPlant, PAPER_K, PAPER_T,
    solve_etas)
from resonant_ctrl.controller.design import paper_eq8, target_denominator
from resonant_ctrl.controller.presets import PRESETS

W0 = math.sqrt(1.677)
PLANT = MotorPlant(PAPER_K, PAPER_T)


@pytest.fixture(scope='module')
def stated():
    return design_resonant(PLANT, 10 * PAPER_T, W0)


def one_minus_t(design, s):
    """Numerator of 1 - T(s) over D(s), evaluated from the etas alone."""
    n = design.etas.numerator()
    d = target_denominator(design.plant.T, design.lam)
    return (np.polyval(d, s) - np.polyval(n, s)) / np.polyval(d, s)


def test_interpolation_conditions_hold(stated):
    n = stated.etas.numerator()
    d = target_denominator(PAPER_T, stated.lam)
    f = np.polysub(d, n)
    assert abs(np.polyval(f, 0.0)) < 1e-15
    assert abs(np.polyval(np.polyder(f), 0.0)) < 1e-15
    assert abs(one_minus_t(stated, 1j * W0)) < 1e-13
    assert abs(np.polyval(n, -1.0 / PAPER_T)) < 1e-12


def test_controller_poles_are_zero_and_plus_minus_i_omega0(stated):
    # Roots of the denominator polynomial, not the stored factors.
    roots = np.roots(stated.den)
    assert min(abs(roots)) < 1e-9
    for target in (1j * W0, -1j * W0):
        assert min(abs(roots - target)) < 1e-9
    assert min(abs(roots + stated.lag_pole)) < 1e-9
    # The response really diverges at ±iω0 and at 0.
    for s in (1j * W0 * (1 + 1e-9), 1e-9j):
        assert abs(stated.frequency_response(s)) > 1e11


def test_printed_eq7_eta2_misprint_moves_the_resonant_pair(stated):
    t, lam, w2 = PAPER_T, stated.lam, W0 ** 2
    misprinted = (-2 * t ** 3 * lam * w2 - 2 * t ** 2 * lam ** 2 * w2 + 6 * t ** 2 + 8 * t * lam
                  + lam ** 2)
    e = stated.etas
    n = np.array([e.eta4, e.eta3, misprinted, e.eta1, 1.0])
    d = target_denominator(t, lam)
    residual = abs(np.polyval(d, 1j * W0) - np.polyval(n, 1j * W0)) / abs(np.polyval(d, 1j * W0))
    assert residual > 1e-8  # the exact design gives < 1e-13: see the test above
    roots = np.roots(np.polysub(d, n))
    assert min(abs(roots - 1j * W0)) > 0.1  # the pair moves to about ±1.07i


def test_closed_form_etas_equal_interpolation_solution():
    for lam_factor, w0 in ((10, W0), (3, 2.0), (25, 0.3)):
        a = solve_etas(PAPER_T, lam_factor * PAPER_T, w0)
        b = closed_form_etas(PAPER_T, lam_factor * PAPER_T, w0)
        for x, y in zip((a.eta1, a.eta2, a.eta3, a.eta4), (b.eta1, b.eta2, b.eta3, b.eta4)):
            assert x == pytest.approx(y, rel=1e-12)


def test_eq8_closed_form_equals_design(stated):
    eq8 = paper_eq8(PLANT, stated.lam, W0)
    s = 1j * np.logspace(-2, 5, 300)
    ours = stated.frequency_response(s)
    assert np.max(np.abs(eq8(s) / ours - 1)) < 1e-12


def test_closed_loop_equals_target_t(stated):
    import control as ct  # here, not at the top (1 s): an xdist worker that runs none skips it
    c = stated.transfer_function()
    g = PLANT.transfer_function()
    closed = ct.feedback(c * g, 1)
    target = stated.target_transfer_function()
    s = 1j * np.logspace(-3, 5, 400)
    s = s[np.abs(np.abs(s) - W0) > 1e-3]
    assert np.max(np.abs(closed(s) / target(s) - 1)) < 1e-9


def test_parallel_form_sums_to_controller(stated):
    pf = stated.parallel()
    s = 1j * np.logspace(-2, 5, 300) + 0.01
    assert np.max(np.abs(pf.evaluate(s) / stated.frequency_response(s) - 1)) < 1e-11


def test_stated_parameters_give_paper_robustness(stated):
    figures = design_robustness(stated)
    assert figures.Ms.value == pytest.approx(1.36, abs=0.005)
    assert 1.47 <= figures.Mp.value <= 1.48
    assert figures.Mn.value == pytest.approx(stated.gain, rel=1e-9)
    assert math.isinf(figures.Mn.frequency)


def test_robustness_peaks_agree_with_a_brute_force_sweep(stated):
    figures = design_robustness(stated)
    c = stated.transfer_function()
    g = PLANT.transfer_function()
    w = np.linspace(0.5 * figures.Ms.frequency, 2 * figures.Ms.frequency, 400001)
    sens = np.abs(1 / (1 + (c * g)(1j * w)))
    assert figures.Ms.value >= sens.max() - 1e-12
    assert figures.Ms.value - sens.max() < 1e-9
    w = np.linspace(0.5 * figures.Mp.frequency, 2 * figures.Mp.frequency, 400001)
    import control as ct
    comp = np.abs(ct.feedback(c * g, 1)(1j * w))
    assert figures.Mp.value >= comp.max() - 1e-12
    assert figures.Mp.value - comp.max() < 1e-9


def sig4(x):
    return float(f'{x:.4g}')


def test_printed_eq9_and_eq10_follow_from_paper_printed_preset():
    preset = PRESETS['paper-printed']
    plant = preset.plant
    design = design_resonant(plant, preset.lambda_factor * plant.T, preset.omega0)
    zeros = sorted(-design.zeros.real)
    assert [sig4(z) for z in zeros] == [sig4(z) for z in (15.620, 27.620, 39.455, 183.161)]
    assert sig4(design.gain) == sig4(29.368)
    assert sig4(design.lag_pole) == sig4(586.116)
    assert sig4(design.omega0 ** 2) == sig4(1.677)
    pf = design.parallel()
    printed = (93149.09, 29.368, 6976.05, 586.1162704, -92317.59, 20182.47)
    ours = (pf.integrator, pf.lag_b1, pf.lag_b0, pf.lag_pole, pf.res_c1, pf.res_c0)
    assert [sig4(x) for x in ours] == [sig4(x) for x in printed]


def test_stated_parameters_do_not_give_the_printed_numbers(stated):
    assert sig4(-stated.zeros.real.min()) != sig4(183.161)
    assert sig4(stated.gain) != sig4(29.368)
    assert sig4(stated.parallel().integrator) != sig4(93149.09)


@settings(max_examples=60, deadline=None)
@given(k=st.floats(0.1, 1000), t=st.floats(1e-4, 0.5), factor=st.floats(0.5, 50),
       w0=st.floats(0.01, 50))
def test_any_plant_lambda_omega0_satisfies_the_conditions(k, t, factor, w0):
    lam = factor * t
    if w0 * max(t, lam) > 5:
        return  # the resonance well above the closed-loop bandwidth: ill posed, not our case
    design = design_resonant(MotorPlant(k, t), lam, w0)
    assert abs(one_minus_t(design, 1j * w0)) < 1e-9
    s = 1j * np.logspace(-2, 2, 50) / max(t, lam)
    s = s[np.abs(np.abs(s) - w0) > 1e-3 * w0]  # not on the resonant poles themselves
    g = k / (s * (t * s + 1))
    loop = design.frequency_response(s) * g
    target = np.polyval(design.etas.numerator(), s) / np.polyval(target_denominator(t, lam), s)
    assert np.max(np.abs(loop / (1 + loop) / target - 1)) < 1e-7


@pytest.mark.parametrize('lam, w0, message', [
    (0.0, W0, 'lambda must be > 0'),
    (-0.01, W0, 'lambda must be > 0'),
    (float('nan'), W0, 'lambda must be a finite number'),
    (0.05, -1.0, 'omega0 must be > 0'),
    (0.05, 0.0, 'omega0 must be > 0'),
    (0.05, float('inf'), 'omega0 must be a finite number'),
])
def test_design_validation(lam, w0, message):
    with pytest.raises(ValueError, match=message):
        design_resonant(PLANT, lam, w0)


def test_second_harmonic_design_has_exact_poles_and_meets_its_conditions():
    design = design_resonant(PLANT, 10 * PAPER_T, W0, harmonics=2)
    roots = np.roots(design.den)
    for target in (0.0, 1j * W0, -1j * W0, 2j * W0, -2j * W0):
        assert min(abs(roots - target)) < 1e-7
    n = design.etas.numerator()
    d = target_denominator(PAPER_T, design.lam, 2)
    for w in (W0, 2 * W0):
        assert abs((np.polyval(d, 1j * w) - np.polyval(n, 1j * w)) / np.polyval(d, 1j * w)) < 1e-12
    assert abs(np.polyval(n, -1.0 / PAPER_T)) < 1e-12
    s = 1j * np.logspace(-2, 4, 200)
    s = s[np.min(np.abs(np.abs(s)[:, None] - np.array([W0, 2 * W0])), axis=1) > 1e-3]
    loop = design.frequency_response(s) * PLANT.frequency_response(s)
    target = np.polyval(n, s) / np.polyval(d, s)
    assert np.max(np.abs(loop / (1 + loop) / target - 1)) < 1e-8
    assert np.max(np.abs(design.parallel().evaluate(s + 0.01)
                         / design.frequency_response(s + 0.01) - 1)) < 1e-8


def test_general_solver_reduces_to_the_paper_for_one_harmonic():
    from resonant_ctrl.controller.design import solve_harmonic_etas
    a = solve_harmonic_etas(PAPER_T, 10 * PAPER_T, W0, 1)
    b = closed_form_etas(PAPER_T, 10 * PAPER_T, W0)
    assert a.values == pytest.approx(b.values, rel=1e-12)


@pytest.mark.parametrize('harmonics', [0, 6, 2.0, True])
def test_harmonics_outside_one_to_five_are_refused(harmonics):
    with pytest.raises(ValueError, match='harmonics must be an integer from 1 to 5, got '):
        design_resonant(PLANT, 10 * PAPER_T, W0, harmonics=harmonics)
