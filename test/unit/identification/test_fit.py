"""Tests of the motor identification on records of the package's own motor model."""

import math

import numpy as np
import pytest
from resonant_ctrl.config.factories import plants_from
from resonant_ctrl.controller import design_resonant, discretize
from resonant_ctrl.identification import (
    chirp, identify_joint, identify_joints, merged_settings, shared_settings, simulate_joint,
    simulate_soft_joint, steps)
from resonant_ctrl.identification.coupling import chain_regressors
from resonant_ctrl.motor import MotorPlant, PAPER_GEAR_RATIOS, PAPER_K, PAPER_T
from resonant_ctrl.params import CONTROLLER
from resonant_ctrl.sim import MotorBank, MotorModel

K = PAPER_K
T = PAPER_T
COUNTS = 65536
#: Coulomb friction of each joint [V]: the rigid arm's default (0.0748 V) and two others.
FRICTION = (0.0748, 0.2, 0.04)


def resolution(ratio):
    """Return one count of the 65536-count motor encoder at the joint [rad]."""
    return 2.0 * math.pi / (COUNTS * ratio)


def paper_records(recorder, signal):
    """Return ``(t, u, q)`` of the paper's three drives, no friction, under ``signal``."""
    records = [recorder(signal, motor) for motor in MotorBank.paper().motors]
    return (records[0][0], np.column_stack([r[1] for r in records]),
            np.column_stack([r[2] for r in records]))


def test_linear_plant_is_recovered_exactly(recorder):
    # (a) The paper's three drives, no friction, ideal sensor, driven by a chirp.
    t, u, q = paper_records(recorder, chirp(2.0, f0=0.5, f1=40.0, duration=3.0))
    results = identify_joints(t, u, q, PAPER_GEAR_RATIOS, friction='none')
    for result in results:
        assert result.value('K') == pytest.approx(K, rel=1e-3)
        assert result.value('T') == pytest.approx(T, rel=1e-3)
        # Measured: 1e-13 relative (the exact model of the data); 1e-9 leaves headroom.
        assert abs(result.value('K') / K - 1) < 1e-9
        assert abs(result.value('T') / T - 1) < 1e-9
        assert result.residual_rms < 1e-12
        assert result.not_identified == {}


def test_quantised_record_with_friction_is_recovered_within_its_interval(recorder):
    # (b) 65536 counts/rev on each motor, Coulomb friction, alternating steps with rests
    # (the joint reverses, stops against its friction and sticks between the steps).
    signal = steps(2.0, hold=0.05, rest=0.05, duration=3.0)
    for ratio, friction in zip(PAPER_GEAR_RATIOS, FRICTION):
        motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)
        t, u, q = recorder(signal, motor, friction_voltage=friction, substeps=10)
        result = identify_joint(t, u, q, ratio, resolution=resolution(ratio))
        assert result.not_identified == {}
        truth = {'K': K, 'T': T, 'friction_voltage': friction}
        limits = {'K': 0.01, 'T': 0.01, 'friction_voltage': 0.05}
        for name, value in truth.items():
            estimate = result.estimates[name]
            assert abs(estimate.value / value - 1) < limits[name], (ratio, name)
            assert estimate.contains(value), (ratio, name, estimate, value)
            # The intervals are informative: narrower than the targets.
            assert estimate.relative_half_width < limits[name]
        # The residual is the encoder's rounding (one count / sqrt(12)), no more.
        assert result.residual_rms < 1.2 * resolution(ratio) / math.sqrt(12.0)


def test_chirp_with_friction_meets_the_targets(recorder):
    # A sweep reverses inside samples, where the record's time-stepping friction is off by
    # up to one substep: the errors measured are -2.4e-4 (K), -3.5e-4 (T), -3.7e-3 (friction),
    # each inside its interval (half-widths 4.1e-4, 6.1e-4, 6.5e-3).
    ratio = PAPER_GEAR_RATIOS[0]
    motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)
    t, u, q = recorder(chirp(2.0, f0=0.5, f1=40.0, duration=3.0), motor,
                       friction_voltage=FRICTION[0], substeps=10)
    result = identify_joint(t, u, q, ratio, resolution=resolution(ratio))
    assert result.value('K') == pytest.approx(K, rel=0.01)
    assert result.value('T') == pytest.approx(T, rel=0.01)
    assert result.value('friction_voltage') == pytest.approx(FRICTION[0], rel=0.05)


