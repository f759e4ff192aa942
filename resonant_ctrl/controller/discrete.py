"""
The discrete resonant controller that runs at 1 kHz: ``step(error) -> voltage``.

The three sections run in transposed direct form II on plain Python floats (for three scalar
controllers plain floats beat numpy by an order of magnitude: see bench/ and the closing notes).
The output is saturated to ``±voltage_limit``. Anti-windup protects the marginally stable
branches, the integrator and the resonant term:

``back_calculation``
    Both branches see ``e + k_aw (u - v)`` where ``v`` is the unsaturated and ``u`` the applied
    voltage of the previous step. ``k_aw`` [rad/V] defaults to the value that makes the
    saturated controller's own modes decay fastest (:func:`default_tracking_gain`); too small a
    gain leaves them unstable, because the integrator and resonant residues nearly cancel.
``conditional``
    Conditional integration: while saturated with the error pushing further into saturation,
    the two branches hold their states.
``none``
    Saturation only (for comparison).
"""

from __future__ import annotations

import math

import numpy as np

from resonant_ctrl.controller.discretize import DiscreteResonant
from resonant_ctrl.validation import require_finite, require_positive

ANTI_WINDUP_MODES = ('back_calculation', 'conditional', 'none')


def _saturated_mode_spectral_radius(discrete: DiscreteResonant, k_aw: float) -> float:
    """Spectral radius of the integrator + resonant branches in the back-calculation loop."""
    i, r = discrete.integrator, discrete.resonant
    # M(z) = integrator + resonant; while saturated, x = e + k_aw (u - v) with u held: the
    # branches see the loop 1 / (1 + k_aw z⁻¹ M(z)) (the correction acts one step later).
    m_num = np.polyadd(np.polymul([i.b0, i.b1, 0.0], [1.0, r.a1, r.a2]),
                       np.polymul([r.b0, r.b1, r.b2], [1.0, i.a1, 0.0]))
    m_den = np.polymul([1.0, i.a1, 0.0], [1.0, r.a1, r.a2])
    # In powers of z: z·den(z) + k_aw·num(z) (both as z⁻¹ polynomials scaled by z⁴).
    char = np.polyadd(np.concatenate([m_den, [0.0]]), k_aw * np.concatenate([[0.0], m_num]))
    return float(np.max(np.abs(np.roots(char))))


def default_tracking_gain(discrete: DiscreteResonant) -> float:
    """
    Return the back-calculation gain [rad/V] that makes the saturated modes decay fastest.

    Searched on a log grid from 1e-4 to 10 times the inverse high-frequency gain.
    """
    scale = 1.0 / abs(discrete.design.gain)
    grid = scale * np.logspace(-4, 1, 251)
    radii = [_saturated_mode_spectral_radius(discrete, k) for k in grid]
    return float(grid[int(np.argmin(radii))])


class DiscreteController:
    """
    One joint's discrete resonant controller with saturation and anti-windup.

    Parameters
    ----------
    discrete
        The discretised design.
    voltage_limit
        Output saturation [V], > 0 (``math.inf`` for none).
    anti_windup
        One of :data:`ANTI_WINDUP_MODES`.
    tracking_gain
        Back-calculation gain [rad/V]; ``None`` for :func:`default_tracking_gain`.

    """

    __slots__ = (
        'discrete', 'voltage_limit', 'anti_windup', 'tracking_gain',
        '_ib0', '_ib1', '_lb0', '_lb1', '_la1', '_rb0', '_rb1', '_rb2', '_ra1',
        '_zi', '_zl', '_zr1', '_zr2', '_excess', '_conditional', '_saturated',
    )

    def __init__(self, discrete: DiscreteResonant, voltage_limit: float = math.inf,
                 anti_windup: str = 'back_calculation',
                 tracking_gain: float | None = None) -> None:
        """Build the controller; the state starts at zero."""
        if anti_windup not in ANTI_WINDUP_MODES:
            raise ValueError(
                f'anti_windup must be one of {", ".join(ANTI_WINDUP_MODES)}; got {anti_windup!r}')
        if not (isinstance(voltage_limit, (int, float)) and voltage_limit == math.inf):
            voltage_limit = require_positive('voltage_limit', voltage_limit)
        self.discrete = discrete
        self.voltage_limit = float(voltage_limit)
        self.anti_windup = anti_windup
        if anti_windup == 'back_calculation':
            self.tracking_gain = (default_tracking_gain(discrete) if tracking_gain is None
                                  else require_positive('tracking_gain', tracking_gain))
        else:
            self.tracking_gain = 0.0
        self._conditional = anti_windup == 'conditional'
        i, lag, r = discrete.integrator, discrete.lag, discrete.resonant
        self._ib0, self._ib1 = i.b0, i.b1
        self._lb0, self._lb1, self._la1 = lag.b0, lag.b1, lag.a1
        self._rb0, self._rb1, self._rb2, self._ra1 = r.b0, r.b1, r.b2, r.a1
        self.reset()

    def reset(self) -> None:
        """Zero all states."""
        self._zi = 0.0
        self._zl = 0.0
        self._zr1 = 0.0
        self._zr2 = 0.0
        self._excess = 0.0
        self._saturated = False

    @property
    def saturated(self) -> bool:
        """Whether the last output was clipped to the voltage limit."""
        return self._saturated

    def step(self, error: float) -> float:
        """
        Advance one sample.

        Parameters
        ----------
        error
            Reference minus measurement [rad of motor angle].

        Returns
        -------
        float
            The saturated control voltage [V].

        """
        xa = error + self.tracking_gain * self._excess
        yi = self._ib0 * xa + self._zi
        yl = self._lb0 * error + self._zl
        yr = self._rb0 * xa + self._zr1
        v = yi + yl + yr
        limit = self.voltage_limit
        u = limit if v > limit else (-limit if v < -limit else v)
        self._saturated = u != v
        self._zl = self._lb1 * error - self._la1 * yl
        if not (self._conditional and self._saturated and error * v > 0.0):
            # The integrator has a1 = -1 and the resonant section a2 = 1 exactly.
            self._zi = self._ib1 * xa + yi
            self._zr1 = self._rb1 * xa - self._ra1 * yr + self._zr2
            self._zr2 = self._rb2 * xa - yr
        self._excess = u - v
        return u

    def state(self) -> tuple[float, float, float, float, float]:
        """Return a snapshot of the section states and the anti-windup excess."""
        return (self._zi, self._zl, self._zr1, self._zr2, self._excess)

    def load_state(self, state: tuple[float, float, float, float, float]) -> None:
        """Continue from a state returned by :meth:`state` (bumpless re-tuning)."""
        self._zi, self._zl, self._zr1, self._zr2, self._excess = (float(x) for x in state)

    def step_checked(self, error: float) -> float:
        """Like :meth:`step`, but reject a non-finite error with ``ValueError``."""
        return self.step(require_finite('error', error))
