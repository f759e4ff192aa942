"""
DC motor behind a gear, ``G(s) = K / (s (T s + 1))`` from voltage to motor angle, exactly sampled.

States are the motor angle ``theta`` [rad] and speed ``omega`` [rad/s]::

    theta' = omega,    omega' = (K u - omega) / T.

With the input held over a sample (zero-order hold) and ``alpha = exp(-ts / T)`` the exact
discrete model is::

    omega[k+1] = alpha omega[k] + K (1 - alpha) u[k]
    theta[k+1] = theta[k] + T (1 - alpha) omega[k] + K (ts - T (1 - alpha)) u[k]

The joint angle is ``theta / N``. ``1 - alpha`` and ``ts - T (1 - alpha)`` are computed with
``expm1`` so they keep full relative precision. The motor itself (``K``, ``T``, ``N``) is a
:class:`~resonant_ctrl.motor.MotorPlant`; a :class:`MotorModel` holds one with its sampling,
amplifier and encoder.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Protocol, Sequence

import numpy as np
from resonant_ctrl.motor import MotorPlant, PAPER_GEAR_RATIOS
from resonant_ctrl.validation import require_positive, require_real

# x**19 / 21! < 2e-20: enough terms of the series below for x < 1.
_SERIES_TERMS = 18
#: 1 / (k + 2)! for k = SERIES_TERMS .. 0, the coefficients of that series in Horner order.
_SERIES = tuple(1.0 / math.factorial(order + 2) for order in range(_SERIES_TERMS, -1, -1))


def zoh_coefficients(gain: float, time_constant: float,
                     ts: float) -> tuple[float, float, float, float]:
    """
    Compute the exact zero-order-hold model of ``K / (s (T s + 1))``.

    Parameters
    ----------
    gain
        ``K`` [rad / (V s)].
    time_constant
        ``T`` [s], ``> 0``.
    ts
        Sample time [s], ``> 0``.

    Returns
    -------
    tuple[float, float, float, float]
        ``(a12, a22, b1, b2)`` of ``Ad = [[1, a12], [0, a22]]`` and ``Bd = [b1, b2]`` acting on
        ``(theta, omega)``.

    """
    ratio = ts / time_constant
    one_minus_alpha = -math.expm1(-ratio)
    # ratio - (1 - exp(-ratio)) cancels for short samples (ts/T = 0.18 in the paper loses a
    # digit): sum x**2 * sum_k (-x)**k / (k + 2)! instead, which is exact to rounding for x < 1.
    if ratio < 1.0:
        series = 0.0
        for coefficient in _SERIES:
            series = coefficient - ratio * series
        excess = ratio * ratio * series
    else:
        excess = ratio + math.expm1(-ratio)
    return (time_constant * one_minus_alpha, 1.0 - one_minus_alpha,
            gain * time_constant * excess, gain * one_minus_alpha)


class _MotorState:
    """Mutable state of one motor, kept apart so the parameters can stay frozen."""

    __slots__ = ('theta', 'omega', 'voltage', 'noise', 'steps', 'rng')

    def __init__(self) -> None:
        self.theta = 0.0
        self.omega = 0.0
        self.voltage = 0.0
        self.noise = 0.0
        self.steps = 0
        self.rng: np.random.Generator | None = None


class _DiscreteModel:
    """
    The constants that ``MotorModel.__post_init__`` precomputes, declared for the type checker.

    A plain base class, so that they are no dataclass fields of ``MotorModel`` (never in its
    ``__init__`` or repr).
    """

    _a12: float
    _a22: float
    _b1: float
    _b2: float
    _count_angle: float | None


@dataclass(frozen=True, eq=False)
class MotorModel(_DiscreteModel):
    """
    One joint drive: a motor ``K / (s (T s + 1))`` behind its gear ``N``, sampled by ZOH.

    The parameters are frozen and validated at construction (``MotorModel(plant, **params)``
    is the validator; the plant validates ``K``, ``T`` and ``N``); the state changes through
    :meth:`reset` and :meth:`step` only.

    Parameters
    ----------
    plant
        The motor and its gear (:class:`~resonant_ctrl.motor.MotorPlant`); by default the
        paper's motor with ``N = 1``.
    ts
        Sample time [s], finite, ``> 0``.
    voltage_limit
        Inputs are clipped to ``[-voltage_limit, voltage_limit]`` [V]; ``> 0``, ``inf`` for none.
    encoder_counts_per_rev
        Counts per motor revolution (after quadrature decoding) of the encoder that measures the
        motor angle, a positive integer, or ``None`` for an unquantised measurement.
    noise_std
        Standard deviation of white Gaussian noise on the measured motor angle [rad], finite,
        ``>= 0``. It is drawn once per sample (before quantisation), so reading the measurement
        twice gives the same value.
    seed
        Seed of the noise generator, a non-negative integer; :meth:`reset` restarts the sequence.

    Raises
    ------
    ValueError
        If a parameter is out of its range; the message names it and the allowed range.

    """

    plant: MotorPlant = MotorPlant()
    ts: float = 1e-3
    voltage_limit: float = math.inf
    encoder_counts_per_rev: int | None = None
    noise_std: float = 0.0
    seed: int = 0
    _state: _MotorState = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Validate the parameters, precompute the discrete model and reset the state."""
        plant = self.plant
        if not isinstance(plant, MotorPlant):
            raise ValueError(f'plant must be a MotorPlant (K, T, gear_ratio), got {plant!r}')
        ts = require_positive('ts', self.ts, 's')
        voltage_limit = require_real('voltage_limit', self.voltage_limit)
        if not voltage_limit > 0.0:
            raise ValueError(
                f'voltage_limit must be > 0 V (inf for none), got {self.voltage_limit!r}')
        counts = self.encoder_counts_per_rev
        if counts is not None and (isinstance(counts, bool) or not isinstance(counts, int)
                                   or counts <= 0):
            raise ValueError(
                f'encoder_counts_per_rev must be a positive integer or None, got {counts!r}')
        noise_std = require_real('noise_std', self.noise_std)
        if not 0.0 <= noise_std < math.inf:
            raise ValueError(f'noise_std must be finite and >= 0 rad, got {self.noise_std!r}')
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f'seed must be a non-negative integer, got {seed!r}')
        a12, a22, b1, b2 = zoh_coefficients(plant.K, plant.T, ts)
        values = {
            'ts': ts, 'voltage_limit': voltage_limit, 'noise_std': noise_std,
            '_a12': a12, '_a22': a22, '_b1': b1, '_b2': b2,
            '_count_angle': None if counts is None else 2.0 * math.pi / counts,
            '_state': _MotorState(),
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)
        self.reset()

    @property
    def discrete_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """Discrete model ``(Ad, Bd)`` on ``(theta, omega)``, shapes ``(2, 2)`` and ``(2, 1)``."""
        return (np.array(((1.0, self._a12), (0.0, self._a22))),
                np.array(((self._b1,), (self._b2,))))

    @property
    def count_angle(self) -> float | None:
        """Motor angle of one encoder count, ``2 pi / counts`` [rad], or ``None``."""
        return self._count_angle

    def reset(self, theta0: float = 0.0, omega0: float = 0.0) -> None:
        """
        Set the motor state, zero the time and restart the noise sequence from ``seed``.

        Parameters
        ----------
        theta0
            Motor angle [rad].
        omega0
            Motor speed [rad/s].

        Raises
        ------
        ValueError
            If a value is not finite.

        """
        for name, value in (('theta0', theta0), ('omega0', omega0)):
            if not math.isfinite(require_real(name, value)):
                raise ValueError(f'{name} must be finite, got {value!r}')
        state = self._state
        state.theta = float(theta0)
        state.omega = float(omega0)
        state.voltage = 0.0
        state.steps = 0
        state.rng = np.random.default_rng(self.seed) if self.noise_std > 0.0 else None
        state.noise = self._draw_noise()

    def reset_joint(self, position: float = 0.0, velocity: float = 0.0) -> None:
        """
        Set the state from the joint side of the gear (``theta = N q``, ``omega = N q'``).

        Parameters
        ----------
        position
            Joint angle [rad].
        velocity
            Joint velocity [rad/s].

        """
        ratio = self.plant.gear_ratio
        self.reset(ratio * float(position), ratio * float(velocity))

    def step(self, voltage: float) -> None:
        """
        Advance one sample with ``voltage`` held constant over it.

        Parameters
        ----------
        voltage
            Motor voltage [V]; clipped to ``+-voltage_limit``.

        Raises
        ------
        ValueError
            If ``voltage`` is NaN, or infinite with no finite ``voltage_limit``.

        """
        u = self._clipped(voltage)
        state = self._state
        omega = state.omega
        state.theta += self._a12 * omega + self._b1 * u
        state.omega = self._a22 * omega + self._b2 * u
        state.voltage = u
        state.steps += 1
        if state.rng is not None:
            state.noise = self.noise_std * state.rng.standard_normal()

    def step_segments(self, segments: Sequence[tuple[float, float]]) -> None:
        """
        Advance one sample whose voltage changes inside it, exactly (ZOH over each segment).

        This is how an amplifier applies commands that arrive at arbitrary instants: each
        voltage holds from its arrival to the next one. One segment of length ``ts`` is
        :meth:`step`, bit for bit.

        Parameters
        ----------
        segments
            ``(duration [s], voltage [V])`` pairs in time order; the durations are ``>= 0``
            and sum to ``ts`` (to 1 ns).

        Raises
        ------
        ValueError
            If the durations are negative or do not sum to ``ts``, or a voltage is NaN.

        """
        if len(segments) == 1:
            duration, voltage = segments[0]
            if abs(duration - self.ts) > 1e-9:
                raise ValueError(f'segment durations must sum to ts = {self.ts} s, got '
                                 f'{duration}')
            self.step(voltage)
            return
        total = 0.0
        state = self._state
        plant = self.plant
        u = 0.0
        for duration, voltage in segments:
            if not duration >= 0.0:
                raise ValueError(f'segment durations must be >= 0 s, got {duration!r}')
            u = self._clipped(voltage)
            total += duration
            if duration == 0.0:
                continue
            a12, a22, b1, b2 = zoh_coefficients(plant.K, plant.T, duration)
            omega = state.omega
            state.theta += a12 * omega + b1 * u
            state.omega = a22 * omega + b2 * u
        if abs(total - self.ts) > 1e-9:
            raise ValueError(f'segment durations must sum to ts = {self.ts} s, got {total}')
        state.voltage = u
        state.steps += 1
        if state.rng is not None:
            state.noise = self.noise_std * state.rng.standard_normal()

    def _clipped(self, voltage: float) -> float:
        u = float(voltage)
        limit = self.voltage_limit
        if u > limit:
            return limit
        if u < -limit:
            return -limit
        if u - u != 0.0:
            # NaN, or an infinity that an infinite limit let through: either poisons the state.
            raise ValueError(f'voltage must be finite (or clipped by voltage_limit), got {u!r}')
        return u

    @property
    def time(self) -> float:
        """Time since the last reset, ``steps * ts`` [s]."""
        return self._state.steps * self.ts

    @property
    def steps(self) -> int:
        """Count the samples since the last reset."""
        return self._state.steps

    @property
    def voltage(self) -> float:
        """Voltage applied over the last sample, after clipping [V]."""
        return self._state.voltage

    @property
    def motor_angle(self) -> float:
        """Motor angle ``theta``, the true value [rad]."""
        return self._state.theta

    @property
    def motor_speed(self) -> float:
        """Motor speed ``omega``, the true value [rad/s]."""
        return self._state.omega

    @property
    def measured_motor_angle(self) -> float:
        """Motor angle as the encoder reports it: plus noise, rounded to whole counts [rad]."""
        state = self._state
        angle = state.theta + state.noise
        count_angle = self._count_angle
        if count_angle is not None:
            angle = round(angle / count_angle) * count_angle
        return angle

    @property
    def joint_position(self) -> float:
        """Joint angle ``theta / N``, the true value [rad]."""
        return self._state.theta / self.plant.gear_ratio

    @property
    def joint_velocity(self) -> float:
        """Joint velocity ``omega / N``, the true value [rad/s]."""
        return self._state.omega / self.plant.gear_ratio

    @property
    def measured_joint_position(self) -> float:
        """Measured motor angle divided by ``N`` [rad]."""
        return self.measured_motor_angle / self.plant.gear_ratio

    def _draw_noise(self) -> float:
        rng = self._state.rng
        return 0.0 if rng is None else self.noise_std * rng.standard_normal()


