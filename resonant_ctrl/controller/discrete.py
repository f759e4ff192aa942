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
#: Largest error magnitude [rad of motor angle] that :meth:`DiscreteController.step` is
#: specified for: any sequence of finite errors within it gives finite, saturated outputs.
#: :meth:`DiscreteController.step_checked` rejects larger ones; the nodes reject joint angles
#: beyond :data:`resonant_ctrl.monitoring.VALUE_LIMIT`, which keeps ``N (q_d - q)`` within it.
MAX_ERROR = 1e9


def _saturated_mode_spectral_radius(discrete: DiscreteResonant, k_aw: float) -> float:
    """Spectral radius of the integrator and resonant branches in the back-calculation loop."""
    # M(z) = integrator + resonant sections; while saturated, x = e + k_aw (u - v) with u held:
    # the branches see the loop 1 / (1 + k_aw z⁻¹ M(z)) (the correction acts one step later).
    marginal = [discrete.integrator, discrete.resonant, *discrete.harmonics]
    dens = [np.array([1.0, m.a1, m.a2]) for m in marginal]
    m_den = np.array([1.0])
    for den in dens:
        m_den = np.convolve(m_den, den)
    m_num = np.zeros(len(m_den))
    for i, section in enumerate(marginal):
        term = np.array([section.b0, section.b1, section.b2])
        for j, den in enumerate(dens):
            if j != i:
                term = np.convolve(term, den)
        m_num = m_num + term
    # In powers of z: den(z) + k_aw z⁻¹ num(z), both as z⁻¹ polynomials.
    char = np.concatenate([m_den, [0.0]]) + k_aw * np.concatenate([[0.0], m_num])
    return float(np.max(np.abs(np.roots(np.trim_zeros(char, 'b')))))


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
        '_harmonics', '_zh',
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
        # Higher harmonics (resonant sections with a2 = 1): generic loop, empty for the paper.
        self._harmonics = [(h.b0, h.b1, h.b2, h.a1) for h in discrete.harmonics]
        self.reset()

    def reset(self) -> None:
        """Zero all states."""
        self._zi = 0.0
        self._zl = 0.0
        self._zr1 = 0.0
        self._zr2 = 0.0
        self._excess = 0.0
        self._saturated = False
        self._zh = [[0.0, 0.0] for _ in self._harmonics]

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
        if self._harmonics:
            outputs = [h[0] * xa + z[0] for h, z in zip(self._harmonics, self._zh)]
            v += sum(outputs)
        limit = self.voltage_limit
        u = limit if v > limit else (-limit if v < -limit else v)
        self._saturated = u != v
        self._zl = self._lb1 * error - self._la1 * yl
        if not (self._conditional and self._saturated and error * v > 0.0):
            # The integrator has a1 = -1 and the resonant section a2 = 1 exactly.
            self._zi = self._ib1 * xa + yi
            self._zr1 = self._rb1 * xa - self._ra1 * yr + self._zr2
            self._zr2 = self._rb2 * xa - yr
            if self._harmonics:
                for (b0, b1, b2, a1), z, y in zip(self._harmonics, self._zh, outputs):
                    z[0] = b1 * xa - a1 * y + z[1]
                    z[1] = b2 * xa - y
        self._excess = u - v
        return u

    def state(self) -> tuple[float, ...]:
        """Return a snapshot of the section states and the anti-windup excess."""
        return (self._zi, self._zl, self._zr1, self._zr2, self._excess) + tuple(
            x for z in self._zh for x in z)

    def load_state(self, state: tuple[float, ...]) -> None:
        """Continue from a state returned by :meth:`state` (bumpless re-tuning)."""
        self._zi, self._zl, self._zr1, self._zr2, self._excess = (float(x) for x in state[:5])
        rest = [float(x) for x in state[5:]]
        for index, z in enumerate(self._zh):
            z[:] = rest[2 * index:2 * index + 2] or [0.0, 0.0]

    def step_checked(self, error: float) -> float:
        """
        Like :meth:`step`, but validate the error first.

        Raises
        ------
        ValueError
            If ``error`` is not a finite number of magnitude <= :data:`MAX_ERROR`.

        """
        error = require_finite('error', error)
        if abs(error) > MAX_ERROR:
            raise ValueError(f'error must be within +-{MAX_ERROR:g} rad, got {error!r}')
        return self.step(error)

    def unsaturated_output(self, error: float) -> float:
        """Return the output before saturation that :meth:`step` would give (no state change)."""
        xa = error + self.tracking_gain * self._excess
        v = (self._ib0 + self._rb0) * xa + self._lb0 * error + self._zi + self._zl + self._zr1
        for h, z in zip(self._harmonics, self._zh):
            v += h[0] * xa + z[0]
        return v

    def match_output(self, error: float, target: float) -> None:
        """
        Shift the lag state so that the next ``step(error)`` gives ``target`` before saturation.

        Bumpless transfer: the difference goes into the first-order lag, the only strictly
        stable branch, so it fades by the lag pole ``-a1`` (0.56 per step for the paper's
        design: ~2 ms) instead of staying in the integrator.
        """
        self._zl += target - self.unsaturated_output(error)
