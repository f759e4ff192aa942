"""
The motor of one joint, in one place: ``G(s) = K / (s (T s + 1))`` from voltage to motor angle.

The gear ratio ``N`` is part of the data: the joint angle is the motor angle divided by ``N``.
:class:`MotorPlant` is the package's one motor type. The controller design takes it
(:func:`resonant_ctrl.controller.design_resonant`), a joint's controller settings hold it
(:class:`resonant_ctrl.controller.bank.JointTuning`: the plant with λ, the voltage limit and
the friction feedforward) and so does a simulated drive (:class:`resonant_ctrl.sim.MotorModel`:
the plant sampled at ``ts`` with its amplifier's limit, its encoder and noise). It lies below
both ``controller/`` and ``sim/`` and imports neither (nor numpy or python-control at import).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, TYPE_CHECKING

from resonant_ctrl import paper

if TYPE_CHECKING:  # python-control is imported where it is used: nodes load faster
    import control as ct
    import numpy as np

__all__ = ['MotorPlant', 'PAPER_GEAR_RATIOS', 'PAPER_K', 'PAPER_T']

#: The paper's motors (:mod:`resonant_ctrl.paper`): ``K`` [rad/(V s)], ``T`` [s], ``N`` of
#: joints 1..3.
PAPER_K = paper.K
PAPER_T = paper.T
PAPER_GEAR_RATIOS = paper.GEAR_RATIOS


def _checked(name: str, value: float, allowed: str, accept: Callable[[float], bool]) -> float:
    """Return ``value`` as a float, or raise naming ``name``, what is allowed and the value."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not accept(number):
        raise ValueError(f'{name} must be {allowed}, got {value!r}')
    return number


@dataclass(frozen=True)
class MotorPlant:
    """
    DC motor with gear, ``G(s) = K / (s (T s + 1))`` [rad/V], validated at construction.

    Attributes
    ----------
    K
        Velocity gain [rad/(V s)]; any non-zero finite value (a negative K is a reversed motor).
    T
        Mechanical time constant [s], finite, > 0.
    gear_ratio
        ``N``, motor angle / joint angle, finite, > 0.

    Raises
    ------
    ValueError
        If a value is out of its range: the message names it, what is allowed and the value.

    """

    K: float = PAPER_K
    T: float = PAPER_T
    gear_ratio: float = 1.0

    def __post_init__(self) -> None:
        """Validate the parameters and keep them as floats."""
        values = {
            'K': _checked('K', self.K, 'a finite non-zero number [rad/(V s)] (negative: a '
                          'reversed motor)', lambda k: math.isfinite(k) and k != 0.0),
            'T': _checked('T', self.T, 'a finite number > 0 [s]', _finite_positive),
            'gear_ratio': _checked('gear_ratio', self.gear_ratio,
                                   'a finite number > 0 (motor angle / joint angle)',
                                   _finite_positive),
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)

    @property
    def pole(self) -> float:
        """Return the stable plant pole ``-1/T`` [rad/s]."""
        return -1.0 / self.T

    def transfer_function(self) -> ct.TransferFunction:
        """Return ``G(s)`` as a python-control transfer function."""
        import control as ct
        return ct.tf([self.K], [self.T, 1.0, 0.0])

    def frequency_response(self, s: complex | np.ndarray) -> complex | np.ndarray:
        """Evaluate ``G(s)`` at complex frequencies ``s`` (one or an array)."""
        return self.K / (s * (self.T * s + 1.0))


def _finite_positive(number: float) -> bool:
    """Return whether ``number`` is finite and > 0."""
    return 0.0 < number < math.inf
