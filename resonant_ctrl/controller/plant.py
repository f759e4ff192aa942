"""
Motor model of one joint: ``G(s) = K / (s (T s + 1))`` from voltage to motor angle.

The gear ratio ``N`` is part of the data: the joint angle is the motor angle divided by ``N``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import control as ct

#: The paper's motor (eq. 4): three identical Maxon DC motors.
PAPER_K = 22.515
PAPER_T = 0.0056409
#: The paper's gear ratios, joints 1..3.
PAPER_GEAR_RATIOS = (185.0, 632.0, 140.0)


def require_finite(name: str, value: float) -> float:
    """
    Return ``value`` as a float, or raise if it is not a finite number.

    Parameters
    ----------
    name
        Name of the quantity, used in the error message.
    value
        The value to check.

    Returns
    -------
    float
        The value.

    Raises
    ------
    ValueError
        If ``value`` is not a finite real number.

    """
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a finite number, got {value!r}') from None
    if not math.isfinite(number):
        raise ValueError(f'{name} must be a finite number, got {value!r}')
    return number


def require_positive(name: str, value: float) -> float:
    """
    Return ``value`` as a float, or raise if it is not finite and > 0.

    Parameters
    ----------
    name
        Name of the quantity, used in the error message.
    value
        The value to check.

    Returns
    -------
    float
        The value.

    Raises
    ------
    ValueError
        If ``value`` is not a finite number greater than zero.

    """
    number = require_finite(name, value)
    if number <= 0.0:
        raise ValueError(f'{name} must be > 0, got {value!r}')
    return number


@dataclass(frozen=True)
class MotorPlant:
    """
    DC motor with gear, ``G(s) = K / (s (T s + 1))`` [rad/V].

    Attributes
    ----------
    K
        Velocity gain [rad/(V s)]; any non-zero finite value (a negative K is a reversed motor).
    T
        Mechanical time constant [s], > 0.
    gear_ratio
        Motor angle / joint angle, > 0.

    """

    K: float = PAPER_K
    T: float = PAPER_T
    gear_ratio: float = 1.0

    def __post_init__(self) -> None:
        """Validate the parameters."""
        k = require_finite('K', self.K)
        if k == 0.0:
            raise ValueError('K must be non-zero (a zero gain plant cannot be controlled), got 0')
        require_positive('T', self.T)
        require_positive('gear_ratio', self.gear_ratio)
        object.__setattr__(self, 'K', k)
        object.__setattr__(self, 'T', float(self.T))
        object.__setattr__(self, 'gear_ratio', float(self.gear_ratio))

    @property
    def pole(self) -> float:
        """Return the stable plant pole ``-1/T`` [rad/s]."""
        return -1.0 / self.T

    def transfer_function(self) -> ct.TransferFunction:
        """Return ``G(s)`` as a python-control transfer function."""
        return ct.tf([self.K], [self.T, 1.0, 0.0])

    def frequency_response(self, s: complex) -> complex:
        """Evaluate ``G(s)`` at one complex frequency."""
        return self.K / (s * (self.T * s + 1.0))
