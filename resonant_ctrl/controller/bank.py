"""
Three joint controllers behind their gears, as the controller node runs them.

The motor-angle reference of joint ``i`` is ``N_i q_d,i`` and the measured motor angle
``N_i q_i``; each joint has its own plant, λ and voltage limit, and all share ω0, the number
of resonant pairs (``harmonics``: at ``k ω0``, k = 1..H), the sample time, the discretisation
method and the anti-windup scheme. An optional Coulomb friction feedforward
(:mod:`resonant_ctrl.controller.friction`) adds, per joint, the voltage that balances the
joint's friction estimate with the sign of the setpoint velocity, before the voltage limit;
it is off (every estimate 0) by default, and then the bank computes exactly what it did
without it.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

from resonant_ctrl.controller.design import design_resonant, ResonantDesign
from resonant_ctrl.controller.discrete import DiscreteController
from resonant_ctrl.controller.discretize import discretize
from resonant_ctrl.controller.friction import (
    DEFAULT_FRICTION_VELOCITY, feedforward, shape_function)
from resonant_ctrl.controller.robustness import design_robustness, Robustness
from resonant_ctrl.motor import MotorPlant


@dataclass(frozen=True)
class JointTuning:
    """
    Plant and tuning of one joint.

    Attributes
    ----------
    plant
        The motor behind its gear as the controller models it (:class:`~resonant_ctrl.motor.
        MotorPlant`: the design's ``K`` and ``T``; ``N`` turns joint errors into motor-angle
        errors).
    lam
        The tuning time constant λ [s].
    voltage_limit
        The controller's output limit [V].
    friction_voltage
        The Coulomb estimate [V], 0 = off.
    friction_velocity
        This joint's ``v_s`` [rad/s], 0 = the bank's :attr:`BankSettings.friction_velocity`.

    """

    plant: MotorPlant
    lam: float
    voltage_limit: float
    friction_voltage: float = 0.0
    friction_velocity: float = 0.0


@dataclass(frozen=True)
class BankSettings:
    """
    Everything that defines the three controllers.

    Attributes
    ----------
    joints
        Plant and tuning of each joint.
    omega0
        Fundamental resonant frequency [rad/s].
    ts
        Sample time [s].
    method
        Discretisation method (:data:`~resonant_ctrl.controller.discretize.METHODS`).
    anti_windup
        Anti-windup scheme (:data:`~resonant_ctrl.controller.discrete.ANTI_WINDUP_MODES`).
    harmonics
        Number of resonant pairs, at ``k omega0`` for ``k = 1..harmonics`` (1 to 5; 1 is the
        paper's controller; from 3 on the controllers run as cascades).
    friction_velocity
        Smoothing velocity ``v_s`` of the friction feedforward's sign [rad/s]
        (:func:`~resonant_ctrl.controller.friction.smooth_sign`).
    friction_lead
        How far ahead [s] the feedforward takes the setpoint velocity's sign: of
        ``qdot_d + friction_lead * qddot_d`` (the acceleration by backward difference of the
        velocities), >= 0.
    friction_shape
        :data:`~resonant_ctrl.controller.friction.FRICTION_SHAPES`: ``'tanh'`` (the smoothed
        sign) or ``'linear'`` (the saturated linear force of a soft friction such as MuJoCo's).

    """

    joints: tuple[JointTuning, ...]
    omega0: float
    ts: float
    method: str
    anti_windup: str
    harmonics: int = 1
    friction_velocity: float = DEFAULT_FRICTION_VELOCITY
    friction_lead: float = 0.0
    friction_shape: str = 'tanh'


class ControllerBank:
    """
    The three discrete controllers, designed from :class:`BankSettings`.

    Raises
    ------
    ValueError
        If any joint's design or discretisation is invalid (the message names the joint).

    """

    def __init__(self, settings: BankSettings) -> None:
        """Design and discretise one controller per joint."""
        self.settings = settings
        self.designs: list[ResonantDesign] = []
        self.controllers: list[DiscreteController] = []
        for index, joint in enumerate(settings.joints, start=1):
            try:
                design = design_resonant(joint.plant, joint.lam, settings.omega0,
                                         settings.harmonics)
                discrete = discretize(design, settings.ts, settings.method)
                controller = DiscreteController(discrete, joint.voltage_limit,
                                                settings.anti_windup)
            except ValueError as error:
                raise ValueError(f'joint{index}: {error}') from None
            self.designs.append(design)
            self.controllers.append(controller)
            if not (math.isfinite(joint.friction_voltage) and joint.friction_voltage >= 0.0):
                raise ValueError(f'joint{index}: friction_voltage must be finite and >= 0 V, '
                                 f'got {joint.friction_voltage!r}')
        width = settings.friction_velocity
        if not (math.isfinite(width) and width > 0.0):
            raise ValueError(f'friction_velocity must be finite and > 0 rad/s, got {width!r}')
        widths = []
        for index, joint in enumerate(settings.joints, start=1):
            own = joint.friction_velocity
            if not (math.isfinite(own) and own >= 0.0):
                raise ValueError(f'joint{index}: friction_velocity must be finite and >= 0 '
                                 f'rad/s (0 = the shared one), got {own!r}')
            widths.append(own or width)
        self._shape = settings.friction_shape
        self._sign = shape_function(self._shape)
        self._gears = [joint.plant.gear_ratio for joint in settings.joints]
        #: Coulomb friction estimate of each joint [V]; the feedforward is off when all are 0.
        self.friction_voltages = [joint.friction_voltage for joint in settings.joints]
        self.friction = any(self.friction_voltages)
        #: Each joint's smoothing velocity [rad/s].
        self._widths = widths
        lead = settings.friction_lead
        if not (math.isfinite(lead) and 0.0 <= lead <= 1.0):
            raise ValueError(f'friction_lead must be >= 0 and <= 1 s, got {lead!r}')
        #: ``friction_lead / ts``: the lead in samples.
        self._lead = lead / settings.ts
        #: The setpoint velocities of the last update (None before the first) [rad/s].
        self._velocities: list[float] | None = None
        #: The feedforward voltages of the last update [V].
        self.feedforward = [0.0] * len(self.controllers)
        self.output = [0.0] * len(self.controllers)
        #: The controllers that produced the last output, while a handover is pending, and
        #: their friction feedforward (smoothing velocity, estimates).
        self._previous: Sequence[DiscreteController] = ()
        self._previous_ff: tuple[list[float], list[float], str] = (
            widths, [0.0] * len(self._gears), self._shape)

    def update(self, setpoints: Sequence[float], positions: Sequence[float],
               velocities: Sequence[float] | None = None,
               extra: Sequence[float] | None = None) -> list[float]:
        """
        Run one cycle: joint setpoints and measured joint angles in, motor voltages out.

        ``velocities`` are the setpoint velocities [rad/s] (what the JointState setpoints
        carry), for the friction feedforward; without them, or with the feedforward off, the
        output is the feedback alone. ``extra`` are voltages added before the saturation (an
        identification experiment's excitation). The returned list is reused between calls.
        """
        out = self.output
        if extra is not None:
            ff = (self._feedforward(velocities) if self.friction and velocities is not None
                  else (0.0, 0.0, 0.0))
            for i, (controller, gear) in enumerate(zip(self.controllers, self._gears)):
                out[i] = controller.step(gear * (setpoints[i] - positions[i]),
                                         ff[i] + extra[i])
            return out
        if self.friction and velocities is not None:
            ff = self._feedforward(velocities)
            for i, (controller, gear) in enumerate(zip(self.controllers, self._gears)):
                out[i] = controller.step(gear * (setpoints[i] - positions[i]), ff[i])
            return out
        for i, (controller, gear) in enumerate(zip(self.controllers, self._gears)):
            out[i] = controller.step(gear * (setpoints[i] - positions[i]))
        return out

    def _feedforward(self, velocities: Sequence[float]) -> list[float]:
        """Return (and keep in :attr:`feedforward`) the friction feedforward voltages."""
        ff = self.feedforward
        widths = self._widths
        sign = self._sign
        previous = self._velocities
        lead = self._lead if previous is not None else 0.0
        for i, voltage in enumerate(self.friction_voltages):
            v = velocities[i]
            if lead:
                v += lead * (v - previous[i])  # type: ignore[index]
            ff[i] = voltage * sign(v / widths[i]) if voltage else 0.0
        self._velocities = [velocities[0], velocities[1], velocities[2]]
        return ff

    def reset(self) -> None:
        """Zero every controller state."""
        for controller in self.controllers:
            controller.reset()
        self.output = [0.0] * len(self.controllers)
        self.__dict__.pop('update', None)  # a pending handover: nothing to match any more
        self._previous = ()

    def retuned(self, settings: BankSettings, bumpless: bool = True) -> ControllerBank:
        """
        Return a bank designed for ``settings`` that continues from this one's state.

        The section states are carried over: the integrator, the lag, the fundamental resonant
        pair and every higher harmonic the two banks have in common keep theirs; a harmonic
        that only the new settings have starts at zero, and one that only the old had is
        dropped (its contribution to the output at the switch goes into the lag state with
        the rest of the difference). Between two parallel realisations (H <= 2) the section
        states are copied as they are; when either side is a cascade (H >= 3) the marginal
        sections get the state with the same output contribution, pole by pole
        (:meth:`~resonant_ctrl.controller.discrete.DiscreteController.carry_over`), since a
        chain's states are its own signals. Without ``bumpless`` the output then jumps at the
        first update by the change of the direct feedthrough, at most
        :meth:`feedthrough_bound` ``= |Δb0| |e| + |Δ(b0' k_aw)| |u - v|`` per joint (plus the
        state output of a dropped harmonic, which :meth:`feedthrough_bound` includes). With
        ``bumpless`` (the default) the first update of the new bank also runs the old
        controllers on the same error and shifts each new lag state so that the output at the
        switch equals the old bank's (to rounding), the friction feedforward included (a
        changed estimate's step goes into the lag state too); the difference then fades with
        the lag pole (by ``-a1`` per step, 0.56 for the paper's design), so the largest extra step
        is ``(1 + a1)`` times the unprotected jump. The 1 kHz path pays nothing for this: the
        first update is an instance attribute that removes itself.
        """
        return self.handover(ControllerBank(settings), bumpless)

    def handover(self, new: ControllerBank, bumpless: bool = True) -> ControllerBank:
        """
        Return ``new`` (a fresh bank) continuing from this one's state, as :meth:`retuned`.

        The design (the costly part) is ``new``'s; this is the state transfer alone, cheap
        enough for the cycle boundary of a loop running on another thread.
        """
        for old, fresh in zip(self.controllers, new.controllers):
            if old.discrete.structure == fresh.discrete.structure == 'parallel':
                fresh.load_state(old.state())
            else:
                fresh.carry_over(old)
        new.output = list(self.output)
        if bumpless:
            # Two re-tunings between cycles: match the controllers that ran last.
            new._previous_ff = (self._previous_ff if self._previous
                                else (self._widths, list(self.friction_voltages), self._shape))
            new._previous = self._previous or self.controllers
            new.update = new._handover_update  # type: ignore[method-assign]
        return new

    def _handover_update(self, setpoints: Sequence[float], positions: Sequence[float],
                         velocities: Sequence[float] | None = None,
                         extra: Sequence[float] | None = None) -> list[float]:
        """Run the first cycle after :meth:`retuned`: match the old output, then step."""
        del self.update  # back to the class method from the next cycle on
        new_ff = (list(self._feedforward(velocities))
                  if self.friction and velocities is not None else [0.0] * len(self._gears))
        old_ff = self._previous_feedforward(velocities)
        for i, (old, fresh, gear) in enumerate(zip(self._previous, self.controllers,
                                                   self._gears)):
            error = gear * (setpoints[i] - positions[i])
            fresh.match_output(error, old.unsaturated_output(error) + old_ff[i] - new_ff[i])
        self._previous = ()
        self._previous_ff = (self._widths, [0.0] * len(self._gears), self._shape)
        return self.update(setpoints, positions, velocities, extra)  # the same extra for both

    def _previous_feedforward(self, velocities: Sequence[float] | None) -> list[float]:
        """Return the feedforward the bank before the handover would give now [V]."""
        widths, voltages, shape = self._previous_ff
        if velocities is None or not any(voltages):
            return [0.0] * len(self._gears)
        return feedforward(voltages, velocities, widths, shape)

    def feedthrough_bound(self, other: ControllerBank, setpoints: Sequence[float],
                          positions: Sequence[float]) -> list[float]:
        """
        Return, per joint, the jump a switch from ``other`` to this bank makes without handover.

        That is ``|v_this - v_other|`` before saturation for the same states and error: the
        change of the direct feedthrough times the error and the anti-windup excess.
        """
        bounds = []
        for i, (mine, theirs, gear) in enumerate(zip(self.controllers, other.controllers,
                                                     self._gears)):
            error = gear * (setpoints[i] - positions[i])
            saved = mine.state()
            if mine.discrete.structure == theirs.discrete.structure == 'parallel':
                mine.load_state(theirs.state())
            else:
                mine.carry_over(theirs)
            bounds.append(abs(mine.unsaturated_output(error) - theirs.unsaturated_output(error)))
            mine.load_state(saved)
        return bounds

    def robustness(self) -> list[Robustness]:
        """Return Ms, Mp, Mn of each joint's design."""
        return [design_robustness(design) for design in self.designs]
