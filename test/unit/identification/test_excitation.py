"""Tests of the excitation signals and their safety check."""

import math

import numpy as np
import pytest
from resonant_ctrl.identification import (
    check_safety, chirp, EXPERIMENTS, prbs, predict_joint_motion, steps)
from resonant_ctrl.motor import MotorPlant, PAPER_GEAR_RATIOS, PAPER_K, PAPER_T
from resonant_ctrl.sim import MotorModel

TS = 1e-3
NOMINAL = {'gains': [PAPER_K], 'time_constants': [PAPER_T]}


def test_registry_lists_the_three_signals():
    assert sorted(EXPERIMENTS) == ['chirp', 'prbs', 'steps']
    for name, builder in EXPERIMENTS.items():
        assert builder(1.0).name == name


def test_chirp_starts_at_zero_stays_in_amplitude_and_stops():
    signal = chirp([2.0, 0.0, 1.0], f0=0.5, f1=40.0, duration=4.0)
    t, u = signal.sample(TS, tail=0.1)
    assert u.shape == (4100, 3)
    assert u[0].tolist() == [0.0, 0.0, 0.0]
    assert np.max(np.abs(u[:, 0])) <= 2.0 and np.max(np.abs(u[:, 0])) > 1.99
    assert not np.any(u[:, 1])
    assert not np.any(u[t >= 4.0])
    assert signal(0.25).shape == (3,)
    # A log sweep: the instantaneous frequency at t is f0 (f1/f0)^(t/T).
    linear = chirp(1.0, f0=1.0, f1=3.0, duration=2.0, sweep='linear')
    assert linear(np.array([0.5]))[0, 0] == pytest.approx(math.sin(2 * math.pi * (0.5 + 0.125)))


def test_prbs_is_binary_seeded_balanced_and_holds():
    signal = prbs(1.5, hold=0.01, duration=5.11, order=9, seed=3)
    _, u = signal.sample(TS)
    levels = set(np.unique(u[:, 0]).tolist())
    assert levels == {-1.5, 1.5}
    # Every level is held a whole number of holds (10 samples) at least.
    changes = np.flatnonzero(np.diff(u[:, 0])) + 1
    runs = np.diff(np.concatenate(([0], changes, [u.shape[0]])))
    assert np.all(runs % 10 == 0) and runs.min() == 10
    # One period of the 9-bit sequence: 256 holds of one level, 255 of the other.
    assert abs(np.sum(u[:, 0])) == pytest.approx(1.5 * 10)
    again = prbs(1.5, hold=0.01, duration=5.11, order=9, seed=3).sample(TS)[1]
    other = prbs(1.5, hold=0.01, duration=5.11, order=9, seed=4).sample(TS)[1]
    assert np.array_equal(u, again) and not np.array_equal(u, other)


def test_steps_alternate_and_cancel():
    signal = steps(2.0, hold=0.05, rest=0.03, duration=0.32)
    _, u = signal.sample(TS)
    assert u[:50, 0].tolist() == [2.0] * 50
    assert u[50:80, 0].tolist() == [0.0] * 30
    assert u[80:130, 0].tolist() == [-2.0] * 50
    assert np.sum(u) == 0.0
    # On the linear model each cycle brings the joint back.
    q = predict_joint_motion(u[:, 0], PAPER_K, PAPER_T, 185.0, TS)
    assert abs(q[-1]) < 1e-12 * np.max(np.abs(q))


def test_prediction_is_the_motor_model():
    _, u = chirp(3.0, 0.5, 30.0, 1.0).sample(TS)
    motor = MotorModel(MotorPlant(gear_ratio=632.0))
    expected = []
    for value in u[:, 0]:
        expected.append(motor.joint_position)
        motor.step(value)
    expected.append(motor.joint_position)
    q = predict_joint_motion(u[:, 0], PAPER_K, PAPER_T, 632.0, TS)
    np.testing.assert_allclose(q[:-1], expected, rtol=0, atol=1e-13)
    assert q[-1] == pytest.approx(expected[-1] + PAPER_T * motor.joint_velocity)


def test_safety_accepts_a_safe_experiment_and_reports_the_excursion():
    signal = chirp(2.0, 0.5, 40.0, 4.0)
    report = check_safety(signal, 24.0, [(-0.5, 0.5)], gear_ratios=[185.0], **NOMINAL)
    low, high = report.excursions[0]
    # A sine sweep from phase 0 moves the joint one way first: K A / (pi f0 N) at most.
    bound = PAPER_K * 2.0 / (math.pi * 0.5 * 185.0)
    assert low >= -1e-3 and 0.5 * bound < high <= bound
    assert report.peak_voltages[0] == pytest.approx(2.0, rel=1e-3)


def test_safety_refuses_an_amplitude_above_the_voltage_limit():
    with pytest.raises(ValueError) as error:
        check_safety(prbs(30.0), 24.0, [(-10.0, 10.0)], gear_ratios=[185.0], **NOMINAL)
    message = str(error.value)
    assert 'prbs' in message and 'joint1' in message
    assert '30 V' in message and '24 V' in message


def test_safety_refuses_an_excursion_beyond_the_joint_limit():
    # 5 V for 0.5 s at joint 3 (N = 140): about 22.5 * 5 * 0.5 / 140 = 0.4 rad out.
    signal = steps(5.0, hold=0.5, rest=0.1, duration=1.2)
    with pytest.raises(ValueError) as error:
        check_safety(signal, 24.0, [(-0.2, 0.2)], gear_ratios=[PAPER_GEAR_RATIOS[2]],
                     **NOMINAL)
    message = str(error.value)
    assert 'steps' in message and 'joint1' in message
    assert 'predicted excursion [' in message and '0.40' in message
    assert 'joint limits [-0.2, 0.2] rad' in message


def test_bad_parameters_name_themselves():
    with pytest.raises(ValueError, match='chirp: sweep'):
        chirp(1.0, sweep='cubic')
    with pytest.raises(ValueError, match='prbs: order'):
        prbs(1.0, order=40)
    with pytest.raises(ValueError, match='steps: amplitude must be >= 0'):
        steps(-1.0)
