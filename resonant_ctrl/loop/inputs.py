"""
Which joint state the controller node answers, and with what: the loop's logic without rclpy.

- :class:`LockstepPairing` (lockstep): a command answers the setpoint and the state with the
  same stamp, in whichever order the two arrive; the one that comes first waits (at most
  :data:`PENDING_LIMIT` of each). Until the first design (ω0 unknown) the pairs are kept, since
  the simulator waits for their answers, and :meth:`LockstepPairing.release` gives them back.
- :class:`InputWatch` (realtime): every state is answered at once with the setpoint of its
  instant (:class:`~resonant_ctrl.controller.setpoints.SetpointBuffer`), while the wall-clock
  age of both inputs is watched (:class:`~resonant_ctrl.monitoring.Freshness`). Stale
  setpoints make every answer the safe output (``stale_action``: zero volts, or hold the last
  good setpoint); stale joint states call for one zero-volt command (the simulator holds the
  last command). Each change is returned as an :class:`InputEvent`; control resumes by itself
  when fresh data return.

The clock is an argument (monotonic seconds), so the tests drive it. The node converts the
messages, publishes what these classes return, and logs their events.
"""

from __future__ import annotations

from typing import Callable, NamedTuple, Sequence

from resonant_ctrl.controller.setpoints import Joints, SetpointBuffer
from resonant_ctrl.monitoring import Freshness

__all__ = ['Cycle', 'CONTROL', 'InputEvent', 'InputWatch', 'JOINT_STATES', 'LockstepPairing',
           'NOTHING', 'PENDING_LIMIT', 'Reply', 'SETPOINTS', 'ZERO_VOLTS']

#: How many unmatched lockstep setpoints or states are kept (a few hundred ms at 1 kHz).
PENDING_LIMIT = 2000

#: The inputs watched in realtime, as the events and ``/diagnostics`` name them.
SETPOINTS = 'setpoints'
JOINT_STATES = 'joint states'

#: What a :class:`Reply` asks for: control to its setpoint, publish zero volts, or nothing.
CONTROL = 'control'
ZERO_VOLTS = 'zero volts'
NOTHING = 'nothing'


_STILL: Joints = (0.0, 0.0, 0.0)


class Cycle(NamedTuple):
    """A lockstep cycle to answer: the setpoint, the state and the setpoint velocity."""

    stamp_ns: int
    setpoint: Joints
    state: Joints
    velocity: Joints = _STILL


class LockstepPairing:
    """
    Pair the setpoints and the states of a lockstep graph by stamp.

    Parameters
    ----------
    limit
        How many unmatched setpoints (and as many states) are kept; beyond it the oldest goes.
    holding
        Whether the pairs are kept until :meth:`release` (no design yet) rather than
        returned at once.

    """

    def __init__(self, limit: int = PENDING_LIMIT, holding: bool = True) -> None:
        """Start with nothing pending."""
        if limit < 1:
            raise ValueError(f'limit must be >= 1, got {limit!r}')
        self.limit = limit
        self.holding = holding
        self.setpoints: dict[int, Joints] = {}
        self.states: dict[int, Joints] = {}
        #: The velocities of the pending setpoints [rad/s].
        self.velocities: dict[int, Joints] = {}
        #: The cycles paired while holding, in their order.
        self.held: list[Cycle] = []

    def add_setpoint(self, stamp_ns: int, setpoint: Joints,
                     velocity: Joints = _STILL) -> Cycle | None:
        """Return the cycle to answer now if the state of ``stamp_ns`` is there, else None."""
        state = self.states.pop(stamp_ns, None)
        if state is None:
            if len(self.setpoints) >= self.limit:
                self.velocities.pop(next(iter(self.setpoints)), None)
            self._remember(self.setpoints, stamp_ns, setpoint)
            self.velocities[stamp_ns] = velocity
            return None
        return self._paired(Cycle(stamp_ns, setpoint, state, velocity))

    def add_state(self, stamp_ns: int, state: Joints) -> Cycle | None:
        """Return the cycle to answer now if the setpoint of ``stamp_ns`` is there, else None."""
        setpoint = self.setpoints.pop(stamp_ns, None)
        if setpoint is None:
            self._remember(self.states, stamp_ns, state)
            return None
        return self._paired(Cycle(stamp_ns, setpoint, state,
                                  self.velocities.pop(stamp_ns, _STILL)))

    def release(self) -> list[Cycle]:
        """
        Stop holding (the controllers are designed) and return the cycles held, oldest first.

        Every later pair is returned at once by :meth:`add_setpoint` or :meth:`add_state`.
        """
        self.holding = False
        held, self.held = self.held, []
        return held

    def _paired(self, cycle: Cycle) -> Cycle | None:
        if self.holding:
            self.held.append(cycle)
            return None
        return cycle

    def _remember(self, pending: dict[int, Joints], stamp_ns: int, value: Joints) -> None:
        if len(pending) >= self.limit:
            pending.pop(next(iter(pending)))
        pending[stamp_ns] = value


