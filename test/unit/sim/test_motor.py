"""Tests of the sampled DC-motor-behind-a-gear model."""

import dataclasses
from decimal import Decimal, localcontext
import math

import numpy as np
import pytest
from resonant_ctrl.motor import MotorPlant, PAPER_GEAR_RATIOS, PAPER_K, PAPER_T
from resonant_ctrl.sim import (
    MotorBank,
    MotorModel,
    zoh_coefficients,
)
from scipy.linalg import expm
from scipy.signal import cont2discrete, dlsim

K = PAPER_K
T = PAPER_T


def exact_step_response(k: int, ts: float) -> float:
    """K (t - T (1 - exp(-t/T))) at t = k ts for a 1 V step, in 40-digit decimal arithmetic."""
    with localcontext() as context:
        context.prec = 40
        t = Decimal(k) * Decimal(ts)
        tau = Decimal(T)
        return float(Decimal(K) * (t - tau * (1 - (-t / tau).exp())))


def continuous_model():
    """State space of K / (s (T s + 1)) on (theta, omega)."""
    a = np.array([[0.0, 1.0], [0.0, -1.0 / T]])
    b = np.array([[0.0], [K / T]])
    c = np.array([[1.0, 0.0]])
    d = np.array([[0.0]])
    return a, b, c, d


def run(model: MotorModel, voltages) -> np.ndarray:
    """Motor angles after each step."""
    angles = []
    for voltage in voltages:
        model.step(voltage)
        angles.append(model.motor_angle)
    return np.asarray(angles)


def test_step_response_equals_the_continuous_response_at_the_samples():
    """A 1 V step sampled by ZOH is the exact continuous response at t = k ts."""
    ts = 1e-3
    model = MotorModel(MotorPlant(gear_ratio=185.0), ts=ts)
    worst = 0.0
    for k in range(1, 3001):
        model.step(1.0)
        expected = exact_step_response(k, ts)
        worst = max(worst, abs(model.motor_angle - expected) / expected)
    assert worst < 1e-12
    assert model.joint_position == pytest.approx(model.motor_angle / 185.0, rel=1e-15)
    # After 3 s (530 T) the speed has settled at K u.
    assert model.motor_speed == pytest.approx(K, rel=1e-12)
    assert model.joint_velocity == pytest.approx(K / 185.0, rel=1e-12)
    assert model.time == pytest.approx(3.0)
    assert model.steps == 3000


def test_free_response_from_an_initial_state():
    """With u = 0 the speed decays as exp(-t/T) and the angle coasts T omega0 further."""
    model = MotorModel(ts=2e-3)
    model.reset(theta0=1.5, omega0=-40.0)
    for _ in range(10):
        model.step(0.0)
    t = 10 * 2e-3
    assert model.motor_speed == pytest.approx(-40.0 * math.exp(-t / T), rel=1e-13)
    assert model.motor_angle == pytest.approx(1.5 - 40.0 * T * (1 - math.exp(-t / T)),
                                              rel=1e-13)


@pytest.mark.parametrize('ts', [1e-5, 1e-3, 4e-3, 0.05])
def test_zoh_coefficients_match_the_matrix_exponential(ts):
    """Closed-form Ad, Bd equal expm of the augmented continuous matrix (short and long ts)."""
    a, b, _, _ = continuous_model()
    augmented = np.zeros((3, 3))
    augmented[:2, :2] = a * ts
    augmented[:2, 2:] = b * ts
    exponential = expm(augmented)
    a12, a22, b1, b2 = zoh_coefficients(K, T, ts)
    np.testing.assert_allclose([a12, a22, b1, b2],
                               [exponential[0, 1], exponential[1, 1], exponential[0, 2],
                                exponential[1, 2]], rtol=1e-12)
    ad, bd = MotorModel(ts=ts).discrete_matrices
    np.testing.assert_allclose(ad, exponential[:2, :2], rtol=1e-12, atol=1e-300)
    np.testing.assert_allclose(bd, exponential[:2, 2:], rtol=1e-12)