def test_no_motion_is_not_identifiable(recorder):
    # (c) Zero voltage: the joint does not move.
    ratio = PAPER_GEAR_RATIOS[1]
    t = np.arange(2000) * 1e-3
    q = np.zeros(t.size)
    result = identify_joint(t, np.zeros(t.size), q, ratio, joint='joint2',
                            resolution=resolution(ratio))
    assert result.estimates == {}
    assert set(result.not_identified) == {'K', 'T', 'friction_voltage'}
    assert 'hardly moved' in result.not_identified['K']
    assert result.settings() == {}
    with pytest.raises(KeyError, match='joint2.K was not identified: the joint hardly moved'):
        result.value('K')


def test_tiny_constant_voltage_is_not_identifiable(recorder):
    # (c) 0.05 V against 0.0748 V of friction: the joint sticks; without friction it creeps
    # at a constant voltage, which cannot separate K from T.
    ratio = PAPER_GEAR_RATIOS[0]
    t = np.arange(2000) * 1e-3
    u = np.full(t.size, 0.05)
    motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)

    class Constant:
        def sample(self, ts, tail):
            return t, u[:, None]

    _, _, q = recorder(Constant(), motor, friction_voltage=FRICTION[0], substeps=5)
    stuck = identify_joint(t, u, q, ratio, resolution=resolution(ratio))
    assert stuck.estimates == {} and 'hardly moved' in stuck.not_identified['T']
    motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)
    _, _, q = recorder(Constant(), motor)
    creeping = identify_joint(t, u, q, ratio, resolution=resolution(ratio))
    assert creeping.estimates == {}
    assert 'voltage is constant (0.05 V)' in creeping.not_identified['T']


def test_no_velocity_reversal_leaves_friction_unidentified(recorder):
    # Positive steps only: the joint never reverses, so Coulomb friction is a constant
    # voltage; it is fitted as a load offset and K, T stay exact to the encoder.
    ratio = PAPER_GEAR_RATIOS[2]
    motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)
    signal = steps(2.0, hold=0.05, rest=0.05, duration=2.0)
    t, u, q = recorder(signal, motor)
    u_one_way = np.abs(u) + 0.5
    motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)
    q = simulate_joint(u_one_way - FRICTION[2], K, T, ratio, 1e-3)
    counts = np.round(q * ratio / motor.count_angle) * motor.count_angle / ratio
    result = identify_joint(t, u_one_way, counts, ratio, resolution=resolution(ratio))
    assert 'reversal' in result.not_identified['friction_voltage']
    assert result.value('K') == pytest.approx(K, rel=1e-3)
    assert result.value('T') == pytest.approx(T, rel=1e-3)
    assert result.value('load_offset') == pytest.approx(FRICTION[2], rel=0.01)
    assert 'joint1.friction_voltage' not in result.settings()


def test_gravity_needs_a_range_of_angles(recorder):
    ratio = PAPER_GEAR_RATIOS[1]
    motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)
    t, u, q = recorder(steps(2.0, 0.05, 0.05, 2.0), motor)
    result = identify_joint(t, u, q, ratio, friction='none', load='gravity',
                            resolution=resolution(ratio))
    assert 'cannot be told from a constant' in result.not_identified['load_cos']
    assert 'load_sin' in result.not_identified
    # The constant is still fitted (and, as there is none, found zero).
    assert abs(result.value('load_offset')) < 1e-4
    assert result.value('K') == pytest.approx(K, rel=1e-3)