class InputEvent(NamedTuple):
    """
    A realtime input that went stale, or is fresh again.

    Attributes
    ----------
    what
        :data:`SETPOINTS` or :data:`JOINT_STATES`.
    stale
        True: it went stale; False: fresh again (control resumes).
    age
        Age [s] of its last good message when it went stale (0 for a recovery).
    timeout
        The stale timeout [s].
    zero_volts
        The safe output is zero volts: the controller states restart from zero (False when
        the stale setpoints are held).
    publish_zero
        One zero-volt command is due now, stamped like the last answer (stale joint states:
        no state to answer, and the simulator holds the last command).

    """

    what: str
    stale: bool
    age: float = 0.0
    timeout: float = 0.0
    zero_volts: bool = False
    publish_zero: bool = False

    def describe(self) -> str:
        """Return the event in words, as the node logs it."""
        if not self.stale:
            return f'{self.what} fresh again: control resumes'
        action = 'zero volts' if self.zero_volts else 'holding the last setpoint'
        return (f'{self.what} stale: no good message for {self.age:.3f} s (timeout '
                f'{self.timeout:g} s): {action}')


class Reply(NamedTuple):
    """
    What to do with a realtime joint state, and the input events that came with it.

    ``action`` is :data:`CONTROL` (control to ``setpoint``), :data:`ZERO_VOLTS` (publish zero
    volts as its answer) or :data:`NOTHING` (no answer: the path has not started).
    """

    action: str
    setpoint: Joints | None = None
    events: tuple[InputEvent, ...] = ()
    #: The setpoint's velocity [rad/s] (zero for the held setpoint of stale inputs).
    velocity: Joints = _STILL


_NO_EVENTS: tuple[InputEvent, ...] = ()
_SETPOINTS_FRESH = InputEvent(SETPOINTS, False)
_STATES_FRESH = InputEvent(JOINT_STATES, False)
_NO_ANSWER = Reply(NOTHING)


