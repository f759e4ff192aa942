"""Tests of the λ-tuned PD and PID baselines (no ROS)."""

import math

import pytest
from resonant_ctrl.cli.main import main
from resonant_ctrl.config import default_config
from resonant_ctrl.controller import MotorPlant, PAPER_T
from resonant_ctrl.controller.baseline import (
    baseline_robustness, DiscretePid, lambda_baseline)
from resonant_ctrl.sim.motor import MotorModel
from resonant_ctrl.study import simulate_config

LAM = 10 * PAPER_T


def ramp_error(kind: str, slope: float = 20.0, seconds: float = 3.0) -> float:
    """Close the loop on the exact motor and return the error after a ramp of motor angle."""
    controller = DiscretePid(lambda_baseline(kind, MotorPlant(), LAM), 1e-3, math.inf)
    motor = MotorModel()
    error = 0.0
    for k in range(int(seconds * 1000)):
        error = slope * k * 1e-3 - motor.motor_angle
        motor.step(controller.step(error))
    return error


def test_pd_follows_a_ramp_with_lambda_times_its_slope_and_pid_without_error():
    # Type 1: e = λ · slope (the sampled loop adds about ts / 2 of lag, 0.5 ms).
    assert ramp_error('pd') == pytest.approx(20.0 * LAM, rel=0.02)
    # Type 2: no steady error.
    assert abs(ramp_error('pid')) < 1e-6 * 20.0


def test_robustness_of_the_baselines():
    plant = MotorPlant()
    pd = baseline_robustness(lambda_baseline('pd', plant, LAM), plant)
    pid = baseline_robustness(lambda_baseline('pid', plant, LAM), plant)
    assert pd.Mp.value == pytest.approx(1.0, abs=1e-3)  # T(s) close to 1 / (λ s + 1)
    assert 1.0 < pd.Ms.value < pid.Ms.value < 1.36  # both more robust than the resonant design
    with pytest.raises(ValueError, match="baseline must be one of pd, pid; got 'pi'"):
        lambda_baseline('pi', plant, LAM)
    with pytest.raises(ValueError, match='lam'):
        lambda_baseline('pid', plant, 0.0)


def test_the_resonant_controller_beats_the_baselines_in_the_closed_loop(capsys):
    config = str(default_config())
    errors = {}
    for kind in (None, 'pid', 'pd'):
        run, period = simulate_config(config, 2, baseline=kind)
        errors[kind] = max(run.max_error_per_loop(period)[1:])
    assert errors[None] < 0.01 * errors['pid'] < 0.01 * errors['pd']
    assert main(['simulate', '--loops', '2', '--baseline', 'pid', '--json']) == 0
    assert '"max_error_mm"' in capsys.readouterr().out
