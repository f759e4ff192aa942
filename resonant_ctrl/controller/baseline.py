"""
Baselines for the resonant controller: λ-tuned PD and PID controllers of the same motor.

Both are designed, like the resonant controller, from the motor model ``G(s) = K / (s (T s +
1))`` and the one parameter λ (internal model control), so that a comparison at equal λ shows
what the resonant term itself buys:

- **PD** (type-1 loop): ``C(s) = (T s + 1) / (K λ (τ s + 1))`` gives ``L(s) = 1 / (λ s (τ s +
  1))``, i.e. ``T(s) ≈ 1 / (λ s + 1)``. It follows a ramp with the error ``λ`` times its slope
  and a sinusoid of frequency ω with ``|S(iω)| ≈ ω λ``.
- **PID** (type-2 loop): the target ``T(s) = (2 λ s + 1) / (λ s + 1)²`` gives ``C(s) = (2 λ s +
  1) (T s + 1) / (K λ² s)``, i.e. ``kp = (2 λ + T) / (K λ²)``, ``ki = 1 / (K λ²)``, ``kd = 2 λ T
  / (K λ²)``, the derivative filtered by ``τ``. It follows a ramp without steady error, and a
  sinusoid with ``|S(iω)| ≈ (ω λ)²``.

The resonant controller adds the pair ``s² + ω0²`` to the denominator, so ``S(±iω0) = 0``.
Discretisation: the integral by the trapezoidal rule, the filtered derivative by Tustin, the
output saturated with conditional integration (no integration while saturated further out).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence, TYPE_CHECKING

import numpy as np
from resonant_ctrl.motor import MotorPlant
from resonant_ctrl.validation import require_positive

if TYPE_CHECKING:
    from resonant_ctrl.controller.bank import BankSettings
    from resonant_ctrl.controller.robustness import Robustness

#: The baselines :func:`lambda_baseline` knows.
BASELINES = ('pd', 'pid')
#: Derivative filter time constant relative to the motor's T.
DEFAULT_FILTER_RATIO = 0.5


@dataclass(frozen=True)
class PidGains:
    """
    Parallel PID gains on the motor-angle error [V/rad, V/(rad s), V s/rad] and the filter [s].

    ``u = kp e + ki ∫e dt + kd d/dt (e filtered by 1 / (tf s + 1))``.
    """

    kp: float
    ki: float
    kd: float
    tf: float


def lambda_baseline(kind: str, plant: MotorPlant, lam: float,
                    filter_ratio: float = DEFAULT_FILTER_RATIO) -> PidGains:
    """
    Return the λ-tuned PD or PID gains of a motor.

    Parameters
    ----------
    kind
        ``'pd'`` or ``'pid'`` (:data:`BASELINES`).
    plant
        The motor ``K / (s (T s + 1))`` (motor angle per volt).
    lam
        Closed-loop time constant λ [s], > 0.
    filter_ratio
        Derivative filter ``τ = filter_ratio · T``, > 0.

    Returns
    -------
    PidGains
        The gains (``ki = 0`` for the PD).

    Raises
    ------
    ValueError
        For an unknown kind or a value that is not positive.

    """
    lam = require_positive('lam', lam)
    tf = require_positive('filter_ratio', filter_ratio) * plant.T
    k, t = plant.K, plant.T
    if kind == 'pd':
        return PidGains(kp=1.0 / (k * lam), ki=0.0, kd=t / (k * lam), tf=tf)
    if kind == 'pid':
        scale = 1.0 / (k * lam * lam)
        return PidGains(kp=(2 * lam + t) * scale, ki=scale, kd=2 * lam * t * scale, tf=tf)
    raise ValueError(f'baseline must be one of {", ".join(BASELINES)}; got {kind!r}')


class DiscretePid:
    """
    A PID step at ``ts`` with output saturation and conditional integration.

    Parameters
    ----------
    gains
        The gains (:func:`lambda_baseline`).
    ts
        Sample time [s], > 0.
    voltage_limit
        Output limit [V], > 0 (``math.inf`` for none).

    """

    def __init__(self, gains: PidGains, ts: float, voltage_limit: float) -> None:
        """Discretise: trapezoidal integral, Tustin filtered derivative."""
        self.gains = gains
        self.ts = require_positive('ts', ts)
        if not float(voltage_limit) > 0.0:  # NaN fails too; inf is no limit
            raise ValueError(f'voltage_limit must be > 0 (inf for none), got {voltage_limit!r}')
        self.limit = float(voltage_limit)
        self._d_pole = (2 * gains.tf - ts) / (2 * gains.tf + ts)
        self._d_gain = 2 * gains.kd / (2 * gains.tf + ts)
        self.saturated = False
        self.reset()

    def reset(self) -> None:
        """Zero the states."""
        self._integral = 0.0
        self._derivative = 0.0
        self._previous = 0.0

    def step(self, error: float) -> float:
        """Return the voltage for this sample's error (motor angle [rad])."""
        g = self.gains
        integral = self._integral + 0.5 * self.ts * g.ki * (error + self._previous)
        derivative = self._d_pole * self._derivative + self._d_gain * (error - self._previous)
        u = g.kp * error + integral + derivative
        self._previous, self._derivative = error, derivative
        self.saturated = abs(u) > self.limit
        if self.saturated:
            # Conditional integration: keep the integral unless it pulls back from the limit.
            if (u > 0) == (integral > self._integral):
                integral = self._integral
            u = math.copysign(self.limit, u)
        self._integral = integral
        return u