class MotorBank:
    """
    The three joint drives of the arm, stepped together.

    Parameters
    ----------
    motors
        One :class:`MotorModel` per joint, all with the same ``ts``.

    Raises
    ------
    ValueError
        If the motors disagree on ``ts`` or there are none.

    """

    __slots__ = ('motors', '_steppers')

    def __init__(self, motors: Sequence[MotorModel]) -> None:
        """Keep the motors."""
        self.motors: tuple[MotorModel, ...] = tuple(motors)
        if not self.motors:
            raise ValueError('motors must hold at least one MotorModel')
        sample_times = {motor.ts for motor in self.motors}
        if len(sample_times) != 1:
            raise ValueError(f'motors must share one ts, got {sorted(sample_times)}')
        self._steppers = tuple(motor.step for motor in self.motors)

    @classmethod
    def paper(cls, ts: float = 1e-3, voltage_limit: float = math.inf,
              encoder_counts_per_rev: int | None = None, noise_std: float = 0.0,
              seed: int = 0) -> MotorBank:
        """
        Build the paper's drives: ``K = 22.515``, ``T = 0.0056409 s``, ``N = (185, 632, 140)``.

        Parameters
        ----------
        ts
            Sample time [s].
        voltage_limit
            Voltage clip of every motor [V].
        encoder_counts_per_rev
            Encoder resolution of every motor, or ``None``.
        noise_std
            Measurement noise on every motor angle [rad].
        seed
            Joint ``i`` (0-based) gets noise seed ``seed + i``.

        Returns
        -------
        MotorBank
            Three motors at rest at zero.

        """
        return cls([
            MotorModel(MotorPlant(gear_ratio=ratio), ts=ts, voltage_limit=voltage_limit,
                       encoder_counts_per_rev=encoder_counts_per_rev, noise_std=noise_std,
                       seed=seed + index)
            for index, ratio in enumerate(PAPER_GEAR_RATIOS)
        ])

    @property
    def ts(self) -> float:
        """Sample time shared by the motors [s]."""
        return self.motors[0].ts

    def reset_joints(self, positions: Sequence[float] | None = None,
                     velocities: Sequence[float] | None = None) -> None:
        """
        Reset every motor from joint-side values.

        Parameters
        ----------
        positions
            Joint angles [rad], one per motor; zeros when omitted.
        velocities
            Joint velocities [rad/s], one per motor; zeros when omitted.

        Raises
        ------
        ValueError
            If a sequence has the wrong length.

        """
        count = len(self.motors)
        positions = [0.0] * count if positions is None else list(positions)
        velocities = [0.0] * count if velocities is None else list(velocities)
        if len(positions) != count or len(velocities) != count:
            raise ValueError(f'positions and velocities must have {count} entries each')
        for motor, position, velocity in zip(self.motors, positions, velocities):
            motor.reset_joint(position, velocity)

    def step(self, voltages: Sequence[float]) -> None:
        """
        Advance every motor one sample.

        Parameters
        ----------
        voltages
            One voltage per motor [V].

        Raises
        ------
        ValueError
            If the number of voltages is wrong or one is NaN.

        """
        steppers = self._steppers
        if len(voltages) != len(steppers):
            raise ValueError(f'voltages must have {len(steppers)} entries, got {len(voltages)}')
        for stepper, voltage in zip(steppers, voltages):
            stepper(voltage)

    def step_segments(self, durations: Sequence[float],
                      voltages: Sequence[Sequence[float]]) -> None:
        """
        Advance every motor one sample in which the voltages change (see MotorModel's).

        Parameters
        ----------
        durations
            Segment lengths [s], ``>= 0``, summing to ``ts``.
        voltages
            For each segment, one voltage per motor [V].

        Raises
        ------
        ValueError
            If the lengths disagree, the durations do not sum to ``ts``, or a voltage is NaN.

        """
        if len(durations) != len(voltages):
            raise ValueError(f'{len(durations)} durations for {len(voltages)} voltage sets')
        for index, motor in enumerate(self.motors):
            motor.step_segments([(d, v[index]) for d, v in zip(durations, voltages)])

    @property
    def joint_positions(self) -> tuple[float, ...]:
        """Joint angles, the true values [rad]."""
        return tuple(motor.joint_position for motor in self.motors)

    @property
    def joint_velocities(self) -> tuple[float, ...]:
        """Joint velocities, the true values [rad/s]."""
        return tuple(motor.joint_velocity for motor in self.motors)

    @property
    def measured_joint_positions(self) -> tuple[float, ...]:
        """Measured joint angles (encoder noise and counts) [rad]."""
        return tuple(motor.measured_joint_position for motor in self.motors)

    @property
    def voltages(self) -> tuple[float, ...]:
        """Voltages applied over the last sample, after clipping [V]."""
        return tuple(motor.voltage for motor in self.motors)

    @property
    def load_torques(self) -> tuple[float, ...]:
        """Torque of the arm on each motor shaft [N m]: none in this model (zeros)."""
        return (0.0,) * len(self.motors)