class InputWatch:
    """
    The realtime inputs of the controller: the setpoint of each state, and their staleness.

    Parameters
    ----------
    stale_timeout
        Wall-clock age [s] beyond which an input is stale, > 0; also the longest setpoint
        extrapolation.
    stale_action
        ``'zero'``: zero volts while the setpoints are stale; ``'hold'``: control to the last
        good setpoint.
    clock
        Monotonic clock [s].

    """

    def __init__(self, stale_timeout: float, stale_action: str,
                 clock: Callable[[], float]) -> None:
        """Start with nothing seen (nothing stale: waiting)."""
        if stale_action not in ('zero', 'hold'):
            raise ValueError(f"stale_action must be 'zero' or 'hold', got {stale_action!r}")
        self.clock = clock
        self.zero_on_stale = stale_action == 'zero'
        self.setpoint_age = Freshness(stale_timeout, clock)
        self.state_age = Freshness(stale_timeout, clock)
        self.setpoints = SetpointBuffer(horizon_ns=int(stale_timeout * 1e9))
        self.latest_setpoint: Joints | None = None
        #: Inputs that went stale so far.
        self.stale_events = 0
        #: States answered with the safe output (stale setpoints).
        self.safe_cycles = 0

    def add_setpoint(self, stamp_ns: int, setpoint: Joints,
                     velocity: Sequence[float]) -> InputEvent | None:
        """Keep a good setpoint; return the recovery event if the setpoints were stale."""
        self.latest_setpoint = setpoint
        self.setpoints.add(stamp_ns, setpoint, velocity)
        return _SETPOINTS_FRESH if self.setpoint_age.seen(self.clock()) else None

    def answer(self, stamp_ns: int) -> Reply:
        """
        Return how to answer the good state stamped ``stamp_ns``.

        Before the first setpoint: nothing. With stale setpoints: the safe output (zero volts,
        or control to the last good setpoint). Else control to the setpoint of the state's
        instant, exact or extrapolated (nothing if the state is older than every setpoint).
        """
        now = self.clock()
        events = (_STATES_FRESH,) if self.state_age.seen(now) else _NO_EVENTS
        if self.latest_setpoint is None:
            return Reply(NOTHING, None, events) if events else _NO_ANSWER
        if self.setpoint_age.expired(now):
            events += (self._went_stale(SETPOINTS, self.setpoint_age, now),)
        if self.setpoint_age.stale:
            self.safe_cycles += 1
            if self.zero_on_stale:
                return Reply(ZERO_VOLTS, None, events)
            return Reply(CONTROL, self.latest_setpoint, events)
        setpoint = self.setpoints.at(stamp_ns)
        if setpoint is None:
            return Reply(NOTHING, None, events) if events else _NO_ANSWER
        return Reply(CONTROL, setpoint, events, self.setpoints.velocity)

    def check(self) -> tuple[InputEvent, ...]:
        """Return the inputs that have just gone stale (the node's watchdog timer)."""
        now = self.clock()
        events = _NO_EVENTS
        if self.setpoint_age.expired(now):
            events += (self._went_stale(SETPOINTS, self.setpoint_age, now),)
        if self.state_age.expired(now):
            events += (self._went_stale(JOINT_STATES, self.state_age, now),)
        return events

    def resume(self) -> None:
        """
        Restart the ages of the fresh inputs after a design: the node was busy, not the inputs.

        A design with its robustness figures takes 10-50 ms, the first one 0.4 s (it imports
        scipy.optimize); what arrived meanwhile is queued, and without this the watchdog would
        take the node's own pause for stale setpoints and command zero volts.
        """
        now = self.clock()
        for age in (self.setpoint_age, self.state_age):
            if age.last is not None and not age.stale:
                age.last = now

    def stale_inputs(self) -> list[str]:
        """Return the names of the inputs that are stale now."""
        return [name for name, age in ((SETPOINTS, self.setpoint_age),
                                       (JOINT_STATES, self.state_age)) if age.stale]

    def problem(self) -> str:
        """Return what is stale and the safe output, for ``/diagnostics``, or '' if nothing."""
        stale = self.stale_inputs()
        if not stale:
            return ''
        zero = self.zero_on_stale or JOINT_STATES in stale
        return f'{" and ".join(stale)} stale: safe output ({"zero volts" if zero else "hold"})'

    def values(self) -> dict[str, float | int]:
        """Return the ages and counts as ``/diagnostics`` key-value pairs."""
        setpoints = self.setpoints
        return {
            'setpoint_age_s': self.setpoint_age.age(),
            'state_age_s': self.state_age.age(),
            'stale_events': self.stale_events,
            'safe_cycles': self.safe_cycles,
            'setpoints_exact': setpoints.exact,
            'setpoints_extrapolated': setpoints.extrapolated,
            'states_before_first_setpoint': setpoints.missing,
        }

    def _went_stale(self, what: str, age: Freshness, now: float) -> InputEvent:
        self.stale_events += 1
        states = what == JOINT_STATES
        return InputEvent(what, True, age.age(now), age.timeout,
                          zero_volts=states or self.zero_on_stale, publish_zero=states)
