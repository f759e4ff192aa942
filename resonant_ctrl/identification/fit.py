"""
Identify each joint's drive from a recorded experiment: ``K``, ``T``, Coulomb friction, load.

The model is the package's (:class:`resonant_ctrl.sim.MotorModel`,
:class:`resonant_ctrl.controller.MotorPlant`): a DC motor ``K / (s (T s + 1))`` from voltage
to *motor* angle ``theta``, behind a gear ``N`` (joint angle ``q = theta / N``), with the
voltage held over each sample (zero-order hold). Friction and load act as equivalent voltages
at the amplifier, the way ``jointN.friction_voltage`` is defined
(:mod:`resonant_ctrl.controller.friction`)::

    T theta'' + theta' = K (u - V_c sign(theta') - L(q)),
    L(q) = load_offset + load_cos cos(q) + load_sin sin(q)        (optional)

so at the joint ``T q'' + q' = (K / N) (u - ...)``: the joint-side gain is ``K / N``, and the
identified ``K`` is the motor-side gain the parameters ``jointN.K`` hold, for the
``gear_ratio`` given. A Coulomb friction torque ``tau_c`` at the joint is ``V_c = tau_c T /
(N K J_m)``. Viscous friction at the joint (MuJoCo's ``rigid.viscous_friction`` ``b``) is no
separate term: it adds to the motor's own damping ``N^2 J_m / T``, and the identified ``K`` and
``T`` are the effective ones, ``K / (1 + beta)`` and ``T / (1 + beta)``, ``beta = b T / (N^2
J_m)`` (what the controller design needs).

The friction is Coulomb friction with sticking (breakaway at ``V_c``), solved exactly within
each sample: the speed relaxes towards ``K (u - V_c s - L)``; when it reaches zero inside a
sample the joint sticks for the rest of it if ``|u - L| <= V_c``, and else moves on the other
way. The load is evaluated at the angle at the start of each sample.

The method (:func:`identify_joint`):

1. Excitation checks on the record (motion, voltage variation, velocity reversals, range of
   ``q``); what they rule out is reported in ``not_identified`` with the reason.
2. An initial estimate by linear least squares on the exact ZOH difference equation of the
   position increments ``d_k = theta_{k+1} - theta_k`` (integer counts of a quantised encoder
   are fine: no velocity is differentiated)::

       d_{k+1} = a d_k + b0 v_{k+1} + b1 v_k,    v = u - V_c s - L,   a = exp(-ts / T),
       b0 = K (ts - T (1 - a)),   b1 = K (T (1 - a)^2 - a (ts - T (1 - a))),

   on the samples away from velocity reversals (where ``s`` is constant).
3. Output-error refinement (``scipy.optimize.least_squares``): the model above is simulated
   from the voltages and its initial angle and speed, and the joint-angle error against the
   measurement is minimised over ``K``, ``T``, ``V_c``, the load terms and the initial state.
4. Confidence intervals from the Jacobian at the optimum, ``cov = s^2 (J^T J)^-1`` with ``s^2``
   the residual variance and Student's ``t`` quantile; a quantity whose interval is wider than
   ``max_relative_error`` of its value is reported as not identified (the information matrix
   is ill-conditioned for it). The intervals assume a white residual (true of encoder
   quantisation over many counts, not of an unmodelled effect: see ``notes``).

No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from resonant_ctrl.identification.coupling import chain_regressors
from resonant_ctrl.sim.motor import zoh_coefficients
from resonant_ctrl.validation import require_positive
# scipy.optimize, .signal and .stats are imported in the functions that use them: every node
# and every resonant-ctrl command load this module (through the package and the identify
# command's parser), and only a fit needs them (0.6 s more at each start otherwise).

__all__ = ['COUPLING_PREFIX', 'Estimate', 'FRICTIONS', 'identify_joint', 'identify_joints',
           'JointIdentification', 'LOADS', 'merged_settings', 'shared_settings',
           'simulate_joint', 'simulate_soft_joint']

#: Load models: none, a constant equivalent voltage, or gravity ``c0 + c1 cos q + c2 sin q``.
LOADS = ('none', 'constant', 'gravity')

#: Friction models: none, Coulomb with sticking, or a soft friction (Coulomb's limit reached
#: over a width ``v_th`` of ``qdot + lead qddot``: the shape of the feedforward
#: ``friction_shape: linear``, :mod:`resonant_ctrl.controller.friction`).
FRICTIONS = ('none', 'coulomb', 'soft')

#: Prefix of the estimates of the coupling inputs' coefficients.
COUPLING_PREFIX = 'coupling.'

#: Sub-steps per sample of the soft friction's simulation (its regime is chosen at each).
SOFT_SUBSTEPS = 4

#: The extended coupling inputs are kept when they lower a joint's residual by this fraction.
EXTENDED_GAIN = 0.1
#: Residual evaluations the output-error fit may take.
MAX_EVALUATIONS = 200

#: Units of the identified quantities.
UNITS = {'K': 'rad/(V s)', 'T': 's', 'friction_voltage': 'V', 'load_offset': 'V',
         'load_cos': 'V', 'load_sin': 'V', 'friction_lead': 's', 'friction_velocity': 'rad/s'}

#: Fewest encoder counts the joint must travel for anything to be identified.
MIN_COUNTS = 20
#: Smallest range of ``q`` [rad] over which ``cos q`` and ``sin q`` are told from a constant.
MIN_GRAVITY_RANGE = 0.2
#: Fewest velocity reversals for the Coulomb friction to be told from a constant load.
MIN_REVERSALS = 2
#: Half-width of the centred difference that gives the velocity sign [samples].
_SIGN_WINDOW = 3


@dataclass(frozen=True)
class Estimate:
    """
    One identified quantity with its confidence interval.

    Attributes
    ----------
    value
        The estimate.
    low, high
        The confidence interval (``confidence`` of :class:`JointIdentification`).
    std
        Its standard error.
    unit
        The unit.

    """

    value: float
    low: float
    high: float
    std: float
    unit: str = ''

    @property
    def interval(self) -> tuple[float, float]:
        """Return ``(low, high)``."""
        return self.low, self.high

    def contains(self, value: float) -> bool:
        """Return whether ``value`` lies in the confidence interval."""
        return self.low <= value <= self.high

    @property
    def relative_half_width(self) -> float:
        """Return ``(high - low) / (2 |value|)`` (``inf`` for a zero estimate)."""
        return (0.5 * (self.high - self.low) / abs(self.value) if self.value
                else math.inf)


@dataclass(frozen=True)
class JointIdentification:
    """
    What :func:`identify_joint` found for one joint.

    Attributes
    ----------
    joint
        The joint's parameter prefix (``joint1``).
    gear_ratio
        The gear ratio ``N`` the motor-side ``K`` refers to (given, not identified).
    ts
        Sample time of the record [s].
    estimates
        The identified quantities by name: ``K`` [rad/(V s)] and ``T`` [s] of the motor model,
        ``friction_voltage`` ``V_c`` [V], ``load_offset``, ``load_cos``, ``load_sin`` [V].
    not_identified
        The quantities of the model that the record does not determine, each with the reason.
    residual_rms
        RMS of the joint-angle error of the fitted model [rad].
    samples
        Number of samples used.
    confidence
        Confidence level of the intervals.
    notes : tuple[str, ...]
        How the estimate was made, and warnings.

    """

    joint: str
    gear_ratio: float
    ts: float
    estimates: Mapping[str, Estimate]
    not_identified: Mapping[str, str]
    residual_rms: float
    samples: int
    confidence: float = 0.95
    notes: tuple[str, ...] = field(default=())

    def value(self, name: str) -> float:
        """
        Return an identified value.

        Raises
        ------
        KeyError
            If ``name`` was not identified; the message gives the reason.

        """
        if name in self.estimates:
            return self.estimates[name].value
        reason = self.not_identified.get(name, 'not part of the fitted model')
        raise KeyError(f'{self.joint}.{name} was not identified: {reason}')

    @property
    def identified(self) -> bool:
        """Return whether both ``K`` and ``T`` were identified."""
        return 'K' in self.estimates and 'T' in self.estimates

    def settings(self) -> dict[str, float]:
        """
        Return the parameter-file settings of what was identified.

        ``jointN.K`` and ``jointN.T`` (as :class:`resonant_ctrl.controller.MotorPlant` and the
        controller's parameters define them, for this ``gear_ratio``) when both were
        identified, and ``jointN.friction_voltage`` (clipped at 0, the parameter's range) when
        the friction was. The load terms have no parameter and are not included.
        """
        out: dict[str, float] = {}
        if self.identified:
            out[f'{self.joint}.K'] = self.estimates['K'].value
            out[f'{self.joint}.T'] = self.estimates['T'].value
        if 'friction_voltage' in self.estimates:
            out[f'{self.joint}.friction_voltage'] = max(
                0.0, self.estimates['friction_voltage'].value)
        if self.soft:
            out[f'{self.joint}.friction_velocity'] = self.estimates['friction_velocity'].value
        return out

    @property
    def soft(self) -> bool:
        """Return whether a soft friction's ``V_c``, lead and ``v_th`` were all identified."""
        return all(name in self.estimates
                   for name in ('friction_voltage', 'friction_lead', 'friction_velocity'))

    def summary(self) -> str:
        """Return a few lines for a log or a terminal."""
        lines = [f'{self.joint}: {self.samples} samples, ts = {self.ts:g} s, N = '
                 f'{self.gear_ratio:g}, residual {self.residual_rms:.3g} rad RMS']
        for name, estimate in self.estimates.items():
            lines.append(f'  {name} = {estimate.value:.6g} {estimate.unit} '
                         f'[{estimate.low:.6g}, {estimate.high:.6g}] '
                         f'({self.confidence:.0%})')
        for name, reason in self.not_identified.items():
            lines.append(f'  {name}: not identified: {reason}')
        return '\n'.join(lines)


def merged_settings(results: Sequence[JointIdentification]) -> dict[str, float]:
    """Return the settings of all joints in one mapping (:meth:`JointIdentification.settings`)."""
    out: dict[str, float] = {}
    for result in results:
        out.update(result.settings())
    return out


def shared_settings(results: Sequence[JointIdentification]) -> dict[str, float | str]:
    """
    Return the controller settings that all joints share: the soft friction's feedforward.

    When every joint with a friction estimate has a soft friction identified:
    ``friction_shape: linear`` and ``friction_lead`` = the joints' mean lead plus one sample
    (the feedforward's setpoint velocity is a backward difference, half a sample late, and its
    voltage is held over the next sample: :mod:`resonant_ctrl.controller.friction`). Else
    nothing (the feedforward keeps its ``tanh`` shape).
    """
    with_friction = [r for r in results if 'friction_voltage' in r.estimates]
    if not with_friction or not all(r.soft for r in with_friction):
        return {}
    lead = sum(r.estimates['friction_lead'].value for r in with_friction) / len(with_friction)
    return {'friction_shape': 'linear', 'friction_lead': lead + with_friction[0].ts}


def simulate_joint(voltage: ArrayLike, gain: float, time_constant: float, gear_ratio: float,
                   ts: float, friction_voltage: float = 0.0,
                   load: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   position: float = 0.0, velocity: float = 0.0) -> NDArray[np.float64]:
    """
    Return the joint angles ``q_k`` of the identification model driven by ``voltage`` [rad].

    ``q_0 = position``, ``q_{k+1}`` follows ``u_k`` held over sample ``k``; the model is the
    module's (exact ZOH of ``K / (s (T s + 1))``, Coulomb friction with sticking solved
    exactly in each sample, the load at the angle at the start of each sample).

    Parameters
    ----------
    voltage
        ``u_k`` [V], shape ``(n,)``.
    gain, time_constant, gear_ratio, ts
        ``K`` [rad/(V s)], ``T`` [s], ``N``, sample time [s].
    friction_voltage
        ``V_c`` [V].
    load
        ``(load_offset, load_cos, load_sin)`` [V].
    position, velocity
        Joint angle [rad] and velocity [rad/s] at the start.

    """
    u = np.asarray(voltage, dtype=float).reshape(-1)
    theta = _simulate(u, gain, time_constant, friction_voltage, load, gear_ratio,
                      gear_ratio * position, gear_ratio * velocity, ts)
    return theta / gear_ratio


def _simulate(u: NDArray[np.float64], gain: float, time_constant: float, vc: float,
              load: tuple[float, float, float], ratio: float, theta0: float, omega0: float,
              ts: float) -> NDArray[np.float64]:
    """Return the motor angles ``theta_k`` (``theta_0 = theta0``) of the model [rad]."""
    from scipy.signal import lfilter
    a12, alpha, c2, one_minus = zoh_coefficients(1.0, time_constant, ts)
    g0, gc, gs = load
    n = u.size
    if vc == 0.0 and gc == 0.0 and gs == 0.0:
        # Linear: omega_{k+1} = alpha omega_k + (1 - alpha) K v_k, vectorised.
        v = gain * (u - g0)
        speeds = np.empty(n + 1)
        speeds[0] = omega0
        speeds[1:], _ = lfilter([one_minus], [1.0, -alpha], v, zi=[alpha * omega0])
        out = np.empty(n)
        out[0] = theta0
        np.cumsum(a12 * speeds[:n - 1] + c2 * v[:n - 1], out=out[1:])
        out[1:] += theta0
        return out
    values = u.tolist()
    out_list = [0.0] * n
    theta, omega = float(theta0), float(omega0)
    inv_ratio = 1.0 / ratio
    gravity = gc != 0.0 or gs != 0.0
    cos, sin, log1p, expm1 = math.cos, math.sin, math.log1p, math.expm1
    for k in range(n):
        out_list[k] = theta
        v = values[k] - g0
        if gravity:
            q = theta * inv_ratio
            v -= gc * cos(q) + gs * sin(q)
        if omega > 0.0:
            s = 1.0
        elif omega < 0.0:
            s = -1.0
        elif v > vc:
            s = 1.0
        elif v < -vc:
            s = -1.0
        else:
            continue                                    # stuck over the whole sample
        w = gain * (v - vc * s)                          # the speed it relaxes towards
        new = w + (omega - w) * alpha
        if new * s >= 0.0:
            theta += a12 * omega + c2 * w
            omega = new
            continue
        # The speed reaches zero at t* inside the sample: theta gains w t* + T omega.
        tstar = time_constant * log1p(-omega / w)
        theta += w * tstar + time_constant * omega
        rest = ts - tstar
        if v > vc:
            s = 1.0
        elif v < -vc:
            s = -1.0
        else:
            omega = 0.0                                 # sticks for the rest of the sample
            continue
        w = gain * (v - vc * s)
        decay = -expm1(-rest / time_constant)
        theta += w * (rest - time_constant * decay)
        omega = w * decay
    return np.array(out_list)


def simulate_soft_joint(voltage: ArrayLike, gain: float, time_constant: float,
                        gear_ratio: float, ts: float, friction_voltage: float,
                        friction_lead: float, friction_velocity: float,
                        load: tuple[float, float, float] = (0.0, 0.0, 0.0),
                        position: float = 0.0, velocity: float = 0.0) -> NDArray[np.float64]:
    """
    Return the joint angles ``q_k`` of the model with a soft friction [rad].

    The friction voltage is ``V_c sat((qdot + lead qddot) / v_th)``: MuJoCo's ``frictionloss``
    and any friction whose force is a stiff but finite function of the velocity near zero
    (:mod:`resonant_ctrl.controller.friction`). The acceleration it depends on is solved
    implicitly (the friction is a monotone function of it); the regime is chosen at each of
    :data:`SOFT_SUBSTEPS` sub-steps of a sample and integrated exactly within it.

    Parameters
    ----------
    voltage, gain, time_constant, gear_ratio, ts, load, position, velocity
        As :func:`simulate_joint`.
    friction_voltage
        ``V_c`` [V], >= 0.
    friction_lead
        ``lead`` [s], >= 0.
    friction_velocity
        ``v_th`` at the joint [rad/s], > 0.

    """
    u = np.asarray(voltage, dtype=float).reshape(-1)
    require_positive('friction_velocity', friction_velocity, 'rad/s')
    theta = _simulate_soft(u, gain, time_constant, friction_voltage, friction_lead,
                           gear_ratio * friction_velocity, load, gear_ratio,
                           gear_ratio * position, gear_ratio * velocity, ts)
    return theta / gear_ratio


def _simulate_soft(u: NDArray[np.float64], gain: float, time_constant: float, vc: float,
                   lead: float, width: float, load: tuple[float, float, float], ratio: float,
                   theta0: float, omega0: float, ts: float) -> NDArray[np.float64]:
    """
    Return the motor angles of the soft-friction model (``width``: ``v_th`` at the motor).

    Within ``|omega + lead omega'| < width`` the model ``T omega' + omega = K (u - V_c (omega
    + lead omega') / width)`` is first order with gain ``K / (1 + kappa)`` and time constant
    ``(T + kappa lead) / (1 + kappa)``, ``kappa = K V_c / width``; outside, the friction is
    ``+-V_c``.
    """
    g0, gc, gs = load
    h = ts / SOFT_SUBSTEPS
    kappa = gain * vc / width
    stiff = time_constant + kappa * lead
    linear_tau = stiff / (1.0 + kappa)
    decay_linear, decay_free = math.exp(-h / linear_tau), math.exp(-h / time_constant)
    gain_linear = gain / (1.0 + kappa)
    rise_linear = linear_tau * (1.0 - decay_linear)
    rise_free = time_constant * (1.0 - decay_free)
    n = u.size
    out = [0.0] * n
    values = u.tolist()
    theta, omega = float(theta0), float(omega0)
    inv_ratio, inv_width = 1.0 / ratio, 1.0 / width
    gravity = gc != 0.0 or gs != 0.0
    cos, sin = math.cos, math.sin
    for k in range(n):
        out[k] = theta
        v = values[k] - g0
        if gravity:
            q = theta * inv_ratio
            v -= gc * cos(q) + gs * sin(q)
        drive = gain * v
        for _ in range(SOFT_SUBSTEPS):
            x = (omega + lead * (drive - (1.0 + kappa) * omega) / stiff) * inv_width
            if -1.0 <= x <= 1.0:
                w = gain_linear * v
                theta += w * h + (omega - w) * rise_linear
                omega = w + (omega - w) * decay_linear
            else:
                w = drive - gain * vc if x > 0.0 else drive + gain * vc
                theta += w * h + (omega - w) * rise_free
                omega = w + (omega - w) * decay_free
    return np.array(out)


def _fit_soft_shape(u: NDArray[np.float64], theta: NDArray[np.float64], ratio: float, ts: float,
                    gain: float, time_constant: float, vc: float,
                    load: tuple[float, float, float], window: tuple[int, int],
                    guess: tuple[float, float],
                    ) -> tuple[NDArray[np.float64], NDArray[np.float64], float, int]:
    """
    Fit the soft friction's lead and ``v_th`` (joint side) with the rest of the model fixed.

    Over ``window`` (sample indices), with its own initial angle and speed, from a few starts
    (``guess``, the fit over the whole record, and a grid: the cost has local minima); return
    ``(lead, v_th)``, their covariance, the residual RMS
    [rad] and the correlation length of the residual [samples].
    """
    from scipy.optimize import least_squares
    a, b = window
    segment, measured = u[a:b], theta[a:b]
    speed = float(np.sqrt(np.mean(np.diff(measured) ** 2))) / ts / ratio
    speed = max(speed, 1e-9)

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        lead, width, theta0, omega_start = x
        if not (lead >= 0.0 and width > 0.0):
            return np.full(measured.size, 1e6)
        simulated = _simulate_soft(segment, gain, time_constant, vc, lead, ratio * width,
                                   load, ratio, theta0, omega_start, ts)
        return (simulated - measured) / ratio

    omega_start = (measured[min(2, measured.size - 1)] - measured[0]) / (2.0 * ts)
    best = None
    starts = [guess] + [(lead, width) for lead in (2.0 * ts, 10.0 * ts)
                        for width in (1e-3 * speed, 1e-2 * speed)]
    for lead, width in starts:
        x0 = np.array([max(lead, 0.0), max(width, 1e-6 * speed), measured[0], omega_start])
        solution = least_squares(residual, x0, x_scale=np.array([ts, x0[1], 1e-3, 1.0]),
                                 bounds=([0.0, 1e-6 * speed, -np.inf, -np.inf], np.inf),
                                 method='trf', max_nfev=100)
        if best is None or solution.cost < best.cost:
            best = solution
    assert best is not None
    jac = np.asarray(best.jac, dtype=float)
    fun = np.asarray(best.fun, dtype=float)
    s2 = float(fun @ fun) / max(fun.size - jac.shape[1], 1)
    covariance, lags = _covariance(jac, fun, s2, 0)
    return (np.asarray(best.x[:2], dtype=float), covariance[:2, :2],
            math.sqrt(float(fun @ fun) / fun.size), lags)


def _velocity_signs(theta: NDArray[np.float64], threshold: float) -> NDArray[np.float64]:
    """Return the sign of the speed at each sample (0 where it is within the resolution)."""
    n = theta.size
    w = _SIGN_WINDOW
    padded = np.concatenate((np.full(w, theta[0]), theta, np.full(w, theta[-1])))
    difference = (padded[2 * w:] - padded[:n]) / (2 * w)
    signs = np.sign(difference)
    signs[np.abs(difference) <= threshold] = 0.0
    return signs


def _reversals(signs: NDArray[np.float64], run: int = 3) -> int:
    """Count the sign changes between runs of at least ``run`` samples of one sign."""
    count, last, length, current = 0, 0.0, 0, 0.0
    for value in signs.tolist():
        if value == current:
            length += 1
        else:
            current, length = value, 1
        if current != 0.0 and length == run:
            if last != 0.0 and current != last:
                count += 1
            last = current
    return count


def _not_identified_all(joint: str, gear_ratio: float, ts: float, names: Sequence[str],
                        reason: str, samples: int, confidence: float,
                        notes: list[str]) -> JointIdentification:
    return JointIdentification(joint, gear_ratio, ts, {}, {name: reason for name in names},
                               math.nan, samples, confidence, tuple(notes))


def identify_joint(time: ArrayLike, voltage: ArrayLike, position: ArrayLike,
                   gear_ratio: float, joint: str = 'joint1', friction: str = 'coulomb',
                   load: str = 'none', resolution: float | None = None,
                   confidence: float = 0.95, max_relative_error: float = 0.5,
                   coupling: Mapping[str, ArrayLike] | None = None,
                   shape_window: tuple[int, int] | None = None) -> JointIdentification:
    """
    Identify one joint's drive from a record of its voltage and measured angle.

    Parameters
    ----------
    time
        Sample times ``t_k`` [s], uniform (the sample time is their mean step).
    voltage
        ``u_k`` [V], the voltage applied (held) from ``t_k`` to ``t_{k+1}``.
    position
        ``q_k`` [rad], the measured joint angle at ``t_k`` (before ``u_k`` acts).
    gear_ratio
        ``N`` (motor angle / joint angle): the identified ``K`` is the motor-side gain.
    joint
        Prefix of the settings (``joint1``).
    friction
        :data:`FRICTIONS`: ``'none'``, ``'coulomb'`` (with sticking) or ``'soft'``: first the
        Coulomb model, then, with its ``K``, ``T``, ``V_c``, load and coupling, the lead and
        ``v_th`` of ``V_c sat((qdot + lead qddot) / v_th)`` over ``shape_window``.
    load
        :data:`LOADS`: ``'none'``, ``'constant'`` (an equivalent-voltage offset) or
        ``'gravity'`` (``load_offset + load_cos cos q + load_sin sin q``).
    resolution
        One encoder count at the joint [rad] (``2 pi / (counts N)`` for an encoder of
        ``counts`` per motor revolution); inferred from the smallest non-zero step of
        ``position`` when omitted.
    confidence
        Confidence level of the intervals, in ``(0, 1)``.
    max_relative_error
        A quantity whose interval half-width exceeds this fraction of its value (for the
        friction and load voltages: of at least 1 % of the RMS voltage) is reported as not
        identified.
    coupling
        Named inputs of the same length (e.g. the other joints' accelerations:
        :func:`resonant_ctrl.identification.coupling.chain_regressors`) whose fitted multiples
        act as equivalent voltages; their coefficients are the ``coupling.NAME`` estimates.
    shape_window
        ``(first, end)`` samples over which the soft friction's shape is fitted (the whole
        record when omitted): stretches where the joints reverse as in the runs the
        feedforward is for (a tracking run's), not an excitation's fast reversals.

    Returns
    -------
    JointIdentification
        The estimates, what is not identifiable and why, the residual and notes.

    Raises
    ------
    ValueError
        If the arrays disagree in length, hold non-finite values or fewer than 50 samples, the
        time stamps are not uniform, or a parameter is out of its range.

    """
    t = np.asarray(time, dtype=float).reshape(-1)
    u = np.asarray(voltage, dtype=float).reshape(-1)
    q = np.asarray(position, dtype=float).reshape(-1)
    ratio = require_positive('gear_ratio', gear_ratio)
    if not (t.size == u.size == q.size):
        raise ValueError(f'{joint}: time, voltage and position must have the same length, got '
                         f'{t.size}, {u.size} and {q.size}')
    n = t.size
    if n < 50:
        raise ValueError(f'{joint}: at least 50 samples are needed, got {n}')
    for name, values in (('time', t), ('voltage', u), ('position', q)):
        if not np.all(np.isfinite(values)):
            raise ValueError(f'{joint}: {name} must be finite everywhere')
    steps = np.diff(t)
    ts = float(np.mean(steps))
    if not ts > 0.0 or float(np.max(np.abs(steps - ts))) > 1e-3 * ts:
        raise ValueError(f'{joint}: time stamps must be uniform (ZOH samples), got steps from '
                         f'{float(np.min(steps)):g} to {float(np.max(steps)):g} s')
    if load not in LOADS:
        raise ValueError(f'{joint}: load must be one of {LOADS}, got {load!r}')
    if not 0.0 < confidence < 1.0:
        raise ValueError(f'{joint}: confidence must be in (0, 1), got {confidence!r}')
    if not max_relative_error > 0.0:
        raise ValueError(f'{joint}: max_relative_error must be > 0, got {max_relative_error!r}')
    if friction not in FRICTIONS:
        raise ValueError(f'{joint}: friction must be one of {FRICTIONS}, got {friction!r}')
    inputs = {name: np.asarray(values, dtype=float).reshape(-1)
              for name, values in (coupling or {}).items()}
    for name, values in inputs.items():
        if values.size != n or not np.all(np.isfinite(values)):
            raise ValueError(f'{joint}: coupling input {name!r} must be {n} finite values, got '
                             f'{values.size}' + ('' if values.size != n else ' (not finite)'))
    if shape_window is not None and not 0 <= shape_window[0] <= shape_window[1] - 50 <= n - 50:
        raise ValueError(f'{joint}: shape_window must be (first, end) samples with at least 50 '
                         f'inside 0..{n}, got {shape_window!r}')

    names = ['K', 'T'] + (['friction_voltage'] if friction != 'none' else [])
    names += ['friction_lead', 'friction_velocity'] if friction == 'soft' else []
    names += {'none': [], 'constant': ['load_offset'],
              'gravity': ['load_offset', 'load_cos', 'load_sin']}[load]
    notes: list[str] = []
    if resolution is None:
        nonzero = np.abs(np.diff(q))
        nonzero = nonzero[nonzero > 0.0]
        res = float(np.min(nonzero)) if nonzero.size else 0.0
        notes.append(f'resolution inferred from the data: {res:.3g} rad at the joint')
    else:
        res = require_positive('resolution', resolution, 'rad')
    span = float(np.max(q) - np.min(q))
    floor = max(MIN_COUNTS * res, 1e-9)
    if span <= floor:
        reason = (f'the joint hardly moved: its angle spans {span:.3g} rad, less than '
                  f'{floor:.3g} rad ({MIN_COUNTS} counts of {res:.3g} rad, at least 1e-9 rad); '
                  'raise the amplitude (above the friction) or check the drive')
        return _not_identified_all(joint, ratio, ts, names, reason, n, confidence, notes)
    spread = float(np.std(u))
    if spread <= 1e-9 + 1e-6 * float(np.max(np.abs(u))):
        reason = (f'the voltage is constant ({float(np.mean(u)):.4g} V): a constant input '
                  'shows only the speed K (u - V_c - L), which cannot be split into the gain, '
                  'time constant and friction; use an excitation (chirp, prbs, steps)')
        return _not_identified_all(joint, ratio, ts, names, reason, n, confidence, notes)

    not_identified: dict[str, str] = {}
    theta = ratio * q
    signs = _velocity_signs(theta, 2.0 * ratio * res / (2 * _SIGN_WINDOW) + 1e-15)
    reversals = _reversals(signs)
    notes.append(f'{reversals} velocity reversals')
    model_friction = friction != 'none'
    if model_friction and reversals < MIN_REVERSALS:
        if friction == 'soft':
            for name in ('friction_lead', 'friction_velocity'):
                not_identified[name] = 'no Coulomb friction identified (friction_voltage)'
        not_identified['friction_voltage'] = (
            f'{reversals} velocity reversal(s) (needs {MIN_REVERSALS}): without reversals '
            'Coulomb friction is a constant voltage, indistinguishable from a load offset; it '
            'is fitted as load_offset instead')
        model_friction = False
        if load == 'none':
            load = 'constant'
            names.append('load_offset')
    model_load = load
    q_range = span
    if load == 'gravity' and q_range < MIN_GRAVITY_RANGE:
        reason = (f'q varies over only {q_range:.3g} rad (needs {MIN_GRAVITY_RANGE} rad): '
                  'cos(q) and sin(q) cannot be told from a constant; fitted as load_offset')
        not_identified['load_cos'] = reason
        not_identified['load_sin'] = reason
        model_load = 'constant'
    fitted = ['K', 'T'] + (['friction_voltage'] if model_friction else [])
    fitted += {'none': [], 'constant': ['load_offset'],
               'gravity': ['load_offset', 'load_cos', 'load_sin']}[model_load]
    soft = friction == 'soft' and model_friction
    fitted[3:3] = ['friction_lead', 'friction_velocity'] if soft else []
    fitted += [COUPLING_PREFIX + name for name in inputs]
    rows = np.array(list(inputs.values())).reshape(len(inputs), n)

    initial = _initial_estimate(u, theta, q, signs, ts, model_friction, model_load)
    notes.append('initial linear least squares: ' + ', '.join(
        f'{name} = {value:.6g}' for name, value in initial.items()))
    if not (initial['T'] > 0.0 and math.isfinite(initial['K']) and initial['K'] != 0.0):
        reason = ('the linear least-squares fit gives no stable first-order speed response '
                  f'(K = {initial["K"]:.3g}, T = {initial["T"]:.3g}): the record does not '
                  'excite the motor dynamics, or the model does not fit it')
        return _not_identified_all(joint, ratio, ts, names, reason, n, confidence, notes)

    if soft:
        speed = float(np.sqrt(np.mean(np.diff(q) ** 2))) / ts
        initial['friction_lead'] = 5.0 * ts
        initial['friction_velocity'] = max(1e-3 * speed, 1e-9)
    solved, jp, expand, residual, converged = _output_error(u, theta, ratio, ts, initial,
                                                            fitted, signs, rows)
    if not converged:
        notes.append(f'output-error fit: stopped after {MAX_EVALUATIONS} evaluations, its cost '
                     'still falling (a long, flat valley): the estimates are its last point')
    optimum: dict[str, float] = dict(zip(fitted + ['theta0', 'omega0'], solved.tolist()))
    # The initial angle and speed are nuisance parameters: one the record does not depend on
    # (the joint sticks at the first sample, and the speed it started with is lost) is left
    # out of the covariance instead of making every parameter's information matrix singular.
    labels = {jp.shape[1] - 2: 'angle', jp.shape[1] - 1: 'speed'}
    unseen = [column for column in labels if not np.any(jp[:, column])]
    if unseen:
        notes.append(f'the record does not depend on the initial '
                     f'{" and ".join(labels[c] for c in unseen)}: left out of the covariance')
        jp, expand = np.delete(jp, unseen, axis=1), np.delete(expand, unseen, axis=1)
    dof = n - jp.shape[1]
    s2 = float(residual @ residual) / max(dof, 1)
    from scipy.stats import t as student_t
    quantile = float(student_t.ppf(0.5 * (1.0 + confidence), max(dof, 1)))
    # Covariance of the parameters fitted from the column-normalised Jacobian (conditioning),
    # then of the physical ones.
    norms = np.linalg.norm(jp, axis=0)
    norms[norms == 0.0] = 1.0
    singular = np.linalg.svd(jp / norms, compute_uv=False)
    condition = float(singular[0] / singular[-1]) if singular[-1] > 0.0 else math.inf
    notes.append(f'output-error fit: condition number of the normalised Jacobian '
                 f'{condition:.3g}')
    changes = np.flatnonzero(np.diff(q) != 0.0)
    edges = np.concatenate(([-1], changes, [n - 1]))
    hold = int(np.max(np.diff(edges))) if edges.size > 1 else n
    covariance, lags = _covariance(jp / norms, residual, s2, hold if hold > 1 else 0)
    if res > 0.0:
        grid = _quantisation_covariance(jp / norms, theta + ratio * residual, ratio * res,
                                        ratio)
        if np.all(np.diag(covariance) > 0.0):
            scale = np.sqrt(np.maximum(np.diag(grid), np.diag(covariance))
                            / np.diag(covariance))
            covariance = covariance * np.outer(scale, scale)
        else:  # an exact fit (no residual): the rounding alone
            covariance = covariance + grid
    covariance = expand @ (covariance / np.outer(norms, norms)) @ expand.T
    notes.append(f'covariance: residual correlated over {lags} samples (Newey-West sandwich '
                 'with Bartlett weights; s^2 (J^T J)^-1 for a white residual)')
    estimates: dict[str, Estimate] = {}
    voltage_floor = 0.01 * math.sqrt(float(np.mean(u * u)))
    for index, name in enumerate(fitted):
        value = optimum[name]
        std = math.sqrt(max(float(covariance[index, index]), 0.0))
        half = quantile * std
        if not math.isfinite(condition) or condition > 1e12:
            not_identified[name] = ('the information matrix is singular (condition number '
                                    f'{condition:.3g}): the record does not excite it')
            continue
        if name.startswith(COUPLING_PREFIX):              # a nuisance term: any value
            estimates[name] = Estimate(value, value - half, value + half, std, 'V per unit')
            continue
        # K and T relative to their value; the voltages (friction, load) also against 1 % of
        # the RMS voltage, so that a term that is truly zero is identified as zero.
        reference = (abs(value) if name in ('K', 'T', 'friction_lead', 'friction_velocity')
                     else max(abs(value), voltage_floor))
        if half > max_relative_error * reference:
            not_identified[name] = (
                f'poorly excited: the {confidence:.0%} interval +-{half:.3g} {UNITS[name]} '
                f'exceeds {max_relative_error:.0%} of {abs(value):.3g}'
                + ('' if reference == abs(value) else ' (or of 1 % of the RMS voltage)')
                + ': the information matrix is ill-conditioned for it')
            continue
        estimates[name] = Estimate(value, value - half, value + half, std, UNITS[name])
    rms = math.sqrt(float(residual @ residual) / n)
    quantisation = res / math.sqrt(12.0)
    notes.append(f'residual {rms:.3g} rad RMS at the joint (quantisation alone: '
                 f'{quantisation:.3g} rad)')
    if res > 0.0 and rms > 3.0 * quantisation and rms > 1e-9:
        notes.append('the residual is well above the quantisation: noise or an unmodelled '
                     'effect (delay, backlash, coupling, stiction); the intervals assume a '
                     'white residual and may be too narrow')
    if 'friction_voltage' in estimates and estimates['friction_voltage'].high < 0.0:
        notes.append('the friction estimate is negative: the model does not fit the record '
                     '(friction_voltage setting clipped at 0)')
    if soft and shape_window is not None:
        driven = u - np.array([optimum[COUPLING_PREFIX + name] for name in inputs]) @ rows \
            if inputs else u
        window = shape_window
        for name in ('friction_lead', 'friction_velocity'):
            estimates.pop(name, None)
            not_identified.pop(name, None)
        shape, shape_covariance, shape_rms, shape_lags = _fit_soft_shape(
            driven, theta, ratio, ts, optimum['K'], optimum['T'],
            optimum['friction_voltage'],
            (optimum.get('load_offset', 0.0), optimum.get('load_cos', 0.0),
             optimum.get('load_sin', 0.0)),
            window, (optimum['friction_lead'], optimum['friction_velocity']))
        shape_quantile = float(student_t.ppf(0.5 * (1.0 + confidence),
                                             max(window[1] - window[0] - 4, 1)))
        for index, name in enumerate(('friction_lead', 'friction_velocity')):
            value = float(shape[index])
            std = math.sqrt(max(float(shape_covariance[index, index]), 0.0))
            half = shape_quantile * std
            if half > max_relative_error * value:
                not_identified[name] = (
                    f'poorly excited: the {confidence:.0%} interval +-{half:.3g} {UNITS[name]} '
                    f'exceeds {max_relative_error:.0%} of {value:.3g}: too few or too fast '
                    'velocity reversals in the samples of the shape')
                continue
            estimates[name] = Estimate(value, value - half, value + half, std, UNITS[name])
        notes.append(f'soft friction shape refitted over samples {window[0]}..{window[1]} '
                     f'(the rest as fitted over the record): residual {shape_rms:.3g} rad '
                     f'RMS, correlated over {shape_lags} samples')
    notes.append('K and T are the effective motor-side values (viscous friction at the joint '
                 'is part of them); K / N is the joint-side gain')
    return JointIdentification(joint, ratio, ts, estimates, not_identified, rms, n, confidence,
                               tuple(notes))


def _covariance(jac: NDArray[np.float64], residual: NDArray[np.float64], s2: float,
                hold: int) -> tuple[NDArray[np.float64], int]:
    """
    Return the parameter covariance of a least-squares fit, and the correlation length used.

    ``s^2 (J^T J)^-1`` when the residual is white; when it is correlated (a quantised angle
    that stands still keeps its rounding error, an unmodelled effect) the Newey-West sandwich
    ``H^-1 S H^-1``, ``H = J^T J``, ``S = sum_l w_l sum_k g_k g_{k+l}^T``, ``g_k = J_k r_k``,
    Bartlett weights ``w_l = 1 - |l| / (L + 1)`` over ``L`` lags: twice the lag where the
    residual's autocorrelation stops being significant, and at least twice ``hold``, the
    longest run of samples over which the measurement stood still (its rounding error, and
    the sensitivities, are constant there). Never smaller than the white estimate.
    """
    n = residual.size
    inverse = np.linalg.pinv(jac.T @ jac)
    white = inverse * s2
    centred = residual - residual.mean()
    spectrum = np.fft.rfft(centred, 2 * n)
    autocorrelation = np.fft.irfft(spectrum * np.conj(spectrum))[:n]
    if autocorrelation[0] <= 0.0:
        return np.asarray(white, dtype=float), 0
    autocorrelation /= autocorrelation[0]
    below = np.nonzero(np.abs(autocorrelation[1:]) < 2.0 / math.sqrt(n))[0]
    lags = int(below[0]) if below.size else n // 10
    lags = min(max(2 * lags, 2 * hold), n // 4)
    if lags == 0:
        return np.asarray(white, dtype=float), 0
    middle = _bartlett_sum(jac * residual[:, None], lags)
    sandwich = inverse @ middle @ inverse * (n / max(n - jac.shape[1], 1))
    larger = np.diag(sandwich) >= np.diag(white)
    if not np.all(larger):
        scale = np.sqrt(np.maximum(np.diag(white), np.diag(sandwich))
                        / np.maximum(np.diag(sandwich), 1e-300))
        sandwich = sandwich * np.outer(scale, scale)
    return np.asarray(sandwich, dtype=float), lags


def _bartlett_sum(scores: NDArray[np.float64], lags: int) -> NDArray[np.float64]:
    """
    Return ``sum_{|l| <= lags} (1 - |l| / (lags + 1)) sum_k g_k g_{k+l}^T`` (rows ``g_k``).

    Through the spectrum (zero-padded to twice the length, so no lag wraps round):
    ``sum_l w_l r_ij(l) = (1/M) sum_f conj(G_i(f)) G_j(f) W(f)``, ``W`` the transform of the
    lag window, in ``O(n p^2)`` instead of ``O(n p^2 lags)``.
    """
    size = 2 * scores.shape[0]
    spectra = np.fft.rfft(scores, size, axis=0)
    window = np.zeros(size)
    window[:lags + 1] = 1.0 - np.arange(lags + 1) / (lags + 1.0)
    window[size - lags:] = window[1:lags + 1][::-1]
    weights = np.fft.rfft(window).real
    weights[1:-1] *= 2.0                       # the other half of the spectrum (size is even)
    return np.asarray(np.real(spectra.conj().T @ (weights[:, None] * spectra)) / size,
                      dtype=float)


def _quantisation_covariance(jac: NDArray[np.float64], simulated: NDArray[np.float64],
                             count: float, ratio: float,
                             offsets: int = 32) -> NDArray[np.float64]:
    """
    Return the covariance of the estimate that the encoder's rounding causes, linearised.

    The rounding error is a deterministic function of the angle: while the joint stands still
    or creeps it is constant, and it need not average out the way white noise does. With the
    fitted angle ``theta`` and the encoder grid shifted by ``offsets`` equal fractions of a
    count (the unknown phase of the grid), each rounding error ``e_i`` moves the estimate by
    ``(J^T J)^-1 J^T e_i``; their mean square is the covariance.
    """
    shifts = (np.arange(offsets) + 0.5) / offsets * count
    angles = simulated[:, None] + shifts[None, :]
    errors = (np.round(angles / count) * count - angles) / ratio
    moves = np.linalg.pinv(jac.T @ jac) @ (jac.T @ errors)
    return np.asarray(moves @ moves.T / offsets, dtype=float)


def _initial_estimate(u: NDArray[np.float64], theta: NDArray[np.float64],
                      q: NDArray[np.float64], signs: NDArray[np.float64], ts: float,
                      friction: bool, load: str) -> dict[str, float]:
    """Solve the ZOH difference equation of the increments by linear least squares."""
    d = np.diff(theta)
    rows = np.arange(d.size - 1)                        # d_{k+1} from d_k, u_{k+1}, u_k
    columns = [d[rows], u[rows + 1], u[rows]]
    if friction:
        columns.append(signs[rows])
    if load != 'none':
        columns.append(np.ones(rows.size))
    if load == 'gravity':
        columns += [np.cos(q[rows]), np.sin(q[rows])]
    regressors = np.column_stack(columns)
    target = d[rows + 1]
    valid = np.ones(rows.size, dtype=bool)
    if friction:
        # Away from reversals and sticking the friction's sign is the same over k .. k + 2.
        sign = signs[rows]
        valid = sign != 0.0
        for shift in (-1, 1, 2):
            shifted = np.clip(rows + shift, 0, signs.size - 1)
            valid &= signs[shifted] == sign
        if np.count_nonzero(valid) < 10 * regressors.shape[1]:
            valid = np.ones(rows.size, dtype=bool)
    scale = np.linalg.norm(regressors[valid], axis=0)
    scale[scale == 0.0] = 1.0
    coefficients, *_ = np.linalg.lstsq(regressors[valid] / scale, target[valid], rcond=None)
    coefficients = coefficients / scale
    a = float(coefficients[0])
    b = float(coefficients[1] + coefficients[2])         # b0 + b1 = K (1 - a) ts
    out = {'K': math.nan, 'T': math.nan}
    if 0.0 < a < 1.0 and b != 0.0:
        out['T'] = -ts / math.log(a)
        out['K'] = b / ((1.0 - a) * ts)
    index = 3
    if friction:
        out['friction_voltage'] = -float(coefficients[index]) / b if b else 0.0
        index += 1
    for name in {'none': [], 'constant': ['load_offset'],
                 'gravity': ['load_offset', 'load_cos', 'load_sin']}[load]:
        out[name] = -float(coefficients[index]) / b if b else 0.0
        index += 1
    return out


def _output_error(u: NDArray[np.float64], theta: NDArray[np.float64], ratio: float, ts: float,
                  initial: Mapping[str, float], fitted: Sequence[str],
                  signs: NDArray[np.float64], coupling: NDArray[np.float64],
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64],
                             NDArray[np.float64], bool]:
    """
    Refine by output error; return the optimum, Jacobian, its expansion, residual, converged.

    ``coupling`` holds one row per ``coupling.*`` name of ``fitted`` (in that order): inputs
    whose fitted multiples are subtracted from the voltage. They are fitted as coefficients
    on an orthonormal basis of their span: the inputs of an arm are nearly collinear, and on
    their own the optimiser's path, and its answer, would hang on rounding. The optimum is
    in physical units, in the order of ``fitted`` then ``theta0``, ``omega0``; the Jacobian
    is that of the residual with respect to the parameters fitted (physical units, the basis
    coefficients in place of the coupling ones); ``expand`` maps those to the optimum's.
    ``converged`` is false when :data:`MAX_EVALUATIONS` ran out first.
    """
    omega0 = (theta[min(2, theta.size - 1)] - theta[0]) / (2.0 * ts)
    voltage_scale = max(0.01 * float(np.max(np.abs(u))), 1e-6)
    first = len(fitted) - coupling.shape[0]
    # The coupling's span on orthonormal rows ``basis``, coefficients b (the docstring).
    spreads = np.std(coupling, axis=1) if coupling.shape[0] else np.zeros(0)
    spreads[spreads == 0.0] = 1.0
    if coupling.shape[0]:
        left, singular, basis = np.linalg.svd(coupling / spreads[:, None], full_matrices=False)
        kept = singular > singular[0] * 1e-10
        left, singular, basis = left[:, kept], singular[kept], basis[kept]
        # correction = c @ coupling = b @ basis with b = (c * spreads) @ left * singular
        to_b = (left * singular) * spreads[:, None]
        to_c = np.linalg.pinv(to_b)
    else:
        basis = np.zeros((0, theta.size))
        to_b = to_c = np.zeros((0, 0))
    start, scales = [], []
    for name in fitted[:first]:
        value = float(initial.get(name, 0.0))
        start.append(value)
        if name in ('K', 'T', 'friction_lead', 'friction_velocity'):
            scales.append(abs(value))
        else:
            scales.append(max(abs(value), voltage_scale))
    c_start = np.array([float(initial.get(name, 0.0)) for name in fitted[first:]])
    start += list(c_start @ to_b) if coupling.shape[0] else []
    scales += [voltage_scale * math.sqrt(theta.size)] * basis.shape[0]
    count_angle = float(np.min(np.abs(np.diff(theta))[np.abs(np.diff(theta)) > 0.0]))
    start += [float(theta[0]), float(omega0)]
    scales += [max(count_angle, 1e-6), max(abs(omega0), 1.0)]
    scale = np.array(scales)
    positions = {name: index for index, name in enumerate(fitted[:first])}
    last = first + basis.shape[0]

    def unpack(x: NDArray[np.float64]) -> tuple[float, ...]:
        p = x * scale
        load = tuple(float(p[positions[name]]) if name in positions else 0.0
                     for name in ('load_offset', 'load_cos', 'load_sin'))
        vc = float(p[positions['friction_voltage']]) if 'friction_voltage' in positions else 0.0
        return float(p[0]), float(p[1]), vc, load[0], load[1], load[2], float(p[-2]), \
            float(p[-1])

    soft = 'friction_lead' in positions

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        gain, time_constant, vc, g0, gc, gs, theta0, omega_start = unpack(x)
        if not time_constant > 0.0:
            return np.full(theta.size, 1e6)
        driven = u - (x[first:last] * scale[first:last]) @ basis if basis.shape[0] else u
        if soft:
            lead = float(x[positions['friction_lead']] * scale[positions['friction_lead']])
            width = float(x[positions['friction_velocity']]
                          * scale[positions['friction_velocity']])
            if not (lead >= 0.0 and width > 0.0 and vc >= 0.0):
                return np.full(theta.size, 1e6)
            simulated = _simulate_soft(driven, gain, time_constant, vc, lead, ratio * width,
                                       (g0, gc, gs), ratio, theta0, omega_start, ts)
        else:
            simulated = _simulate(driven, gain, time_constant, vc, (g0, gc, gs), ratio,
                                  theta0, omega_start, ts)
        return (simulated - theta) / ratio

    x0 = np.array(start) / scale
    lower = np.full(x0.size, -np.inf)
    lower[1] = 1e-3 * ts / scale[1]                   # T > 0
    if soft:
        lower[positions['friction_voltage']] = 0.0
        lower[positions['friction_lead']] = 0.0
        lower[positions['friction_velocity']] = 1e-6
    from scipy.optimize import least_squares
    solution = least_squares(residual, x0, bounds=(lower, np.inf), method='trf',
                             x_scale='jac', xtol=1e-12, ftol=1e-12, gtol=1e-12,
                             max_nfev=MAX_EVALUATIONS)
    x = np.asarray(solution.x, dtype=float)
    # Back to one coefficient per coupling input: the minimum-norm one where inputs are
    # collinear (their span is what the record determines).
    expand = np.zeros((len(fitted) + 2, x.size))
    expand[:first, :first] = np.eye(first)
    expand[first:len(fitted), first:last] = to_c.T
    expand[len(fitted):, last:] = np.eye(2)
    jac = np.asarray(solution.jac, dtype=float) / scale
    return (expand @ (x * scale), jac, expand, np.asarray(solution.fun, dtype=float),
            solution.status > 0)


def identify_joints(time: ArrayLike, voltages: ArrayLike, positions: ArrayLike,
                    gear_ratios: Sequence[float], joints: Sequence[str] | None = None,
                    friction: str | Sequence[str] = 'coulomb',
                    load: str | Sequence[str] = 'none',
                    resolutions: Sequence[float | None] | None = None,
                    confidence: float = 0.95, coupling: bool = False,
                    shape_window: tuple[int, int] | None = None, jobs: int = 1,
                    ) -> tuple[JointIdentification, ...]:
    """
    Identify every joint of a record (each on its own: the drives are decoupled).

    Parameters
    ----------
    time
        Sample times [s], shape ``(n,)``.
    voltages, positions
        Voltages [V] and measured joint angles [rad], shape ``(n, joints)``.
    gear_ratios
        ``N`` of each joint.
    joints
        Parameter prefixes; ``joint1``, ``joint2``, ... when omitted.
    friction, load
        As :func:`identify_joint`: one for all joints, or one per joint.
    resolutions
        One encoder count at each joint [rad], or ``None`` entries to infer it.
    confidence
        Confidence level of the intervals.
    coupling
        Whether each joint's model has the other joints' motion as inputs (the arm's
        coupling: :func:`resonant_ctrl.identification.coupling.chain_regressors`; its
        ``extended`` set is fitted too and kept where it lowers the joint's residual by
        :data:`EXTENDED_GAIN` or more, named in the notes).
    shape_window
        As :func:`identify_joint`.
    jobs
        Worker processes for the fits (one per joint, two with ``coupling``), >= 1; 1 fits
        them one after the other in this process. The results do not depend on it.

    Returns
    -------
    tuple[JointIdentification, ...]
        One per joint; :func:`merged_settings` gives their settings together.

    Raises
    ------
    ValueError
        If the shapes disagree, ``jobs`` is not an integer >= 1, or as :func:`identify_joint`.

    """
    u = np.asarray(voltages, dtype=float)
    q = np.asarray(positions, dtype=float)
    if u.ndim != 2 or u.shape != q.shape:
        raise ValueError(f'voltages and positions must both have shape (n, joints), got '
                         f'{u.shape} and {q.shape}')
    count = u.shape[1]
    names = [f'joint{i + 1}' for i in range(count)] if joints is None else list(joints)
    frictions = [friction] * count if isinstance(friction, str) else list(friction)
    loads = [load] * count if isinstance(load, str) else list(load)
    res = [None] * count if resolutions is None else list(resolutions)
    for label, values in (('gear_ratios', gear_ratios), ('joints', names),
                          ('friction', frictions), ('load', loads), ('resolutions', res)):
        if len(values) != count:
            raise ValueError(f'{label} must have {count} entries (one per joint), got '
                             f'{len(values)}')
    ts = float(np.mean(np.diff(np.asarray(time, dtype=float))))
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise ValueError(f'jobs must be an integer >= 1 (1 = one after the other, in this '
                         f'process), got {jobs!r}')
    variants = (False, True) if coupling else (None,)
    tasks = [{'time': time, 'voltage': u[:, j], 'position': q[:, j],
              'gear_ratio': gear_ratios[j], 'joint': names[j], 'friction': frictions[j],
              'load': loads[j], 'resolution': res[j], 'confidence': confidence,
              'shape_window': shape_window,
              'coupling': None if extended is None else chain_regressors(
                  q, ts, j, extended=extended)}
             for j in range(count) for extended in variants]
    fits = _run_fits(tasks, jobs)
    results = []
    for j in range(count):
        result = fits[j * len(variants)]
        if coupling:
            extended = fits[j * len(variants) + 1]
            better = extended.residual_rms < (1.0 - EXTENDED_GAIN) * result.residual_rms
            note = (f'extended coupling inputs: residual {extended.residual_rms:.3g} against '
                    f'{result.residual_rms:.3g} rad RMS: '
                    + ('kept' if better else f'not kept (less than {EXTENDED_GAIN:.0%} lower)'))
            result = replace(extended if better else result,
                             notes=(extended if better else result).notes + (note,))
        results.append(result)
    return tuple(results)


def _fit_task(task: Mapping[str, Any]) -> JointIdentification:
    """One joint's fit: :func:`identify_joint` of the arguments ``task`` names."""
    return identify_joint(**task)


def _run_fits(tasks: Sequence[Mapping[str, Any]], jobs: int) -> list[JointIdentification]:
    """Run :func:`_fit_task` over ``tasks`` on ``jobs`` worker processes; results in order."""
    workers = min(jobs, len(tasks))
    if workers <= 1:
        return [_fit_task(task) for task in tasks]
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    # fork where the platform has it: the workers start with numpy and scipy imported.
    methods = multiprocessing.get_all_start_methods()
    context = multiprocessing.get_context('fork' if 'fork' in methods else None)
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        return list(pool.map(_fit_task, tasks))