def test_gravity_load_is_identified_over_a_wide_swing():
    # Joint 3 swinging over ~1.5 rad against a load 0.3 cos q + 0.1 sin q + 0.05 [V].
    ratio = PAPER_GEAR_RATIOS[2]
    _, u = steps(4.0, hold=0.6, rest=0.2, duration=3.2).sample(1e-3, tail=0.2)
    t = np.arange(u.shape[0]) * 1e-3
    load = (0.05, 0.3, 0.1)
    q = simulate_joint(u[:, 0], K, T, ratio, 1e-3, 0.1, load, position=-0.7)
    result = identify_joint(t, u[:, 0], q, ratio, load='gravity')
    for name, value in zip(('load_offset', 'load_cos', 'load_sin'), load):
        assert result.value(name) == pytest.approx(value, rel=1e-6)
    assert result.value('friction_voltage') == pytest.approx(0.1, rel=1e-6)


def test_settings_round_trip_into_the_design(recorder):
    # (e) The identified settings build the same controllers as the true values.
    signal = steps(2.0, hold=0.05, rest=0.05, duration=3.0)
    results = []
    for index, (ratio, friction) in enumerate(zip(PAPER_GEAR_RATIOS, FRICTION)):
        motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)
        t, u, q = recorder(signal, motor, friction_voltage=friction, substeps=10)
        results.append(identify_joint(t, u, q, ratio, joint=f'joint{index + 1}',
                                      resolution=resolution(ratio)))
    settings = merged_settings(results)
    specs = {spec.name: spec for spec in CONTROLLER}
    assert len(settings) == 9
    for name, value in settings.items():
        assert specs[name].validate(value) == value          # in range, right type
    values = {spec.name: spec.default for spec in CONTROLLER}
    values.update(settings)
    lam = 10.0 * T
    omega0 = 1.295
    for plant, truth in zip(plants_from(values), plants_from(
            {spec.name: spec.default for spec in CONTROLLER})):
        assert plant.gear_ratio == truth.gear_ratio
        identified = design_resonant(plant, lam, omega0)
        exact = design_resonant(truth, lam, omega0)
        np.testing.assert_allclose(identified.num, exact.num, rtol=1e-3)
        np.testing.assert_allclose(identified.den, exact.den, rtol=1e-3)
        assert identified.lag_pole == pytest.approx(exact.lag_pole, rel=1e-3)
        # The discrete controllers (parallel sections) agree across the band.
        z = np.exp(1j * np.array([0.3, 3.0, 30.0, 300.0, 3000.0]) * 1e-3)
        responses = [sum(section.evaluate(z) for section in discretize(d, ts=1e-3).sections)
                     for d in (identified, exact)]
        np.testing.assert_allclose(responses[0], responses[1], rtol=1e-3)
    for index, friction in enumerate(FRICTION):
        identified = settings[f'joint{index + 1}.friction_voltage']
        assert identified == pytest.approx(friction, rel=0.05)


def test_bad_records_are_refused():
    t = np.arange(100) * 1e-3
    with pytest.raises(ValueError, match='same length'):
        identify_joint(t, np.zeros(99), np.zeros(100), 185.0)
    uneven = t.copy()
    uneven[50:] += 5e-4
    with pytest.raises(ValueError, match='uniform'):
        identify_joint(uneven, np.zeros(100), np.zeros(100), 185.0)
    with pytest.raises(ValueError, match='load must be one of'):
        identify_joint(t, np.zeros(100), np.zeros(100), 185.0, load='spring')


