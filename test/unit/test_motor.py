"""Tests of the motor type that the controllers and the simulated drives hold."""

import dataclasses
import math

import numpy as np
import pytest
from resonant_ctrl.controller.bank import JointTuning
from resonant_ctrl.motor import MotorPlant, PAPER_K, PAPER_T
from resonant_ctrl.sim import MotorBank, MotorModel

K_ALLOWED = 'K must be a finite non-zero number [rad/(V s)] (negative: a reversed motor), got '
T_ALLOWED = 'T must be a finite number > 0 [s], got '
N_ALLOWED = 'gear_ratio must be a finite number > 0 (motor angle / joint angle), got '


@pytest.mark.parametrize('kwargs, message', [
    ({'K': 0.0}, K_ALLOWED + '0.0'),
    ({'K': float('nan')}, K_ALLOWED + 'nan'),
    ({'K': -math.inf}, K_ALLOWED + '-inf'),
    ({'K': 'fast'}, K_ALLOWED + "'fast'"),
    ({'T': 0.0}, T_ALLOWED + '0.0'),
    ({'T': -1e-3}, T_ALLOWED + '-0.001'),
    ({'T': float('nan')}, T_ALLOWED + 'nan'),
    ({'T': math.inf}, T_ALLOWED + 'inf'),
    ({'gear_ratio': 0.0}, N_ALLOWED + '0.0'),
    ({'gear_ratio': -185.0}, N_ALLOWED + '-185.0'),
    ({'gear_ratio': None}, N_ALLOWED + 'None'),
])
def test_one_message_names_the_value_what_is_allowed_and_what_was_given(kwargs, message):
    with pytest.raises(ValueError) as info:
        MotorPlant(**kwargs)
    assert str(info.value) == message


def test_the_plant_is_frozen_floats_with_the_papers_motor_by_default():
    plant = MotorPlant(K=-20, T=np.float64(0.005), gear_ratio=632)
    assert (plant.K, plant.T, plant.gear_ratio) == (-20.0, 0.005, 632.0)
    assert all(type(value) is float for value in (plant.K, plant.T, plant.gear_ratio))
    assert MotorPlant() == MotorPlant(PAPER_K, PAPER_T, 1.0)
    assert plant.pole == -200.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        plant.K = 1.0  # type: ignore[misc]


def test_the_drives_and_the_joint_tuning_hold_the_plant_they_are_given():
    plant = MotorPlant(gear_ratio=185.0)
    assert MotorModel(plant).plant is plant
    assert JointTuning(plant, 10 * PAPER_T, 24.0).plant is plant
    assert [motor.plant for motor in MotorBank.paper().motors] == [
        MotorPlant(gear_ratio=ratio) for ratio in (185.0, 632.0, 140.0)]
