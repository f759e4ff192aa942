"""The controller option ``harmonics``: bank, re-tuning, params (simulate: ``test/ros/``)."""

import copy
import dataclasses
import math

import numpy as np
import pytest
from resonant_ctrl.config import bank_settings, load_run_config
from resonant_ctrl.config.record import design_figures
from resonant_ctrl.controller.bank import BankSettings, ControllerBank, JointTuning
from resonant_ctrl.motor import MotorPlant, PAPER_GEAR_RATIOS, PAPER_K, PAPER_T
from resonant_ctrl.params import CONTROLLER, defaults, spec_table
from support import ROOT
from support.loops import close_loop

W0 = 1.297
TS = 1e-3


def settings(harmonics=1, lam=10 * PAPER_T):
    return BankSettings(
        tuple(JointTuning(MotorPlant(PAPER_K, PAPER_T, gear), lam, 24.0)
              for gear in PAPER_GEAR_RATIOS),
        W0, TS, 'tustin_prewarp', 'back_calculation', harmonics)


def reference(k):
    """Joint setpoints [rad]: an offset, the fundamental and a second harmonic."""
    t = k * TS
    return tuple(0.1 * j + 0.05 * math.sin(W0 * t + j) + 0.02 * math.cos(2 * W0 * t - j)
                 for j in range(3))


def run(bank, steps, first=0, motors=None):
    """Close the loop of ``bank`` on :func:`reference`; return errors, voltages and motors."""
    return close_loop(bank, reference, steps, first, motors, TS)


def test_bank_with_two_harmonics_tracks_a_two_harmonic_reference_exactly():
    two = ControllerBank(settings(harmonics=2))
    assert all(len(c.discrete.harmonics) == 1 for c in two.controllers)
    errors, voltages, _ = run(two, 5000)
    assert np.max(np.abs(voltages)) < 24.0, 'the test is about the linear loop'
    steady = np.max(np.abs(errors[4000:]))
    assert steady < 1e-11  # rad: zero to rounding (the amplitudes are 0.05 and 0.02 rad)
    # The paper's controller (one resonant pair) leaves the second harmonic in the error.
    errors, _, _ = run(ControllerBank(settings(harmonics=1)), 5000)
    assert np.max(np.abs(errors[4000:])) > 1e3 * max(steady, 1e-12)


def test_switching_harmonics_at_run_time_is_bumpless_and_then_tracks():
    bank = ControllerBank(settings(harmonics=1))
    _, _, motors = run(bank, 1500)
    old = copy.deepcopy(bank)
    new = bank.retuned(settings(harmonics=2))
    # The common sections continue from the old states, the new harmonic starts at zero.
    for before, after in zip(old.controllers, new.controllers):
        assert after.state()[:5] == before.state()
        assert after.state()[5:] == (0.0, 0.0)
    setpoint, measured = reference(1500), motors.measured_joint_positions
    expected = old.update(setpoint, measured)
    got = list(new.update(setpoint, measured))
    assert max(abs(v) for v in expected) > 0.1  # a real output to match
    assert got == pytest.approx(expected, rel=0.0, abs=1e-12)
    assert 'update' not in vars(new), 'the handover removes itself after one cycle'
    motors.step(got)
    # From then on the second harmonic is rejected too.
    errors, _, motors = run(new, 4000, first=1501, motors=motors)
    assert np.max(np.abs(errors[-1000:])) < 1e-11
    # And back to one pair: the dropped harmonic's output goes into the lag, still bumpless.
    old = copy.deepcopy(new)
    back = new.retuned(settings(harmonics=1))
    setpoint, measured = reference(5501), motors.measured_joint_positions
    assert list(back.update(setpoint, measured)) == pytest.approx(
        old.update(setpoint, measured), rel=0.0, abs=1e-12)


def test_harmonics_survive_a_retuning_of_lambda():
    bank = ControllerBank(settings(harmonics=2))
    run(bank, 500)
    new = bank.retuned(settings(harmonics=2, lam=12 * PAPER_T))
    assert all(after.state() == before.state()
               for before, after in zip(bank.controllers, new.controllers))


@pytest.mark.parametrize('value', [0, 6])
def test_params_spec_rejects_harmonics_outside_one_to_five(value):
    spec = spec_table(CONTROLLER)['harmonics']
    assert spec.default == 1 and not spec.read_only
    with pytest.raises(ValueError, match=f'harmonics = {value} is invalid: must be an integer '
                                         '>= 1 and <= 5'):
        spec.validate(value)
    assert [spec.validate(h) for h in range(1, 6)] == [1, 2, 3, 4, 5]


def test_bank_settings_and_design_figures_use_the_parameter():
    values = dict(defaults(CONTROLLER), harmonics=2)
    assert bank_settings(values, W0).harmonics == 2
    assert bank_settings(defaults(CONTROLLER), W0) == dataclasses.replace(
        bank_settings(values, W0), harmonics=1)
    run = load_run_config(ROOT / 'config' / 'tracking.yaml')
    one = design_figures(run)
    two = design_figures(run.with_overrides({'controller': {'harmonics': 2}}, '-p'))
    assert one['harmonics'] == 1 and two['harmonics'] == 2
    for joint in ('joint1', 'joint2', 'joint3'):
        assert two[joint]['Ms'] > one[joint]['Ms'] + 0.1
