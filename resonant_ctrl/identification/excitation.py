"""
Excitation signals for a motor identification experiment, and their safety check.

Each builder (:func:`chirp`, :func:`prbs`, :func:`steps`) returns an :class:`Excitation`: a
pure function of time giving one voltage per excited joint, zero before ``t = 0`` and after
``duration``. The shapes are zero-mean or nearly so (a sine sweep, a maximum-length binary
sequence, alternating ``+A, 0, -A, 0`` steps), so a joint driven by one does not drift far.

:func:`check_safety` predicts, before anything moves, the joint excursion of an experiment
from the nominal motor model ``K / (s (T s + 1))`` (voltage to motor angle, joint angle
``theta / N``, exactly sampled with the voltage held over each sample, as
:class:`resonant_ctrl.sim.MotorModel`), and refuses an amplitude above the voltage limit or
an excursion beyond the joint limits. The prediction ignores friction and gravity (friction
only shortens the travel; gravity is the operator's to judge).

:data:`EXPERIMENTS` maps each signal's name to its builder, for a command-line tool.
No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from resonant_ctrl.sim.motor import zoh_coefficients
from resonant_ctrl.validation import require_finite, require_positive

__all__ = ['chirp', 'check_safety', 'Excitation', 'EXPERIMENTS', 'prbs',
           'predict_joint_motion', 'SafetyReport', 'steps', 'SWEEPS']

#: The frequency laws of :func:`chirp`.
SWEEPS = ('log', 'linear')

#: Feedback taps of maximum-length linear feedback shift registers (Fibonacci form, tap ``t``
#: is bit ``order - t`` of a register shifted right; every order has period ``2^order - 1``).
_LFSR_TAPS: dict[int, tuple[int, ...]] = {
    5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7), 11: (11, 9),
    12: (12, 11, 10, 4), 13: (13, 12, 11, 8), 14: (14, 13, 12, 2), 15: (15, 14),
    16: (16, 15, 13, 4),
}


def _amplitudes(name: str, amplitude: float | Sequence[float]) -> tuple[float, ...]:
    values = [amplitude] if isinstance(amplitude, (int, float)) else list(amplitude)
    if not values:
        raise ValueError(f"{name}: amplitude must hold at least one joint's voltage")
    out = []
    for value in values:
        number = require_finite(f'{name}: amplitude', value)
        if number < 0.0:
            raise ValueError(f'{name}: amplitude must be >= 0 V, got {value!r}')
        out.append(number)
    return tuple(out)


@dataclass(frozen=True)
class Excitation:
    """
    An excitation signal: ``u_j(t) = amplitudes[j] * shape_j(t)`` on ``[0, duration)``.

    Attributes
    ----------
    name
        The signal's :data:`EXPERIMENTS` name.
    amplitudes
        Peak voltage of each excited joint [V], ``>= 0`` (0: that joint stays at rest).
    duration
        Length of the signal [s]; the voltage is zero outside ``[0, duration)``.
    shape
        ``shape(t, joint)``: the unit waveform of one joint, in ``[-1, 1]``, at times ``t`` [s].
    description
        One line naming the parameters, for listings and logs.

    """

    name: str
    amplitudes: tuple[float, ...]
    duration: float
    shape: Callable[[NDArray[np.float64], int], NDArray[np.float64]]
    description: str

    @property
    def joints(self) -> int:
        """Return the number of joints the signal drives."""
        return len(self.amplitudes)

    def __call__(self, t: ArrayLike) -> NDArray[np.float64]:
        """
        Return the voltages at times ``t`` [s]: shape ``t.shape + (joints,)`` [V].

        A scalar ``t`` gives one voltage per joint (shape ``(joints,)``).
        """
        times = np.asarray(t, dtype=float)
        flat = times.reshape(-1)
        inside = (flat >= 0.0) & (flat < self.duration)
        out = np.zeros((flat.size, self.joints))
        for joint, amplitude in enumerate(self.amplitudes):
            if amplitude and inside.any():
                out[inside, joint] = amplitude * self.shape(flat[inside], joint)
        return out.reshape(times.shape + (self.joints,))

    def sample(self, ts: float,
               tail: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """
        Return the sample times ``k ts`` and voltages of the experiment, held over each sample.

        Parameters
        ----------
        ts
            Sample time [s], ``> 0``.
        tail
            Extra time at zero voltage after the signal [s], ``>= 0`` (the joint coasts to rest).

        Returns
        -------
        tuple[numpy.ndarray, numpy.ndarray]
            Times, shape ``(n,)``, and voltages, shape ``(n, joints)``.

        """
        ts = require_positive('ts', ts, 's')
        tail = require_finite('tail', tail)
        if tail < 0.0:
            raise ValueError(f'tail must be >= 0 s, got {tail!r}')
        count = int(math.ceil((self.duration + tail) / ts - 1e-9))
        times = np.arange(count, dtype=float) * ts
        return times, self(times)


def chirp(amplitude: float | Sequence[float], f0: float = 0.5, f1: float = 40.0,
          duration: float = 4.0, sweep: str = 'log') -> Excitation:
    """
    Build a sine sweep from ``f0`` to ``f1`` Hz: ``u = A sin(phi(t))``, ``phi(0) = 0``.

    Parameters
    ----------
    amplitude
        Peak voltage [V]: one number (one joint) or one per joint.
    f0, f1
        Start and end frequency [Hz], ``> 0``.
    duration
        Length [s], ``> 0``.
    sweep
        ``'log'`` (exponential, equal time per octave) or ``'linear'`` (:data:`SWEEPS`).

    Raises
    ------
    ValueError
        If a parameter is out of its range (the message names it).

    """
    amplitudes = _amplitudes('chirp', amplitude)
    f0 = require_positive('chirp: f0', f0, 'Hz')
    f1 = require_positive('chirp: f1', f1, 'Hz')
    duration = require_positive('chirp: duration', duration, 's')
    if sweep not in SWEEPS:
        raise ValueError(f'chirp: sweep must be one of {SWEEPS}, got {sweep!r}')
    if sweep == 'log' and f1 != f0:
        rate = math.log(f1 / f0) / duration

        def phase(t: NDArray[np.float64]) -> NDArray[np.float64]:
            return 2.0 * math.pi * f0 * np.expm1(rate * t) / rate
    else:
        slope = (f1 - f0) / duration

        def phase(t: NDArray[np.float64]) -> NDArray[np.float64]:
            return 2.0 * math.pi * (f0 * t + 0.5 * slope * t * t)

    def shape(t: NDArray[np.float64], joint: int) -> NDArray[np.float64]:
        return np.sin(phase(t))

    return Excitation('chirp', amplitudes, duration, shape,
                      f'chirp {sweep} {f0:g}..{f1:g} Hz over {duration:g} s, '
                      f'amplitude {list(amplitudes)} V')


def _m_sequence(order: int, seed: int) -> NDArray[np.float64]:
    """Return one period (``2^order - 1`` values of +-1) of a maximum-length sequence."""
    taps = _LFSR_TAPS[order]
    period = (1 << order) - 1
    state = seed % period + 1           # any non-zero register state
    out = np.empty(period)
    for index in range(period):
        bit = 0
        for tap in taps:
            bit ^= (state >> (order - tap)) & 1
        out[index] = 1.0 if state & 1 else -1.0
        state = (state >> 1) | (bit << (order - 1))
    return out


def prbs(amplitude: float | Sequence[float], hold: float = 0.02, duration: float = 4.0,
         order: int = 9, seed: int = 0) -> Excitation:
    """
    Build a pseudo-random binary sequence ``+-A``, each level held ``hold`` seconds at least.

    The sequence is a maximum-length shift-register sequence of ``order`` bits (period
    ``2^order - 1`` holds, balanced to one hold: it is zero-mean to ``1 / (2^order - 1)``),
    started from a register state given by ``seed``; joint ``j`` uses ``seed + j`` so that the
    joints are not driven identically.

    Parameters
    ----------
    amplitude
        Voltage level [V]: one number (one joint) or one per joint.
    hold
        Minimum hold time [s], ``> 0``: the spectrum is flat up to about ``0.44 / hold`` Hz.
    duration
        Length [s], ``> 0``.
    order
        Register length, 5 to 16.
    seed
        Non-negative integer.

    Raises
    ------
    ValueError
        If a parameter is out of its range (the message names it).

    """
    amplitudes = _amplitudes('prbs', amplitude)
    hold = require_positive('prbs: hold', hold, 's')
    duration = require_positive('prbs: duration', duration, 's')
    if isinstance(order, bool) or not isinstance(order, int) or order not in _LFSR_TAPS:
        raise ValueError(f'prbs: order must be an integer from {min(_LFSR_TAPS)} to '
                         f'{max(_LFSR_TAPS)}, got {order!r}')
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f'prbs: seed must be a non-negative integer, got {seed!r}')
    sequences = [_m_sequence(order, seed + joint) for joint in range(len(amplitudes))]

    def shape(t: NDArray[np.float64], joint: int) -> NDArray[np.float64]:
        sequence = sequences[joint]
        # 1e-9 keeps t = k hold (up to rounding) in hold k.
        index = np.floor(t / hold + 1e-9).astype(np.int64) % sequence.size
        return sequence[index]

    return Excitation('prbs', amplitudes, duration, shape,
                      f'prbs order {order}, hold {hold:g} s, seed {seed}, over {duration:g} s, '
                      f'amplitude {list(amplitudes)} V')


def steps(amplitude: float | Sequence[float], hold: float = 0.1, rest: float | None = None,
          duration: float = 4.0) -> Excitation:
    """
    Build alternating steps ``+A`` for ``hold``, 0 for ``rest``, ``-A`` for ``hold``, 0 ...

    Each cycle moves the joint out and back by the same amount: the signal is zero-mean and,
    on the linear model, returns the joint to its start after every cycle.

    Parameters
    ----------
    amplitude
        Step voltage [V]: one number (one joint) or one per joint.
    hold
        Time at ``+-A`` [s], ``> 0``.
    rest
        Time at zero between steps [s], ``>= 0``; ``hold`` when omitted.
    duration
        Length [s], ``> 0``.

    Raises
    ------
    ValueError
        If a parameter is out of its range (the message names it).

    """
    amplitudes = _amplitudes('steps', amplitude)
    hold = require_positive('steps: hold', hold, 's')
    rest_time = hold if rest is None else require_finite('steps: rest', rest)
    if rest_time < 0.0:
        raise ValueError(f'steps: rest must be >= 0 s, got {rest!r}')
    duration = require_positive('steps: duration', duration, 's')
    cycle = 2.0 * (hold + rest_time)

    def shape(t: NDArray[np.float64], joint: int) -> NDArray[np.float64]:
        phase = np.mod(t + 1e-12, cycle)
        out = np.zeros_like(t)
        out[phase < hold] = 1.0
        out[(phase >= hold + rest_time) & (phase < 2.0 * hold + rest_time)] = -1.0
        return out

    return Excitation('steps', amplitudes, duration, shape,
                      f'steps +-A for {hold:g} s with {rest_time:g} s rests over {duration:g} s, '
                      f'amplitude {list(amplitudes)} V')


#: The experiments by name, for a command-line listing: each builder takes the amplitude
#: first, then its own keyword parameters.
EXPERIMENTS: Mapping[str, Callable[..., Excitation]] = {
    'chirp': chirp,
    'prbs': prbs,
    'steps': steps,
}


@dataclass(frozen=True)
class SafetyReport:
    """
    The predicted motion of an experiment that :func:`check_safety` accepted.

    Attributes
    ----------
    signal
        The excitation's name.
    peak_voltages
        Largest ``|u|`` of each joint [V].
    excursions
        ``(lowest, highest)`` predicted joint angle of each joint [rad], the coasting to rest
        after the signal included.
    limits
        The ``(low, high)`` joint limits checked [rad].

    """

    signal: str
    peak_voltages: tuple[float, ...]
    excursions: tuple[tuple[float, float], ...]
    limits: tuple[tuple[float, float], ...]


def predict_joint_motion(voltages: ArrayLike, gain: float, time_constant: float,
                         gear_ratio: float, ts: float,
                         position: float = 0.0) -> NDArray[np.float64]:
    """
    Return the joint angles ``q_k`` of the nominal model driven by ``voltages`` [rad].

    The exact ZOH model of ``K / (s (T s + 1))`` from rest at ``position`` (joint angle), the
    joint angle ``theta / N``; ``q_0 = position`` and ``q_{k+1}`` follows ``u_k``. One extra
    sample of the final coasting, ``T omega_n / N``, is appended so that the rest position
    after the record is included.

    Parameters
    ----------
    voltages
        ``u_k`` [V], shape ``(n,)``.
    gain, time_constant, gear_ratio, ts
        ``K`` [rad/(V s)], ``T`` [s], ``N`` and the sample time [s].
    position
        Joint angle at the start [rad].

    """
    # Here, not at the top: every node imports this module (through the configuration) and
    # none calls this; scipy.signal would add 0.4 s to each node's start.
    from scipy.signal import lfilter
    u = np.asarray(voltages, dtype=float).reshape(-1)
    a12, a22, b1, b2 = zoh_coefficients(gain, time_constant, ts)
    # omega_{k+1} = a22 omega_k + b2 u_k;  theta_{k+1} = theta_k + a12 omega_k + b1 u_k.
    omega = np.concatenate(([0.0], lfilter([b2], [1.0, -a22], u)))
    increments = a12 * omega[:-1] + b1 * u
    theta = np.concatenate(([0.0], np.cumsum(increments)))
    rest = theta[-1] + time_constant * omega[-1]
    return position + np.concatenate((theta, [rest])) / gear_ratio


def check_safety(excitation: Excitation, voltage_limit: float | Sequence[float],
                 joint_limits: Sequence[tuple[float, float]], gains: Sequence[float],
                 time_constants: Sequence[float], gear_ratios: Sequence[float],
                 positions: Sequence[float] | None = None, ts: float = 1e-3) -> SafetyReport:
    """
    Check an experiment against the voltage limit and the joint limits, before running it.

    Parameters
    ----------
    excitation
        The signal.
    voltage_limit
        Voltage limit [V]: one for all joints, or one per joint.
    joint_limits
        ``(low, high)`` joint angle of each excited joint [rad].
    gains, time_constants, gear_ratios
        The nominal ``K`` [rad/(V s)], ``T`` [s] and ``N`` of each joint.
    positions
        Joint angles at the start [rad]; zeros when omitted.
    ts
        Sample time of the experiment [s].

    Returns
    -------
    SafetyReport
        The peak voltages and predicted excursions.

    Raises
    ------
    ValueError
        If an amplitude exceeds the voltage limit, or a predicted excursion leaves the joint
        limits (or a start position is outside them): the message names the signal, the joint,
        the value and what is allowed.

    """
    name = excitation.name
    count = excitation.joints
    limits_v = ([voltage_limit] * count if isinstance(voltage_limit, (int, float))
                else list(voltage_limit))
    start = [0.0] * count if positions is None else [float(p) for p in positions]
    for label, values in (('voltage_limit', limits_v), ('joint_limits', joint_limits),
                          ('gains', gains), ('time_constants', time_constants),
                          ('gear_ratios', gear_ratios), ('positions', start)):
        if len(values) != count:
            raise ValueError(f'{name}: {label} must have {count} entries (one per excited '
                             f'joint), got {len(values)}')
    times, voltages = excitation.sample(ts)
    peaks, excursions, limits = [], [], []
    for joint in range(count):
        label = f'joint{joint + 1}'
        limit = require_positive(f'{name}: {label} voltage_limit', limits_v[joint], 'V')
        low, high = (float(v) for v in joint_limits[joint])
        if not low < high:
            raise ValueError(f'{name}: {label} joint limits must be (low, high) with low < '
                             f'high, got {tuple(joint_limits[joint])!r}')
        peak = float(np.max(np.abs(voltages[:, joint]))) if voltages.size else 0.0
        amplitude = excitation.amplitudes[joint]
        if amplitude > limit:
            raise ValueError(f'{name}: {label} amplitude {amplitude:g} V exceeds the voltage '
                             f'limit {limit:g} V (allowed: <= {limit:g} V)')
        if not low <= start[joint] <= high:
            raise ValueError(f'{name}: {label} start position {start[joint]:g} rad is outside '
                             f'the joint limits [{low:g}, {high:g}] rad')
        q = predict_joint_motion(voltages[:, joint], gains[joint], time_constants[joint],
                                 gear_ratios[joint], ts, start[joint])
        lowest, highest = float(np.min(q)), float(np.max(q))
        if lowest < low or highest > high:
            raise ValueError(
                f'{name}: {label} predicted excursion [{lowest:.4g}, {highest:.4g}] rad (from '
                f'{start[joint]:g} rad, nominal K = {gains[joint]:g}, T = '
                f'{time_constants[joint]:g} s, N = {gear_ratios[joint]:g}) leaves the joint '
                f'limits [{low:g}, {high:g}] rad: lower the amplitude {amplitude:g} V or '
                'shorten the low-frequency content')
        peaks.append(peak)
        excursions.append((lowest, highest))
        limits.append((low, high))
    return SafetyReport(name, tuple(peaks), tuple(excursions), tuple(limits))
