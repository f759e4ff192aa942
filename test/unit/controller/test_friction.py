"""The Coulomb friction feedforward: the bank, its parameters, re-tuning, the loop's inputs."""

import copy
import dataclasses
import math

import numpy as np
import pytest
from resonant_ctrl.config import load_run_config
from resonant_ctrl.config.files import ConfigError
from resonant_ctrl.controller.bank import BankSettings, ControllerBank, JointTuning
from resonant_ctrl.controller.friction import coulomb_voltages, feedforward, smooth_sign
from resonant_ctrl.controller.setpoints import SetpointBuffer
from resonant_ctrl.loop.inputs import Cycle, LockstepPairing
from resonant_ctrl.motor import MotorPlant, PAPER_GEAR_RATIOS, PAPER_K, PAPER_T
from resonant_ctrl.sim.motor import MotorBank
from resonant_ctrl.sim.rigid_body import RigidArmParameters
from support import ROOT

W0 = 1.297
TS = 1e-3
VC = (0.075, 0.05, 0.02)


def settings(friction=(0.0, 0.0, 0.0), width=0.002, lead=0.0, harmonics=1, limit=24.0):
    return BankSettings(
        tuple(JointTuning(MotorPlant(PAPER_K, PAPER_T, gear), 10 * PAPER_T, limit, vc)
              for gear, vc in zip(PAPER_GEAR_RATIOS, friction)),
        W0, TS, 'tustin_prewarp', 'back_calculation', harmonics, width, lead)


def reference(k):
    t = k * TS
    position = tuple(0.1 * j + 0.05 * math.sin(W0 * t + j) for j in range(3))
    velocity = tuple(0.05 * W0 * math.cos(W0 * t + j) for j in range(3))
    return position, velocity


def run(bank, steps, first=0, motors=None, velocities=True):
    if motors is None:
        motors = MotorBank.paper(TS, voltage_limit=24.0)
        motors.reset_joints(reference(0)[0])
    voltages = np.empty((steps, 3))
    for k in range(steps):
        setpoint, velocity = reference(first + k)
        voltages[k] = bank.update(setpoint, motors.measured_joint_positions,
                                  velocity if velocities else None)
        motors.step(voltages[k])
    return voltages, motors


def test_off_by_default_and_then_the_same_numbers_with_or_without_velocities():
    assert settings() == dataclasses.replace(settings(), friction_velocity=0.002)
    off = ControllerBank(settings())
    assert not off.friction
    with_v, _ = run(off, 800)
    without, _ = run(ControllerBank(settings()), 800, velocities=False)
    assert np.array_equal(with_v, without)  # bit-identical: the paper's numbers stay


def test_feedforward_is_the_estimate_times_the_smoothed_sign_added_before_the_limit():
    bank = ControllerBank(settings(VC, width=0.01))
    # Zero error and zero states: the output is the feedforward alone.
    out = bank.update((0.0,) * 3, (0.0,) * 3, (0.02, -0.005, 0.0))
    expected = [VC[0] * math.tanh(2.0), VC[1] * math.tanh(-0.5), 0.0]
    assert out == pytest.approx(expected, rel=1e-15)
    assert feedforward(VC, (0.02, -0.005, 0.0), 0.01) == pytest.approx(expected, rel=1e-15)
    assert smooth_sign(1.0, 1e-6) == 1.0 and smooth_sign(-1.0, 1e-6) == -1.0
    # The voltage limit applies to the sum: the anti-windup sees only what the limit cuts.
    limited = ControllerBank(settings((5.0, 0.0, 0.0), limit=3.0))
    assert limited.update((0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0))[0] == 3.0
    assert limited.controllers[0].saturated


def test_lead_takes_the_sign_of_the_velocity_ahead():
    bank = ControllerBank(settings(VC, width=1e-6, lead=0.01))
    bank.update((0.0,) * 3, (0.0,) * 3, (0.002, 0.002, 0.002))
    # Decelerating by 0.3 mrad/s per sample: 10 samples ahead the velocity is -1.3 mrad/s.
    bank.reset()
    bank.update((0.0,) * 3, (0.0,) * 3, (0.002, 0.002, 0.002))
    out = bank.update((0.0,) * 3, (0.0,) * 3, (0.0017, 0.0017, 0.0017))
    assert bank.feedforward == pytest.approx([-v for v in VC], rel=1e-12)
    assert list(out) != [0.0, 0.0, 0.0]


