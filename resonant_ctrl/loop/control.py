"""
The controller node's core: the three controllers, their design, and which state they answer.

:class:`ControlCore` is the control loop without rclpy, driven by the messages' contents and
returning what to publish:

- **The design and ω0.** The controllers are designed for the ω0 that counts
  (:func:`~resonant_ctrl.controller.bank.resolve_omega0`: the ``omega0`` parameter, or the
  reference's ``/trajectory/omega0`` while it is 0). :meth:`ControlCore.configure` (new
  parameter values) and :meth:`ControlCore.reference_omega0` (a new ω0 of the reference)
  re-design with the bumpless handover; a design that fails raises ``ValueError`` and leaves
  everything as it was (the parameter values, the topic's ω0, the controllers). Every change
  returns a :class:`Design` record, what the node publishes on ``~/design`` and the run's
  closed-loop model re-designs from.
- **The cycle.** Lockstep: a command answers the setpoint and the state with the same stamp
  (:class:`~resonant_ctrl.loop.inputs.LockstepPairing`), held until the first design.
  Realtime: every state is answered at once with the setpoint of its instant while the
  inputs' wall-clock ages are watched (:class:`~resonant_ctrl.loop.inputs.InputWatch`); a
  stale input that calls for zero volts restarts the controllers from zero.
- **A non-finite output is never returned**: the controllers are reset and zero volts go out
  instead (the :class:`Command` says so).
- **Diagnostics as data**: :meth:`ControlCore.status` gives the level, the message and the
  values of ``/diagnostics``.

:func:`resonant_ctrl.loop.closed_loop.simulate` runs this class too, so the graph and its
oracle answer each cycle with the same code. Designs may come from another thread than the
cycles (the node's executor beside its realtime loop thread): the controllers are replaced
under a lock, between two cycles.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Any, Callable, Iterable, Mapping, NamedTuple, Sequence

from resonant_ctrl.controller.bank import BankSettings, ControllerBank
from resonant_ctrl.controller.baseline import BaselineBank
from resonant_ctrl.loop.inputs import (
    CONTROL, InputEvent, InputWatch, LockstepPairing, ZERO_VOLTS)
from resonant_ctrl.omega0 import resolve_omega0

__all__ = ['Answer', 'Command', 'ControlCore', 'Design', 'ERROR', 'OK', 'WARN']

Joints = tuple[float, float, float]
#: ``settings_of(values, omega0)``: the controllers' settings of parameter values and an ω0.
SettingsOf = Callable[[Mapping[str, Any], float], BankSettings]

#: Levels of :meth:`ControlCore.status`, the bytes of ``diagnostic_msgs/DiagnosticStatus``.
OK, WARN, ERROR = 0, 1, 2

_STILL: Joints = (0.0, 0.0, 0.0)


class Command(NamedTuple):
    """
    Motor voltages to publish, answering the state stamped ``stamp_ns``.

    ``voltages`` is a list that the next cycle may reuse: publish it before the next one.
    ``nonfinite`` holds the controllers' output when it was not finite (zero volts went out
    instead and the controllers were reset), else None. ``safe``: the safe output of stale
    inputs (zero volts), which no controller cycle computed.
    """

    stamp_ns: int
    voltages: list[float]
    nonfinite: tuple[float, ...] | None = None
    safe: bool = False


class Answer(NamedTuple):
    """What one input gives: a command to publish (or None) and the input events to report."""

    command: Command | None = None
    events: tuple[InputEvent, ...] = ()


class Design(NamedTuple):
    """
    A change of the controllers: a design, a re-design or a reset (``~/design``'s record).

    Attributes
    ----------
    what
        ``'initial design'``, ``'re-designed'`` or ``'reset'``.
    after_stamp_ns
        The stamp of the last state the controllers before the change answered (None before
        the first cycle).
    settings
        The settings in force from now on.
    values
        The parameter values they were designed from (None for settings given directly).
    reset
        The states start again from zero (``~/reset``) instead of the bumpless handover.
    commands
        Lockstep: the cycles held until the first design, answered now, oldest first.

    """

    what: str
    after_stamp_ns: int | None
    settings: BankSettings
    values: Mapping[str, Any] | None = None
    reset: bool = False
    commands: tuple[Command, ...] = ()

    def describe(self) -> str:
        """Return the change in words: what, and after which cycle."""
        after = ('' if self.after_stamp_ns is None or self.what == 'initial design'
                 else f' after the cycle stamped {self.after_stamp_ns} ns')
        return f'{self.what}{after}'


_NOTHING = Answer()
_ZERO = [0.0, 0.0, 0.0]


class ControlCore:
    """
    Three controllers answering joint states with motor voltages (see the module docstring).

    Parameters
    ----------
    lockstep
        Pair setpoints and states by stamp (lockstep) rather than answer every state at once
        (realtime).
    stale_timeout, stale_action, clock
        Realtime: the inputs' stale timeout [s], the safe output (``'zero'`` or ``'hold'``)
        and the monotonic clock [s] their ages are measured with
        (:class:`~resonant_ctrl.loop.inputs.InputWatch`).
    baseline
        ``'pd'`` or ``'pid'``: the λ-tuned baseline controllers of the same settings
        (:class:`~resonant_ctrl.controller.baseline.BaselineBank`), which cannot re-design.
    settings_of
        ``settings_of(values, omega0)``: the settings that parameter values give for an ω0
        (the configuration's :func:`resonant_ctrl.config.bank_settings`), for
        :meth:`configure`; without it only :meth:`design` designs.
    excitation, excitation_start
        An identification experiment: ``excitation(t)``, the voltages [V] added to the
        controllers' outputs before their saturation at ``t`` [s] after ``excitation_start``
        [s] past the first cycle (:mod:`resonant_ctrl.identification.excitation`); the
        controllers keep tracking beneath it.

    """

    def __init__(self, lockstep: bool = True, stale_timeout: float = 0.2,
                 stale_action: str = 'zero',
                 clock: Callable[[], float] = time.monotonic,
                 baseline: str | None = None,
                 settings_of: SettingsOf | None = None,
                 excitation: Callable[[float], Iterable[float]] | None = None,
                 excitation_start: float = 0.0) -> None:
        """Start without a design: nothing is answered until the first one."""
        if excitation is not None and baseline is not None:
            raise ValueError('an experiment excites the resonant controllers, not a baseline')
        self.lockstep = lockstep
        self.excitation = excitation
        self.excitation_start_ns = int(round(excitation_start * 1e9))
        #: The stamp of the first cycle (the experiment's time origin).
        self.first_stamp: int | None = None
        self.settings_of = settings_of
        self.baseline = baseline
        self.bank: ControllerBank | BaselineBank | None = None
        #: The parameter values of the design in force, and the reference's ω0 [rad/s].
        self.values: Mapping[str, Any] | None = None
        self.topic_omega0 = math.nan
        self.pairing: LockstepPairing | None = LockstepPairing() if lockstep else None
        self.watch: InputWatch | None = (
            None if lockstep else InputWatch(stale_timeout, stale_action, clock))
        #: The stamp of the last command returned, and of the last state the controllers
        #: answered.
        self.last_stamp: int | None = None
        self.updated_stamp: int | None = None
        self.nonfinite_outputs = 0
        self.lock = threading.Lock()
        self._baseline_settings: BankSettings | None = None
        #: The non-finite output that the last cycle replaced with zero volts.
        self._nonfinite: tuple[float, ...] | None = None

    @classmethod
    def from_values(cls, values: Mapping[str, Any], settings_of: SettingsOf,
                    clock: Callable[[], float] = time.monotonic,
                    excitation: Callable[[float], Iterable[float]] | None = None
                    ) -> ControlCore:
        """Return the core of the controller node's parameter values (not designed yet)."""
        return cls(values['mode'] == 'lockstep', values['stale_timeout'],
                   values['stale_action'], clock, settings_of=settings_of,
                   excitation=excitation, excitation_start=values['experiment.start'])

    @property
    def settings(self) -> BankSettings | None:
        """Return the settings of the controllers in force (None before the first design)."""
        bank = self.bank
        if bank is None:
            return None
        return bank.settings if isinstance(bank, ControllerBank) else self._baseline_settings

    # -- design ---------------------------------------------------------------------------

    def omega0(self, values: Mapping[str, Any] | None = None) -> float:
        """Return the ω0 that counts for ``values`` (default: those in force); NaN if unknown."""
        values = self.values if values is None else values
        configured = values['omega0'] if values is not None else 0.0
        return resolve_omega0(configured, self.topic_omega0)

    def configure(self, values: Mapping[str, Any]) -> Design | None:
        """
        Take new parameter values and design for them, if they change the design.

        Returns the change, or None (the same design, or ω0 still unknown). Raises
        ``ValueError`` with the reason when they give no valid design: then nothing changes.
        """
        if self.settings_of is None:
            raise TypeError('configure() needs the settings_of function (see ControlCore)')
        omega0 = self.omega0(values)
        if not math.isfinite(omega0):
            self.values = values
            return None
        design = self.design(self.settings_of(values, omega0), values)
        self.values = values
        return design

    def reference_omega0(self, omega0: float) -> Design | None:
        """
        Take the reference's ω0 [rad/s] and design for it if it is the one that counts.

        Raises ``ValueError`` when it gives no valid design: the previous ω0 stays.
        """
        previous, self.topic_omega0 = self.topic_omega0, omega0
        try:
            return self.configure(self.values) if self.values is not None else None
        except ValueError:
            self.topic_omega0 = previous
            raise

    def design(self, settings: BankSettings,
               values: Mapping[str, Any] | None = None) -> Design | None:
        """
        Design the controllers for ``settings``: the first design, or a bumpless re-design.

        Returns None if ``settings`` are those in force. Raises ``ValueError`` (the message
        names the joint) if the design is invalid; the controllers in force stay.
        """
        if self.bank is not None and settings == self.settings:
            return None
        if self.baseline is not None:
            if self.bank is not None:
                raise ValueError('a baseline controller cannot be re-designed')
            fresh: ControllerBank | BaselineBank = BaselineBank(self.baseline, settings)
            self._baseline_settings = settings
        else:
            fresh = ControllerBank(settings)  # the slow part, outside the lock
        with self.lock:
            first = self.bank is None
            current = self.bank
            self.bank = (current.handover(fresh) if isinstance(current, ControllerBank)
                         and isinstance(fresh, ControllerBank) else fresh)
            after = self.updated_stamp
        commands: tuple[Command, ...] = ()
        if first and self.pairing is not None:
            answered = (self._control(*cycle) for cycle in self.pairing.release())
            commands = tuple(command for command in answered if command is not None)
        return Design('initial design' if first else 're-designed', after, settings, values,
                      commands=commands)

    def reset(self) -> Design | None:
        """Start every controller state again from zero (``~/reset``); None without a design."""
        if self.bank is None:
            return None
        with self.lock:
            self._reset_bank()
            after = self.updated_stamp
        settings = self.settings
        assert settings is not None
        return Design('reset', after, settings, self.values, reset=True)

    def _reset_bank(self) -> None:
        bank = self.bank
        if bank is None:
            return
        if isinstance(bank, ControllerBank):
            bank.reset()
        else:
            for controller in bank.controllers:
                controller.reset()

    # -- the cycle ------------------------------------------------------------------------

    def on_setpoint(self, stamp_ns: int, setpoint: Joints,
                    velocity: Sequence[float] = _STILL) -> Answer:
        """
        Take a good setpoint and its velocity [rad/s] (zeros if not three values).

        Lockstep: the command of its cycle if the state of its stamp is there. Realtime: it is
        kept for the states of its instant; the answer reports the setpoints' recovery.
        """
        watch = self.watch
        if watch is not None:
            event = watch.add_setpoint(stamp_ns, setpoint, velocity)
            return _NOTHING if event is None else Answer(None, (event,))
        assert self.pairing is not None
        cycle = self.pairing.add_setpoint(
            stamp_ns, setpoint,
            (velocity[0], velocity[1], velocity[2]) if len(velocity) == 3 else _STILL)
        return _NOTHING if cycle is None else Answer(self._control(*cycle))

    def on_state(self, stamp_ns: int, state: Joints) -> Answer:
        """
        Take a good joint state; return the command that answers it, if any.

        Realtime: the setpoint of its instant, or the safe output while the setpoints are
        stale, or nothing before the first setpoint or the first design.
        """
        watch = self.watch
        if watch is None:
            assert self.pairing is not None
            cycle = self.pairing.add_state(stamp_ns, state)
            return _NOTHING if cycle is None else Answer(self._control(*cycle))
        reply = watch.answer(stamp_ns)
        events = reply.events
        if events:
            self._apply(events)
        command = None
        if reply.action == CONTROL:
            assert reply.setpoint is not None
            command = self._control(stamp_ns, reply.setpoint, state, reply.velocity)
        elif reply.action == ZERO_VOLTS:
            command = self._zero(stamp_ns)
        return _NOTHING if command is None and not events else Answer(command, events)

    def watchdog(self) -> Answer:
        """
        Realtime: report the inputs that have just gone stale (the node's periodic check).

        Stale joint states call for one zero-volt command, stamped as the last answer so that
        it is not out of order (none before the first answer).
        """
        assert self.watch is not None
        events = self.watch.check()
        if not events:
            return _NOTHING
        self._apply(events)
        command = None
        if self.last_stamp is not None and any(event.publish_zero for event in events):
            command = self._zero(self.last_stamp)
        return Answer(command, events)

    def halt(self) -> Command | None:
        """
        Return the zero-volt command of a stop (the node deactivated), or None before any answer.

        It is stamped as the last answer, so that it is not out of order.
        """
        return None if self.last_stamp is None else self._zero(self.last_stamp)

    def cycle(self, stamp_ns: int, setpoint: Joints, state: Joints,
              velocity: Joints = _STILL) -> list[float]:
        """
        Answer one lockstep cycle whose setpoint and state are both here: the voltages [V].

        The cycle that :meth:`on_setpoint` and :meth:`on_state` form when both inputs of a stamp
        are there (the closed-loop simulation's step, which has no messages to pair); zero
        volts before the first design. The list is reused by the next cycle.
        """
        voltages = self._update(stamp_ns, setpoint, state, velocity)
        return _ZERO if voltages is None else voltages

    def _apply(self, events: tuple[InputEvent, ...]) -> None:
        for event in events:
            if event.stale and event.zero_volts and self.bank is not None:
                with self.lock:  # the states no longer match the plant: restart from zero
                    self._reset_bank()

    def _control(self, stamp_ns: int, setpoint: Joints, state: Joints,
                 velocity: Joints = _STILL) -> Command | None:
        voltages = self._update(stamp_ns, setpoint, state, velocity)
        if voltages is None:
            return None
        nonfinite, self._nonfinite = self._nonfinite, None
        return Command(stamp_ns, voltages, nonfinite)

    def _update(self, stamp_ns: int, setpoint: Joints, state: Joints,
                velocity: Joints) -> list[float] | None:
        """Run the controllers once; zero volts (and a reset) for a non-finite output."""
        with self.lock:
            bank = self.bank
            if bank is None:
                return None  # realtime before ω0 is known: the simulator holds zero volts
            if self.excitation is None:
                voltages = bank.update(setpoint, state, velocity)
            else:
                voltages = bank.update(setpoint, state, velocity, self._excite(stamp_ns))
            self.updated_stamp = self.last_stamp = stamp_ns
            if math.isfinite(voltages[0] + voltages[1] + voltages[2]):
                return voltages
            self.nonfinite_outputs += 1
            self._nonfinite = tuple(voltages)
            self._reset_bank()
            return _ZERO

    def _excite(self, stamp_ns: int) -> tuple[float, ...]:
        if self.first_stamp is None:
            self.first_stamp = stamp_ns
        assert self.excitation is not None
        t = (stamp_ns - self.first_stamp - self.excitation_start_ns) * 1e-9
        return tuple(self.excitation(t))

    def _zero(self, stamp_ns: int) -> Command:
        self.last_stamp = stamp_ns
        return Command(stamp_ns, _ZERO, safe=True)

    # -- diagnostics ----------------------------------------------------------------------

    def status(self, summary: Mapping[str, Any]) -> tuple[int, str, dict[str, Any]]:
        """
        Return ``/diagnostics``' level, message and values, with a period's loop statistics.

        ``summary`` is :meth:`resonant_ctrl.timing.LoopStatistics.summary_and_reset`'s (its
        ``cycles``, ``missed`` and ``late`` set the level; all of it is in the values).
        """
        stale = self.watch.problem() if self.watch is not None else ''
        if stale:
            level, message = ERROR, stale
        elif self.bank is None:
            level, message = WARN, 'waiting for omega0'
        elif summary['cycles'] == 0:
            level, message = WARN, 'no cycles in this period'
        elif summary['missed'] > 0 or summary['late'] > 0:
            level, message = WARN, 'late or missed cycles'
        else:
            level, message = OK, 'running'
        values: dict[str, Any] = dict(summary)
        values['nonfinite_outputs'] = self.nonfinite_outputs
        if self.watch is not None:
            values.update(self.watch.values())
        settings = self.settings
        if settings is not None:
            values['omega0'] = settings.omega0
        if isinstance(self.bank, ControllerBank):
            values['saturated_joints'] = sum(c.saturated for c in self.bank.controllers)
        return level, message, values