class BaselineBank:
    """
    Three λ-tuned PD or PID controllers with the interface of the controller bank.

    Parameters
    ----------
    kind
        ``'pd'`` or ``'pid'``.
    settings
        The bank settings of the resonant controllers (:class:`~resonant_ctrl.controller.bank.
        BankSettings`): the same motors, λ, sample time and voltage limits.

    """

    def __init__(self, kind: str, settings: BankSettings) -> None:
        """Design one baseline controller per joint."""
        self.kind = kind
        self.controllers: list[DiscretePid] = []
        self._gears: list[float] = []
        for joint in settings.joints:
            gains = lambda_baseline(kind, joint.plant, joint.lam)
            self.controllers.append(DiscretePid(gains, settings.ts, joint.voltage_limit))
            self._gears.append(joint.plant.gear_ratio)
        self.output = [0.0] * len(self.controllers)

    def update(self, setpoints: Sequence[float], positions: Sequence[float],
               velocities: Sequence[float] | None = None,
               extra: Sequence[float] | None = None) -> list[float]:
        """Run one cycle: joint setpoints and angles in, motor voltages out (no feedforward)."""
        if extra is not None:
            raise ValueError('the baseline controllers take no excitation')
        out = self.output
        for i, (controller, gear) in enumerate(zip(self.controllers, self._gears)):
            out[i] = controller.step(gear * (setpoints[i] - positions[i]))
        return out


def baseline_robustness(gains: PidGains, plant: MotorPlant) -> Robustness:
    """
    Return Ms, Mp and Mn of a baseline controller on its motor (continuous time).

    Parameters
    ----------
    gains
        The controller (:func:`lambda_baseline`).
    plant
        The motor.

    Returns
    -------
    resonant_ctrl.controller.robustness.Robustness
        The three peaks, as for the resonant design.

    """
    from resonant_ctrl.controller.robustness import loop_robustness
    g = gains
    # C(s) = kp + ki / s + kd s / (tf s + 1) over the common denominator s (tf s + 1).
    c_num = np.array([g.kp * g.tf + g.kd, g.kp + g.ki * g.tf, g.ki])
    c_den = np.array([g.tf, 1.0, 0.0])
    return loop_robustness(c_num, c_den, np.array([plant.K]), np.array([plant.T, 1.0, 0.0]))