def test_coulomb_voltages_of_the_default_rigid_arm():
    body = RigidArmParameters()
    plants = [MotorPlant(PAPER_K, PAPER_T, gear) for gear in PAPER_GEAR_RATIOS]
    volts = coulomb_voltages(body.coulomb_friction, plants, body.rotor_inertia)
    # 4 mN m at each motor shaft over K J_m / T.
    assert volts == pytest.approx([4e-3 * PAPER_T / (PAPER_K * 1.34e-5)] * 3, rel=1e-12)
    with pytest.raises(ValueError, match='joint2: Coulomb friction must be finite and >= 0'):
        coulomb_voltages((0.1, -1.0, 0.1), plants, body.rotor_inertia)


def test_retuning_with_a_new_estimate_is_bumpless():
    bank = ControllerBank(settings(VC))
    _, motors = run(bank, 1500)
    old = copy.deepcopy(bank)
    new = bank.retuned(settings(tuple(2 * v for v in VC), harmonics=2))
    setpoint, velocity = reference(1500)
    expected = old.update(setpoint, motors.measured_joint_positions, velocity)
    got = new.update(setpoint, motors.measured_joint_positions, velocity)
    assert max(abs(v) for v in new.feedforward) > 0.01  # a changed feedforward to absorb
    assert list(got) == pytest.approx(list(expected), rel=0.0, abs=1e-12)
    assert 'update' not in vars(new)


@pytest.mark.parametrize('field, value, message', [
    ('friction_velocity', 0.0, 'friction_velocity must be finite and > 0 rad/s, got 0.0'),
    ('friction_lead', -0.1, 'friction_lead must be >= 0 and <= 1 s, got -0.1'),
])
def test_bank_rejects_bad_feedforward_settings(field, value, message):
    with pytest.raises(ValueError, match=message):
        ControllerBank(dataclasses.replace(settings(VC), **{field: value}))
    with pytest.raises(ValueError, match='joint1: friction_voltage must be finite and >= 0 V'):
        ControllerBank(settings((-1.0, 0.0, 0.0)))


def test_run_config_names_the_bad_friction_parameter():
    with pytest.raises(ConfigError, match=r'joint2\.friction_voltage = -0\.1 is invalid: must '
                                          r'be a finite number >= 0 and <= 1000 \[V\]'):
        load_run_config(ROOT / 'config' / 'tracking.yaml',
                        {'controller': {'joint2.friction_voltage': -0.1}})
    config = load_run_config(ROOT / 'config' / 'tracking.yaml',
                             {'controller': {'joint1.friction_voltage': 0.07,
                                             'friction_lead': 0.01}})
    settings_ = config.bank_settings()
    assert settings_.joints[0].friction_voltage == 0.07 and settings_.friction_lead == 0.01
    assert config.simulator.friction_voltages(config.plants) == pytest.approx(
        [4e-3 * PAPER_T / (PAPER_K * 1.34e-5)] * 3, rel=1e-12)


def test_the_setpoint_velocity_reaches_the_controller_in_both_modes():
    pairing = LockstepPairing(holding=False)
    assert pairing.add_setpoint(5, (1.0, 2.0, 3.0), (0.1, 0.2, 0.3)) is None
    assert pairing.add_state(5, (0.0, 0.0, 0.0)) == Cycle(5, (1.0, 2.0, 3.0), (0.0, 0.0, 0.0),
                                                          (0.1, 0.2, 0.3))
    assert pairing.velocities == {}
    buffer = SetpointBuffer()
    buffer.add(10, (0.0, 0.0, 0.0), (1.0, 2.0, 3.0))
    assert buffer.at(10) == (0.0, 0.0, 0.0) and buffer.velocity == (1.0, 2.0, 3.0)
    assert buffer.at(1_000_010) == pytest.approx((1e-3, 2e-3, 3e-3))
    assert buffer.velocity == (1.0, 2.0, 3.0)