def test_soft_friction_shape_is_recovered_from_slow_reversals():
    # A soft friction V_c sat((qdot + lead qddot) / v_th), as MuJoCo's frictionloss: slow
    # reversals (a 0.5 Hz sine) pass its linear range over ~10 ms, a chirp excites K and T;
    # 65536 counts/rev. The Coulomb model with sticking cannot follow the early sign change.
    ratio, ts = PAPER_GEAR_RATIOS[1], 1e-3
    t = np.arange(4000) * ts
    u = 1.0 * np.sin(2 * np.pi * 0.5 * t) + chirp(0.5, f0=1.0, f1=30.0, duration=4.0)(t)[:, 0]
    truth = {'K': K, 'T': T, 'friction_voltage': 0.0748, 'friction_lead': 0.0095,
             'friction_velocity': 5e-4}
    q = simulate_soft_joint(u, K, T, ratio, ts, truth['friction_voltage'],
                            truth['friction_lead'], truth['friction_velocity'])
    count = resolution(ratio)
    q = np.round(q / count) * count
    soft = identify_joint(t, u, q, ratio, friction='soft', resolution=count)
    # Measured: all within 6e-4 of the truth (v_th), the rest within 2e-4.
    limits = {'K': 1e-3, 'T': 1e-3, 'friction_voltage': 1e-3, 'friction_lead': 1e-2,
              'friction_velocity': 2e-2}
    for name, value in truth.items():
        assert abs(soft.value(name) / value - 1) < limits[name], (name, soft.estimates[name])
        assert soft.estimates[name].contains(value), (name, soft.estimates[name])
    coulomb = identify_joint(t, u, q, ratio, friction='coulomb', resolution=count)
    assert soft.residual_rms < 0.5 * coulomb.residual_rms
    assert soft.settings()['joint1.friction_velocity'] == soft.value('friction_velocity')
    shared = shared_settings([soft])
    assert shared == {'friction_shape': 'linear',
                      'friction_lead': pytest.approx(soft.value('friction_lead') + ts)}
    assert shared_settings([coulomb]) == {}


def test_chain_regressors_follow_the_serial_structure():
    n, ts = 200, 1e-3
    q = np.column_stack([np.sin(np.arange(n) * ts * k) for k in (1.0, 2.0, 3.0)])
    counts = [len(chain_regressors(q, ts, j)) for j in range(3)]
    # Other joints' accelerations (2), velocity products (6), own inertia over the distal
    # angles: 16 for the base joint (q2, q3), 4 for the second (q3), none for the last.
    assert counts == [24, 12, 8]
    assert [len(chain_regressors(q, ts, j, extended=True)) for j in range(3)] == [32, 30, 26]
    assert 'd/dt(cos(2q2 + q3) qd1)' in chain_regressors(q, ts, 0)
    with pytest.raises(ValueError, match='joint must be in 0..2'):
        chain_regressors(q, ts, 3)


def test_friction_model_names_the_choices():
    t = np.arange(100) * 1e-3
    with pytest.raises(ValueError, match='friction must be one of'):
        identify_joint(t, np.sin(t), np.cos(t), 100.0, friction='viscous')


def test_the_spectral_bartlett_sum_is_the_sum_over_lags():
    from resonant_ctrl.identification.fit import _bartlett_sum
    rng = np.random.default_rng(3)
    for n, lags in ((400, 1), (401, 37), (64, 16)):
        scores = rng.standard_normal((n, 4)) + np.linspace(0.0, 2.0, n)[:, None]
        direct = scores.T @ scores
        for lag in range(1, lags + 1):
            cross = scores[:-lag].T @ scores[lag:]
            direct += (1.0 - lag / (lags + 1.0)) * (cross + cross.T)
        np.testing.assert_allclose(_bartlett_sum(scores, lags), direct, rtol=1e-12,
                                   atol=1e-12 * np.max(np.abs(direct)))


def test_fits_on_worker_processes_equal_the_fits_in_this_process(recorder):
    # With the coupling inputs both sets are fitted per joint: six fits on two workers.
    t, u, q = paper_records(recorder, chirp(2.0, f0=0.5, f1=20.0, duration=1.0))
    here = identify_joints(t, u, q, PAPER_GEAR_RATIOS, friction='none', coupling=True)
    workers = identify_joints(t, u, q, PAPER_GEAR_RATIOS, friction='none', coupling=True,
                              jobs=2)
    assert [r.joint for r in workers] == ['joint1', 'joint2', 'joint3']
    for a, b in zip(here, workers):
        assert a.estimates == b.estimates and a.notes == b.notes
        assert a.residual_rms == b.residual_rms
    for jobs in (0, 1.5, True):
        with pytest.raises(ValueError, match='jobs must be an integer >= 1'):
            identify_joints(t, u, q, PAPER_GEAR_RATIOS, friction='none', jobs=jobs)


