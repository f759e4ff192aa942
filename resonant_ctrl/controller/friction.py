"""
Coulomb friction feedforward: the voltage that balances each joint's friction, ahead of it.

A Coulomb friction torque ``tau_c sign(qdot)`` at a joint is a step at every velocity reversal.
The resonant controller rejects what repeats at ``k omega0``, but a step is broadband: its
harmonics decay as ``1/k``, and the feedback sees it only once it has moved the joint. On the
rigid arm it sets the tracking error (docs/design.md, "The arm as a rigid body"). Its shape is
known, though, and the velocity the joint is about to have is the setpoint's: the feedforward

    u_ff,i = V_c,i * smooth_sign(qdot_d,i / v_s)

adds the voltage ``V_c,i`` whose motor torque balances the friction, with the sign of the
setpoint velocity, before the voltage limit. ``smooth_sign(x) = tanh(x)`` makes the sign change
over ``|qdot_d| < v_s`` (a few samples around a reversal) rather than in one sample, which the
motor's current loop and the joint's stiction would not follow either.

``V_c`` is the friction estimate in volts at the amplifier: ``tau_c / (N K J_m / T)`` for the
motor model ``K / (s (T s + 1))`` with rotor inertia ``J_m`` behind a gear ``N``
(:func:`coulomb_voltages`), or directly what a breakaway test measures (the voltage at which
the joint starts to creep).

A soft friction model (``shape`` ``'linear'``, :func:`saturated_linear`): MuJoCo's
``frictionloss`` is a soft velocity constraint. In its linear range (below the friction limit)
its force is ``f = -(a_unc + b v) / R`` with ``b = 2 / (d_max t_c)`` (``solref = (t_c, 1)``,
``solimp`` ``d_max``) and the regulariser ``R = (1 - d_0) / d_0 * w_0`` (``w_0`` the joint's
``dof_invweight0``, ``d_0`` the impedance at zero violation). A joint that follows its setpoint
exactly (``a = a_d``, ``v = v_d``) thus meets the friction

    f = -tau_c * sat((v_d + a_d / b) / v_th),    v_th = tau_c R / b,

a saturated linear function of the velocity led by ``1 / b`` (9.5 ms for MuJoCo's default
``t_c = 0.02``, ``d_max = 0.95``): it changes sign before the velocity does, like stiction
(:func:`soft_friction_parameters`). The feedforward that cancels it is ``V_c sat((qdot_d +
t_lead qddot_d) / v_th)`` with ``t_lead = 1 / b`` plus one sample (the setpoint velocity is a
backward difference, half a sample late, and the voltage is held over the next sample, half a
sample ahead).

No rclpy here.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence, TYPE_CHECKING

if TYPE_CHECKING:
    from resonant_ctrl.motor import MotorPlant

__all__ = ['coulomb_voltages', 'DEFAULT_FRICTION_VELOCITY', 'feedforward', 'FRICTION_SHAPES',
           'saturated_linear', 'shape_function', 'smooth_sign', 'soft_friction_parameters']

#: Default smoothing velocity ``v_s`` of the sign [rad/s of the joint].
DEFAULT_FRICTION_VELOCITY = 0.002

#: The shapes of the feedforward's sign: ``tanh(x)`` or the soft friction's ``sat(x)``.
FRICTION_SHAPES = ('tanh', 'linear')


def saturated_linear(x: float) -> float:
    """Return ``x`` clipped to ``[-1, 1]``."""
    return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)


def shape_function(shape: str) -> Callable[[float], float]:
    """Return the function of a :data:`FRICTION_SHAPES` name (ValueError naming the choices)."""
    if shape == 'tanh':
        return math.tanh
    if shape == 'linear':
        return saturated_linear
    raise ValueError(f'friction shape must be one of {FRICTION_SHAPES}, got {shape!r}')


def soft_friction_parameters(torques: Sequence[float], invweights: Sequence[float],
                             time_constant: float = 0.02, d0: float = 0.9,
                             dmax: float = 0.95) -> tuple[float, tuple[float, ...]]:
    """
    Return the lead ``1 / b`` [s] and each joint's ``v_th`` [rad/s] of a soft friction.

    Parameters
    ----------
    torques
        Friction limit ``tau_c`` of each joint [N m] (MuJoCo ``frictionloss``).
    invweights
        Each joint's ``dof_invweight0`` [1/(kg m^2)], > 0.
    time_constant, d0, dmax
        ``solref[0]``, ``solimp[0]`` and ``solimp[1]`` of the friction (MuJoCo's defaults).

    """
    b = 2.0 / (dmax * time_constant)
    return 1.0 / b, tuple(tau * (1.0 - d0) / d0 * w / b for tau, w in zip(torques, invweights))


def smooth_sign(velocity: float, width: float) -> float:
    """
    Return ``tanh(velocity / width)``: the sign of ``velocity``, smoothed over ``+-width``.

    Parameters
    ----------
    velocity
        Joint velocity [rad/s].
    width
        Smoothing velocity [rad/s], > 0.

    """
    return math.tanh(velocity / width)


def feedforward(voltages: Sequence[float], velocities: Sequence[float],
                width: float | Sequence[float], shape: str = 'tanh') -> list[float]:
    """
    Return the Coulomb feedforward voltage of each joint [V].

    Parameters
    ----------
    voltages
        Friction estimate of each joint as a motor voltage ``V_c,i`` [V], >= 0.
    velocities
        Setpoint velocity of each joint [rad/s].
    width
        Smoothing velocity ``v_s`` [rad/s], > 0: one for all joints, or one per joint.
    shape
        :data:`FRICTION_SHAPES`.

    """
    widths = [width] * len(voltages) if isinstance(width, (int, float)) else list(width)
    f = shape_function(shape)
    return [v * f(w / s) if v else 0.0 for v, w, s in zip(voltages, velocities, widths)]


def coulomb_voltages(torques: Sequence[float], plants: Sequence[MotorPlant],
                     rotor_inertias: Sequence[float]) -> tuple[float, ...]:
    """
    Return the motor voltages that balance Coulomb friction torques at the joints [V].

    A motor ``K / (s (T s + 1))`` with rotor inertia ``J_m`` gives the torque ``K J_m / T``
    per volt on its shaft, ``N K J_m / T`` at the joint behind its gear ``N``.

    Parameters
    ----------
    torques
        Coulomb friction torque at each joint [N m], >= 0.
    plants
        The motors, ``K`` [rad/(V s)], ``T`` [s] and ``N``.
    rotor_inertias
        Rotor inertias ``J_m`` [kg m^2], > 0.

    Raises
    ------
    ValueError
        If a value is out of its range (the message names it).

    """
    out = []
    for index, (tau, plant, j) in enumerate(zip(torques, plants, rotor_inertias), start=1):
        if not (math.isfinite(tau) and tau >= 0.0):
            raise ValueError(f'joint{index}: Coulomb friction must be finite and >= 0 N m, '
                             f'got {tau!r}')
        per_volt = plant.gear_ratio * plant.K * j / plant.T
        if not (math.isfinite(per_volt) and per_volt > 0.0):
            raise ValueError(f'joint{index}: the torque per volt N K J_m / T must be finite '
                             f'and > 0, got {per_volt!r}')
        out.append(tau / per_volt)
    return tuple(out)
