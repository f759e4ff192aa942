"""
ω0, the fundamental angular frequency of the periodic reference, in one place.

The controllers are designed for ω0 (their resonant pairs sit at k ω0), the trajectory
publishes it on ``/trajectory/omega0``, the analysis cuts the loops by its period. The
conversion both ways, its largest value and the one rule that picks it
(:func:`resolve_omega0`) live here, so that every module means the same ω0.
"""

from __future__ import annotations

import math

from resonant_ctrl.validation import require_positive

__all__ = ['OMEGA0_MAX', 'omega0_from_period', 'period_from_omega0', 'resolve_omega0']

#: Highest fundamental frequency a controller is designed for [rad/s] (the ``omega0``
#: parameter and the ``/trajectory/omega0`` topic share it).
OMEGA0_MAX = 1000.0


def omega0_from_period(period: float) -> float:
    """Return the fundamental ``2π / period`` [rad/s] of a periodic reference of ``period`` [s]."""
    return math.tau / require_positive('period', period)


def period_from_omega0(omega0: float) -> float:
    """Return the period ``2π / ω0`` [s] of the fundamental ``omega0`` [rad/s]."""
    return math.tau / require_positive('omega0', omega0)


def resolve_omega0(configured: float, reference: float) -> float:
    """
    Return the fundamental frequency the controllers are designed for [rad/s].

    The one rule of the package: the configured ``omega0`` when it is > 0, else the
    reference's (the path's ``2π / period``, or ``/trajectory/omega0`` in the graph; NaN
    while it is unknown).
    """
    return float(configured) if configured > 0.0 else float(reference)
