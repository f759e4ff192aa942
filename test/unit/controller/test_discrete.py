"""Discretisation methods, the discrete controller, closed-loop tracking and anti-windup."""

import math

import numpy as np
import pytest
from resonant_ctrl.controller import (
    design_resonant, DiscreteController, discretize, max_stable_sample_time, METHODS,
    MotorPlant, nyquist_limit, PAPER_K, PAPER_T)
from scipy.signal import cont2discrete

W0 = math.sqrt(1.677)
TS = 1e-3
PLANT = MotorPlant(PAPER_K, PAPER_T)
DESIGN = design_resonant(PLANT, 10 * PAPER_T, W0)
EXACT = ('tustin_prewarp', 'impulse', 'zoh', 'matched')
#: Largest relative error |C_d(e^{iωTs}) / C(iω) - 1| (near ω0, and up to 50 Hz), per method.
TOLERANCES = {
    'tustin_prewarp': (3e-6, 0.005),
    'matched': (1e-6, 0.01),
    'zoh': (2e-3, 0.16),      # the hold's half-sample delay: |e^{-iωTs/2} - 1| ≈ ωTs/2
    'impulse': (1e-3, 0.45),  # aliasing of the lag branch's large residue
    'tustin': (3e-4, 0.005),  # frequency warping shifts the resonance: see docs/design.md
}


def zoh_plant(ts=TS):
    a = np.array([[0.0, 1.0], [0.0, -1.0 / PLANT.T]])
    b = np.array([[0.0], [PLANT.K / PLANT.T]])
    ad, bd, *_ = cont2discrete((a, b, np.array([[1.0, 0.0]]), np.zeros((1, 1))), ts, 'zoh')
    return ad, bd[:, 0]


def simulate(controller, reference, steps, ts=TS):
    ad, bd = zoh_plant(ts)
    x = np.zeros(2)
    outputs, commands = np.empty(steps), np.empty(steps)
    for k in range(steps):
        outputs[k] = x[0]
        commands[k] = controller.step(reference(k) - x[0])
        x = ad @ x + bd * commands[k]
    return outputs, commands


@pytest.mark.parametrize('method', METHODS)
def test_integrator_pole_exactly_at_one(method):
    section = discretize(DESIGN, TS, method).integrator
    assert section.a1 == -1.0 and section.a2 == 0.0


@pytest.mark.parametrize('method', EXACT)
def test_resonant_pair_on_unit_circle_at_omega0_ts(method):
    section = discretize(DESIGN, TS, method).resonant
    poles = np.roots([1.0, section.a1, section.a2])
    assert np.max(np.abs(np.abs(poles) - 1.0)) < 1e-12
    assert np.max(np.abs(np.abs(np.angle(poles)) - W0 * TS)) < 1e-12


def test_plain_tustin_warps_the_resonance():
    section = discretize(DESIGN, TS, 'tustin').resonant
    poles = np.roots([1.0, section.a1, section.a2])
    assert np.max(np.abs(np.abs(poles) - 1.0)) < 1e-12
    warped = 2 * math.atan(W0 * TS / 2)
    assert np.max(np.abs(np.abs(np.angle(poles)) - warped)) < 1e-12
    assert abs(warped - W0 * TS) > 1e-10


@pytest.mark.parametrize('method', METHODS)
def test_frequency_response_matches_continuous(method):
    near_tol, band_tol = TOLERANCES[method]
    discrete = discretize(DESIGN, TS, method)
    near = W0 * np.array([0.5, 0.9, 0.99, 0.999, 1.001, 1.01, 1.1, 2.0])
    band = np.logspace(-2, math.log10(2 * math.pi * 50), 200)
    for w, tol in ((near, near_tol), (band, band_tol)):
        error = np.abs(discrete.frequency_response(w) / DESIGN.frequency_response(1j * w) - 1)
        assert error.max() < tol


def test_sections_sum_equals_transfer_function():
    discrete = discretize(DESIGN, TS, 'zoh')
    w = np.logspace(-1, 3, 50)
    tf = discrete.transfer_function()
    z = np.exp(1j * w * TS)
    # One 5th-order polynomial near z = 1 already loses about 1e-6 to rounding.
    assert np.max(np.abs(tf(z) / discrete.frequency_response(w) - 1)) < 1e-5


@pytest.mark.parametrize('method', EXACT)
def test_sinusoid_plus_offset_tracked_with_zero_steady_state_error(method):
    controller = DiscreteController(discretize(DESIGN, TS, method))
    amplitude, offset = 80.0, 30.0

    def reference(k):
        return offset + amplitude * math.sin(W0 * k * TS + 0.3)

    outputs, _ = simulate(controller, reference, 9000)
    errors = np.array([reference(k) for k in range(9000)]) - outputs
    assert np.max(np.abs(errors[:500])) > 1.0  # there is a transient
    assert np.max(np.abs(errors[6000:])) / amplitude < 1e-9