class _Given:
    """An excitation of given samples (the voltage that actually drives the motor)."""

    def __init__(self, t, voltage):
        self.t, self.voltage = t, voltage

    def sample(self, ts, tail=0.0):
        return self.t, self.voltage[:, None]


def test_the_coupling_inputs_give_one_optimum_in_any_order(recorder):
    # The arm's coupling inputs (chain_regressors, extended) of a motion where the three
    # joints move alike are nearly or exactly collinear. The fit must find one optimum
    # whatever their order: otherwise rounding decides the answer (the MuJoCo arm's record
    # gave load terms 35 % apart with 1 and 2 OpenBLAS threads). Measured: the orders agree
    # to 5e-5 of the interval half-widths (7e-3 to 2.5e-2 before the orthonormal basis).
    t, _, q = paper_records(recorder, chirp(2.0, f0=0.3, f1=10.0, duration=3.0))
    j, ratio, friction = 1, PAPER_GEAR_RATIOS[1], FRICTION[0]
    inputs = chain_regressors(q, 1e-3, j, extended=True)
    rng = np.random.default_rng(1)
    truth = {name: 0.05 * rng.normal() / (np.std(row) + 1e-12) for name, row in inputs.items()}
    _, v = steps(2.0, hold=0.05, rest=0.05, duration=3.0).sample(1e-3, tail=0.2)
    n = min(t.size, v.shape[0])
    t, u = t[:n], v[:n, 0]
    inputs = {name: np.asarray(row)[:n] for name, row in inputs.items()}
    driving = u - sum(truth[name] * row for name, row in inputs.items())
    motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)
    t, _, q = recorder(_Given(t, driving), motor, friction_voltage=friction, substeps=10)
    names = list(inputs)
    results = [identify_joint(t, u, q, ratio, resolution=resolution(ratio), load='gravity',
                              coupling={name: inputs[name] for name in order})
               for order in (names, names[::-1])]
    first, other = results
    assert first.value('K') == pytest.approx(K, rel=1e-3)
    assert first.value('T') == pytest.approx(T, rel=1e-3)
    assert first.value('friction_voltage') == pytest.approx(friction, rel=1e-3)
    # The span of the inputs is what the record determines: the correction, not each term.
    correction = sum(first.value('coupling.' + name) * row for name, row in inputs.items())
    expected = sum(truth[name] * row for name, row in inputs.items())
    assert np.max(np.abs(correction - expected)) < 0.01 * np.max(np.abs(expected))
    assert first.not_identified.keys() == other.not_identified.keys()
    for name, estimate in first.estimates.items():
        half = estimate.high - estimate.value
        assert abs(other.value(name) - estimate.value) < 1e-3 * half, name


def test_a_record_that_starts_stuck_is_identified(recorder):
    # The joint rests against its friction over the first samples: the speed it started
    # with leaves no trace in the record. That nuisance parameter is left out; it once made
    # the information matrix singular and every quantity "not identified" (a realtime
    # record whose longest stretch began at rest).
    ratio, friction = PAPER_GEAR_RATIOS[0], FRICTION[0]
    t, v = steps(2.0, hold=0.05, rest=0.05, duration=2.0).sample(1e-3, tail=0.2)
    voltage = np.concatenate((np.full(50, 1e-3), v[:, 0]))  # below the friction: at rest
    t = np.arange(voltage.size) * 1e-3
    motor = MotorModel(MotorPlant(gear_ratio=ratio), encoder_counts_per_rev=COUNTS)
    motor.reset(1.18 * ratio, 0.0)  # that record's angle: a small speed is below its rounding
    t, u, q = recorder(_Given(t, voltage), motor, friction_voltage=friction, substeps=10)
    result = identify_joint(t, u, q, ratio, resolution=resolution(ratio))
    assert result.not_identified == {}
    assert result.value('K') == pytest.approx(K, rel=0.01)
    assert result.value('T') == pytest.approx(T, rel=0.01)
    assert any('does not depend on the initial speed' in note for note in result.notes)