def soft(shape='linear', widths=(0.0008, 0.0005, 0.0016), lead=0.0105, friction=VC):
    base = settings(friction, lead=lead)
    return dataclasses.replace(
        base, friction_shape=shape,
        joints=tuple(dataclasses.replace(j, friction_velocity=w)
                     for j, w in zip(base.joints, widths)))


def test_linear_shape_is_the_saturated_soft_friction_per_joint():
    bank = ControllerBank(soft(lead=0.0))
    out = bank.update((0.0,) * 3, (0.0,) * 3, (0.0004, -0.002, 0.0008))
    # Joint 1 at half its v_th, joint 2 beyond -v_th, joint 3 at half: sat(x), not tanh(x).
    assert list(out) == pytest.approx([VC[0] * 0.5, -VC[1], VC[2] * 0.5], rel=1e-12)
    assert feedforward(VC, (0.0004, -0.002, 0.0008), (0.0008, 0.0005, 0.0016),
                       'linear') == pytest.approx(list(out), rel=1e-15)
    # A joint width of 0 takes the shared friction_velocity.
    shared = ControllerBank(soft(widths=(0.0, 0.0005, 0.0016), lead=0.0))
    assert shared.update((0.0,) * 3, (0.0,) * 3, (0.001, 0.0, 0.0))[0] == pytest.approx(
        VC[0] * 0.5, rel=1e-12)
    # The default shape is still tanh, bit for bit.
    assert settings().friction_shape == 'tanh'


def test_soft_friction_parameters_are_mujocos_constraint():
    from resonant_ctrl.controller.friction import soft_friction_parameters
    lead, widths = soft_friction_parameters((0.74, 2.528), (1.0, 0.2))
    b = 2.0 / (0.95 * 0.02)
    assert lead == pytest.approx(1.0 / b, rel=1e-15) and lead == pytest.approx(0.0095)
    assert widths == pytest.approx((0.74 * (0.1 / 0.9) * 1.0 / b, 2.528 * (0.1 / 0.9) * 0.2 / b),
                                   rel=1e-14)


def test_retuning_to_the_soft_shape_is_bumpless():
    bank = ControllerBank(settings(VC, width=0.002, lead=0.01))
    _, motors = run(bank, 1500)
    run(bank, 1, first=1500, motors=motors)
    old = copy.deepcopy(bank)
    new = bank.retuned(soft(widths=(0.01, 0.02, 0.03)))
    setpoint, velocity = reference(1501)
    old.update(setpoint, motors.measured_joint_positions, velocity)
    got = new.update(setpoint, motors.measured_joint_positions, velocity)
    # The output at the switch is the old bank's feedback plus its feedforward as the handover
    # computes it (the old shape and widths): the new shape's step went into the lag state.
    old_ff = feedforward(VC, velocity, 0.002, 'tanh')
    feedback = [u - f for u, f in zip(old.output, old.feedforward)]
    assert list(got) == pytest.approx([fb + f for fb, f in zip(feedback, old_ff)], abs=1e-12)


def test_bad_shape_and_joint_width_are_refused():
    with pytest.raises(ValueError, match='friction shape must be one of'):
        ControllerBank(soft(shape='cubic'))
    with pytest.raises(ValueError, match='joint2: friction_velocity must be finite and >= 0'):
        ControllerBank(soft(widths=(0.0, -1.0, 0.0)))
    config = load_run_config(ROOT / 'config' / 'tracking.yaml',
                             {'controller': {'friction_shape': 'linear',
                                             'joint3.friction_velocity': 0.0016}})
    assert config.bank_settings().friction_shape == 'linear'
    assert config.bank_settings().joints[2].friction_velocity == 0.0016
    with pytest.raises(ConfigError, match='friction_shape'):
        load_run_config(ROOT / 'config' / 'tracking.yaml',
                        {'controller': {'friction_shape': 'cubic'}})