@pytest.mark.parametrize('ts, tolerance', [(1e-3, 0.1), (1e-4, 0.01)])
def test_step_response_converges_to_the_continuous_closed_loop(ts, tolerance):
    # The sampled loop adds about ω Ts / 2 of phase lag near crossover (100-300 rad/s), so at
    # 1 kHz the step response peaks 8 % higher than T(s); it converges as Ts shrinks.
    controller = DiscreteController(discretize(DESIGN, ts))
    steps = int(round(1.5 / ts))
    outputs, _ = simulate(controller, lambda k: 1.0, steps, ts)
    t = np.arange(steps) * ts
    import control as ct  # here, not at the top (1 s): an xdist worker that runs none skips it
    _, expected = ct.step_response(DESIGN.target_transfer_function(), t)
    assert np.max(np.abs(outputs - expected)) < tolerance


def test_reset_returns_to_initial_state():
    controller = DiscreteController(discretize(DESIGN, TS))
    first = [controller.step(0.1) for _ in range(20)]
    controller.reset()
    assert [controller.step(0.1) for _ in range(20)] == first


def overshoot(anti_windup, limit, step=100.0):
    controller = DiscreteController(discretize(DESIGN, TS), limit, anti_windup)
    outputs, commands = simulate(controller, lambda k: step, 6000)
    return (outputs.max() - step) / step, outputs, commands


def test_saturation_limits_the_voltage():
    _, _, commands = overshoot('back_calculation', 12.0)
    assert np.max(np.abs(commands)) == pytest.approx(12.0)
    assert np.mean(np.abs(commands) == 12.0) > 0.02


@pytest.mark.parametrize('anti_windup, bound', [('back_calculation', 0.05),
                                                ('conditional', 0.02)])
def test_anti_windup_prevents_the_windup_overshoot(anti_windup, bound):
    protected, outputs, _ = overshoot(anti_windup, 12.0)
    unprotected, raw, _ = overshoot('none', 12.0)
    assert protected < bound
    assert unprotected > 1.0  # without anti-windup the saturated loop winds up badly
    assert abs(outputs[-1] - 100.0) < 1e-9


def test_unsaturated_overshoot_is_the_design_s():
    # Sanity: without a limit the three modes behave identically.
    values = {aw: overshoot(aw, math.inf)[0] for aw in ('back_calculation', 'conditional', 'none')}
    assert len({round(v, 12) for v in values.values()}) == 1


def test_sample_time_limits():
    with pytest.raises(ValueError, match='Nyquist'):
        discretize(DESIGN, 0.01)
    limit = max_stable_sample_time(DESIGN, 'impulse')
    assert 1e-3 < limit < nyquist_limit(DESIGN)
    with pytest.raises(ValueError, match='largest stable ts for this method is'):
        discretize(DESIGN, 1.5 * limit, 'impulse')
    with pytest.raises(ValueError, match='ts must be > 0'):
        discretize(DESIGN, 0.0)
    with pytest.raises(ValueError, match='method must be one of'):
        discretize(DESIGN, TS, 'euler')


def test_controller_validation():
    discrete = discretize(DESIGN, TS)
    with pytest.raises(ValueError, match='anti_windup must be one of'):
        DiscreteController(discrete, 24.0, 'clamp')
    with pytest.raises(ValueError, match='voltage_limit must be > 0'):
        DiscreteController(discrete, -1.0)
    with pytest.raises(ValueError, match='error must be a finite number'):
        DiscreteController(discrete).step_checked(float('nan'))


def test_two_harmonics_tracked_with_zero_steady_state_error():
    design = design_resonant(PLANT, 10 * PAPER_T, W0, harmonics=2)
    discrete = discretize(design, TS)
    poles = np.roots([1.0, discrete.harmonics[0].a1, discrete.harmonics[0].a2])
    assert np.max(np.abs(np.abs(np.angle(poles)) - 2 * W0 * TS)) < 1e-12
    controller = DiscreteController(discrete)

    def reference(k):
        t = k * TS
        return 20.0 + 80.0 * math.sin(W0 * t) + 30.0 * math.cos(2 * W0 * t)

    outputs, _ = simulate(controller, reference, 9000)
    errors = np.array([reference(k) for k in range(9000)]) - outputs
    assert np.max(np.abs(errors[6000:])) / 80.0 < 1e-9
    # One resonant pair only: the second harmonic stays in the error.
    single = DiscreteController(discretize(DESIGN, TS))
    outputs, _ = simulate(single, reference, 9000)
    errors = np.array([reference(k) for k in range(9000)]) - outputs
    assert np.max(np.abs(errors[6000:])) / 80.0 > 1e-6