@pytest.mark.parametrize('name', ['ramp', 'sine'])
def test_ramp_and_sine_match_scipy_cont2discrete(name):
    """Arbitrary held inputs give the same trajectory as scipy's ZOH model through dlsim."""
    ts = 1e-3
    times = np.arange(2000) * ts
    if name == 'ramp':
        voltages = 3.0 * times
    else:
        voltages = 5.0 * np.sin(2 * math.pi * 1.3 * times) + 0.5
    ad, bd, cd, dd, _ = cont2discrete(continuous_model(), ts, method='zoh')
    _, expected, _ = dlsim((ad, bd, cd, dd, ts), voltages[:, None], t=times)
    model = MotorModel(ts=ts)
    angles = run(model, voltages)
    # dlsim reports y[k] before applying u[k]; the model reports theta after the step.
    np.testing.assert_allclose(angles[:-1], expected[1:, 0], rtol=1e-10,
                               atol=1e-12 * np.abs(expected).max())


def test_voltage_is_clipped_to_the_limit():
    """Beyond +-voltage_limit the motor sees the limit, within it the input itself."""
    limited = MotorModel(voltage_limit=24.0)
    reference = MotorModel()
    for voltage, seen in ((100.0, 24.0), (-1e9, -24.0), (12.0, 12.0), (math.inf, 24.0)):
        limited.step(voltage)
        reference.step(seen)
        assert limited.voltage == seen
        assert limited.motor_angle == reference.motor_angle
        assert limited.motor_speed == reference.motor_speed


def test_non_finite_voltage_that_cannot_be_clipped_is_rejected():
    """Reject NaN always, and infinity without a finite limit, instead of poisoning the state."""
    model = MotorModel()
    with pytest.raises(ValueError, match='voltage must be finite'):
        model.step(float('nan'))
    with pytest.raises(ValueError, match='voltage must be finite'):
        model.step(-math.inf)
    with pytest.raises(ValueError, match='voltage must be finite'):
        MotorModel(voltage_limit=24.0).step(float('nan'))
    assert model.motor_angle == 0.0


def test_encoder_quantises_to_whole_counts():
    """The measured angle is a whole number of counts, within half a count of the truth."""
    counts = 1000
    count_angle = 2 * math.pi / counts
    model = MotorModel(MotorPlant(gear_ratio=4.0), encoder_counts_per_rev=counts)
    assert model.count_angle == pytest.approx(count_angle)
    measured, true = [], []
    for _ in range(400):
        model.step(0.05)
        measured.append(model.measured_motor_angle)
        true.append(model.motor_angle)
    measured = np.asarray(measured)
    in_counts = measured / count_angle
    np.testing.assert_allclose(in_counts, np.round(in_counts), rtol=0, atol=1e-9)
    assert np.abs(measured - np.asarray(true)).max() <= 0.5 * count_angle * (1 + 1e-12)
    # A slow ramp steps through consecutive counts, one count at a time.
    increments = np.diff(measured)
    assert set(np.round(increments / count_angle).astype(int)) == {0, 1}
    assert np.ptp(measured) > 5 * count_angle
    assert model.measured_joint_position == pytest.approx(measured[-1] / 4.0)


def test_noise_is_seeded_reproducible_and_has_the_requested_spread():
    """Same seed, same sequence (also after reset); other seed, other sequence."""
    def measurements(model, count=5000):
        values = []
        for _ in range(count):
            model.step(0.0)
            values.append(model.measured_motor_angle - model.motor_angle)
        return np.asarray(values)

    first = measurements(MotorModel(noise_std=1e-3, seed=7))
    again = measurements(MotorModel(noise_std=1e-3, seed=7))
    other = measurements(MotorModel(noise_std=1e-3, seed=8))
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first, other)
    assert np.std(first) == pytest.approx(1e-3, rel=0.05)
    assert abs(np.mean(first)) < 4 * 1e-3 / math.sqrt(first.size)

    model = MotorModel(noise_std=1e-3, seed=7)
    measurements(model, 100)
    model.reset()
    np.testing.assert_array_equal(measurements(model), first)
    assert model.measured_motor_angle == model.measured_motor_angle


