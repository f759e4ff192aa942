"""Synthetic identification records from the package's own motor model."""

import math

import numpy as np
import pytest
from resonant_ctrl.sim import MotorModel
from resonant_ctrl.sim.motor import zoh_coefficients

TS = 1e-3


def record(excitation, motor, friction_voltage=0.0, substeps=1, tail=0.2):
    """
    Drive ``motor`` (a MotorModel at TS) with ``excitation`` and record ``(t, u, q)``.

    ``q_k`` is the measured joint angle at ``t_k`` (encoder and noise of ``motor``), before
    ``u_k`` is applied. With a Coulomb friction ``friction_voltage`` [V] each sample is split
    into ``substeps`` steps of a copy of ``motor`` at ``TS / substeps``, and in each the
    friction is the time-stepping (implicit) Coulomb force: the equivalent voltage that stops
    the motor within the step if it is below ``friction_voltage``, else ``friction_voltage``
    against the motion. That is independent of the exact stick-slip solution of the fit;
    it converges to it as the steps shrink (error O(TS / substeps) at each reversal inside a
    sample; none at the sample edges where a held voltage stops the joint).
    """
    t, voltages = excitation.sample(TS, tail=tail)
    u = voltages[:, 0]
    q = np.empty(t.size)
    if friction_voltage == 0.0:
        for k in range(t.size):
            q[k] = motor.measured_joint_position
            motor.step(u[k])
        return t, u, q
    h = TS / substeps
    plant = motor.plant
    fine = MotorModel(plant, ts=h)
    fine.reset(motor.motor_angle, motor.motor_speed)
    count = motor.count_angle
    _, alpha, _, b2 = zoh_coefficients(plant.K, plant.T, h)
    for k in range(t.size):
        angle = fine.motor_angle
        if count is not None:
            angle = round(angle / count) * count
        q[k] = angle / plant.gear_ratio
        for _ in range(substeps):
            stop = u[k] + alpha * fine.motor_speed / b2
            force = stop if abs(stop) <= friction_voltage else math.copysign(
                friction_voltage, stop)
            fine.step(u[k] - force)
    return t, u, q


@pytest.fixture
def recorder():
    """Return :func:`record`, the generator of synthetic records."""
    return record