class JointDrives(Protocol):
    """
    What the closed loop, the wall-clock plant and motor_sim need of a simulated arm.

    :class:`MotorBank` (the paper's decoupled linear drives, exact ZOH) and
    :class:`resonant_ctrl.sim.rigid_arm.RigidArmBank` (the rigid arm in MuJoCo) provide it.
    """

    @property
    def ts(self) -> float:
        """Sample time [s]."""
        ...

    def reset_joints(self, positions: Sequence[float] | None = None,
                     velocities: Sequence[float] | None = None) -> None:
        """Reset from joint-side values (zeros when omitted)."""
        ...

    def step(self, voltages: Sequence[float]) -> None:
        """Advance one sample with ``voltages`` held."""
        ...

    def step_segments(self, durations: Sequence[float],
                      voltages: Sequence[Sequence[float]]) -> None:
        """Advance one sample whose voltages change at the segment boundaries."""
        ...

    @property
    def joint_positions(self) -> tuple[float, ...]:
        """Joint angles, the true values [rad]."""
        ...

    @property
    def joint_velocities(self) -> tuple[float, ...]:
        """Joint velocities, the true values [rad/s]."""
        ...

    @property
    def measured_joint_positions(self) -> tuple[float, ...]:
        """Measured joint angles (encoder noise and counts) [rad]."""
        ...

    @property
    def voltages(self) -> tuple[float, ...]:
        """Voltages applied over the last sample [V]."""
        ...

    @property
    def load_torques(self) -> tuple[float, ...]:
        """Torque of the arm on each motor shaft over the last sample [N m]."""
        ...