def test_noise_free_measurement_is_the_true_angle():
    """Without noise or encoder the measurement is exact."""
    model = MotorModel(MotorPlant(gear_ratio=632.0))
    model.reset_joint(position=0.25, velocity=-0.1)
    assert model.motor_angle == pytest.approx(0.25 * 632.0)
    assert model.motor_speed == pytest.approx(-0.1 * 632.0)
    model.step(2.0)
    assert model.measured_motor_angle == model.motor_angle
    assert model.measured_joint_position == model.joint_position


def test_paper_bank_drives_three_joints_through_their_gears():
    """Each joint is its own motor behind its gear ratio; lengths are checked."""
    bank = MotorBank.paper(voltage_limit=24.0)
    assert tuple(motor.plant for motor in bank.motors) == tuple(
        MotorPlant(PAPER_K, PAPER_T, ratio) for ratio in PAPER_GEAR_RATIOS)
    assert bank.ts == 1e-3
    bank.reset_joints(positions=(0.1, -0.2, 0.3))
    single = [MotorModel(MotorPlant(gear_ratio=ratio), voltage_limit=24.0)
              for ratio in PAPER_GEAR_RATIOS]
    for motor, position in zip(single, (0.1, -0.2, 0.3)):
        motor.reset_joint(position)
    for k in range(50):
        voltages = (1.0, -30.0, 0.01 * k)
        bank.step(voltages)
        for motor, voltage in zip(single, voltages):
            motor.step(voltage)
    assert bank.joint_positions == tuple(motor.joint_position for motor in single)
    assert bank.joint_velocities == tuple(motor.joint_velocity for motor in single)
    assert bank.measured_joint_positions == bank.joint_positions
    assert bank.voltages == (1.0, -24.0, 0.49)
    with pytest.raises(ValueError, match='3 entries'):
        bank.step((1.0, 2.0))
    with pytest.raises(ValueError, match='3 entries'):
        bank.reset_joints(positions=(0.0,))
    with pytest.raises(ValueError, match='share one ts'):
        MotorBank([MotorModel(ts=1e-3), MotorModel(ts=2e-3)])


def test_bank_noise_differs_between_joints():
    """Each joint draws its own noise stream (seed + joint index)."""
    bank = MotorBank.paper(noise_std=1e-3, seed=3)
    bank.step((0.0, 0.0, 0.0))
    noise = [motor.measured_motor_angle - motor.motor_angle for motor in bank.motors]
    assert len(set(noise)) == 3
    assert [motor.seed for motor in bank.motors] == [3, 4, 5]


@pytest.mark.parametrize('kwargs, field_name', [
    ({'plant': 22.515}, 'plant'),
    ({'ts': 0.0}, 'ts'),
    ({'ts': -1e-3}, 'ts'),
    ({'ts': math.inf}, 'ts'),
    ({'voltage_limit': 0.0}, 'voltage_limit'),
    ({'voltage_limit': -24.0}, 'voltage_limit'),
    ({'voltage_limit': float('nan')}, 'voltage_limit'),
    ({'encoder_counts_per_rev': 0}, 'encoder_counts_per_rev'),
    ({'encoder_counts_per_rev': 1024.5}, 'encoder_counts_per_rev'),
    ({'encoder_counts_per_rev': True}, 'encoder_counts_per_rev'),
    ({'noise_std': -1e-3}, 'noise_std'),
    ({'noise_std': math.inf}, 'noise_std'),
    ({'seed': -1}, 'seed'),
    ({'seed': 1.5}, 'seed'),
])
def test_invalid_parameters_are_rejected_with_the_field_and_range(kwargs, field_name):
    """Each bad parameter raises ValueError that starts with its name and states the range."""
    # K, T and N are the plant's: test/unit/test_motor.py.
    with pytest.raises(ValueError) as info:
        MotorModel(**kwargs)
    message = str(info.value)
    assert message.startswith(field_name + ' must be')
    assert 'got' in message


def test_reset_rejects_non_finite_state_and_parameters_are_frozen():
    """The state can only be set to finite values; parameters cannot be reassigned."""
    model = MotorModel()
    with pytest.raises(ValueError, match='theta0'):
        model.reset(theta0=math.inf)
    with pytest.raises(ValueError, match='omega0'):
        model.reset(omega0=float('nan'))
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.plant = MotorPlant(K=1.0)
