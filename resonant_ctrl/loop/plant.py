"""
The motor simulator's core: the simulated arm stepped in lockstep, or on the wall clock.

:class:`LockstepPlant` is the lockstep protocol: the simulator owns time, publishes state k
stamped ``k ts``, and advances only with the command stamped ``k ts``; any other command is
dropped as out of order or from the future. :func:`resonant_ctrl.loop.closed_loop.simulate`
steps its motors through the same class.

:class:`WallClockPlant` is the simulated arm of a realtime run, as a real arm lives. Time is
an absolute grid of sample instants ``k ts`` (integer nanoseconds of the system clock, the time
base of every stamp in a realtime graph). :meth:`WallClockPlant.advance` brings the
motors to the latest grid instant that has passed, however late it is called: a tick that
comes late or not at all loses no simulated time, it only delays the measurement. A command
is applied from the instant it arrived (:meth:`WallClockPlant.command`), as an amplifier
applies it: the voltage changes inside a sample are integrated exactly
(:meth:`resonant_ctrl.sim.motor.MotorBank.step_segments`). Between commands the last voltage
holds.

No rclpy here; the node feeds it arrival times and stamps.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import NamedTuple, Sequence

from resonant_ctrl.sim.motor import JointDrives


#: What :meth:`LockstepPlant.command` did: stepped (publish the next state), the last step of
#: the run was taken, or the command was dropped.
STEPPED = 'stepped'
FINISHED = 'finished'
OUT_OF_ORDER = 'out_of_order'
FUTURE = 'future'


class LockstepStep(NamedTuple):
    """The outcome of a lockstep command, and the stamp of the state to publish next [ns]."""

    outcome: str
    stamp_ns: int


class LockstepPlant:
    """
    The lockstep protocol around the motors: one step per command stamped like the state.

    Parameters
    ----------
    motors
        The motors, in their start state.
    ts_ns
        The sample time [ns].
    total_steps
        Steps of the run (0: unlimited): the command of the last one finishes it.
    delay
        Input delay [s], ``0 <= delay < ts``: command k applies from ``k ts + delay``, the one
        before it until then (a realtime loop's answer time, for the closed-loop model; the
        lockstep graph has none).

    """

    def __init__(self, motors: JointDrives, ts_ns: int, total_steps: int = 0,
                 delay: float = 0.0) -> None:
        """Start before step 0 (nothing published)."""
        ts = motors.ts
        if not 0.0 <= delay < ts:
            raise ValueError(f'delay must be >= 0 and < ts = {ts} s, got {delay!r}')
        self.motors = motors
        self.ts_ns = ts_ns
        self.total_steps = total_steps
        self.delay = delay
        self._segments = (delay, ts - delay)
        self._previous: Sequence[float] = (0.0, 0.0, 0.0)
        #: The step whose command is awaited, and whether state 0 is out.
        self.step = 0
        self.started = False
        #: Commands dropped: not the current step's.
        self.stale = 0

    def start(self) -> int:
        """Start the run: return the stamp of state 0 [ns], to publish."""
        self.started = True
        return 0

    def command(self, stamp_ns: int, voltages: Sequence[float]) -> LockstepStep:
        """Apply the command of the current step and advance, or drop any other."""
        expected = self.step * self.ts_ns
        if stamp_ns != expected or not self.started:
            self.stale += 1
            return LockstepStep(OUT_OF_ORDER if stamp_ns < expected else FUTURE, expected)
        if self.delay:
            self.motors.step_segments(self._segments, (self._previous, voltages))
            self._previous = (voltages[0], voltages[1], voltages[2])
        else:
            self.motors.step(voltages)
        self.step += 1
        stamp = self.step * self.ts_ns
        if self.total_steps and self.step >= self.total_steps:
            return LockstepStep(FINISHED, stamp)
        return LockstepStep(STEPPED, stamp)


@dataclass
class PlantCounts:
    """What happened to the samples and commands since the start."""

    #: Grid samples the model has advanced over.
    samples: int = 0
    #: Samples advanced over but not published, because a later one was already due.
    skipped: int = 0
    #: Commands that answered the published sample after the next one was due.
    late_commands: int = 0
    #: Sample periods, from the first command on, in which no answer to the previous sample
    #: arrived (the voltage held).
    held_periods: int = 0
    #: Largest delay of an advance behind the first grid instant it covers [ns].
    max_lag_ns: int = 0
    #: Longest interval between two commands arriving, from the first command on [ns].
    max_command_gap_ns: int = 0


class WallClockPlant:
    """
    Advance the motors (:class:`~resonant_ctrl.sim.motor.JointDrives`) on a wall-clock grid.

    Commands are applied when they arrive. Until the first one the arm is held where it
    starts, as the brakes of a drive that is not yet enabled hold a real arm: the grid and its
    samples run on, the motors do not move. Unloaded motors at rest at 0 V would not move anyway
    (``dynamics: linear``); an arm under gravity (``dynamics: mujoco``) would otherwise fall for
    the seconds the graph takes to close the loop and start the path tens of mm off.

    Parameters
    ----------
    bank
        The motors, in their start state.
    start_ns
        A wall-clock instant [ns]; the grid's first sample is the last multiple of ``ts`` at or
        before it (the motors are at rest there).

    """

    def __init__(self, bank: JointDrives, start_ns: int) -> None:
        """Place the motors at the first grid instant."""
        self.bank = bank
        self.ts_ns = int(round(bank.ts * 1e9))
        if abs(self.ts_ns - bank.ts * 1e9) > 1e-3:
            raise ValueError(f'ts must be a whole number of nanoseconds, got {bank.ts!r} s')
        ts_ns = self.ts_ns
        #: The grid instant the motors' state describes [ns].
        self.now_ns = start_ns // ts_ns * ts_ns
        self.first_ns = self.now_ns
        self.voltages: tuple[float, ...] = tuple(0.0 for _ in bank.voltages)
        self._pending: deque[tuple[int, tuple[float, ...]]] = deque()
        #: The stamp of the last published sample, and whether a command has answered it.
        self.published_ns: int | None = None
        self._answered = True
        self._commanded = False
        self._last_arrival_ns: int | None = None
        self.counts = PlantCounts()

    def due_ns(self, wall_ns: int) -> int:
        """Return the latest grid instant at or before ``wall_ns``."""
        return wall_ns // self.ts_ns * self.ts_ns

    def command(self, voltages: Sequence[float], arrival_ns: int,
                answers_ns: int | None = None) -> None:
        """
        Apply ``voltages`` from ``arrival_ns`` on (they take effect when the model gets there).

        ``answers_ns`` is the stamp of the state the command answers, for the late count.
        """
        if self._last_arrival_ns is not None:
            gap = arrival_ns - self._last_arrival_ns
            if gap > self.counts.max_command_gap_ns:
                self.counts.max_command_gap_ns = gap
        self._last_arrival_ns = arrival_ns
        self._pending.append((arrival_ns, tuple(voltages)))
        self._commanded = True
        if answers_ns is not None and answers_ns == self.published_ns and not self._answered:
            self._answered = True
            if arrival_ns >= answers_ns + self.ts_ns:
                self.counts.late_commands += 1

    def advance(self, wall_ns: int) -> int:
        """
        Advance over every grid sample due at ``wall_ns``; return how many (0: none due yet).

        The caller then publishes the state, stamped :attr:`now_ns`, and calls
        :meth:`published`.
        """
        target = self.due_ns(wall_ns)
        if target <= self.now_ns:
            return 0
        ts_ns = self.ts_ns
        ts = self.bank.ts
        count = (target - self.now_ns) // ts_ns
        pending = self._pending
        for _ in range(count):
            start = self.now_ns
            end = start + ts_ns
            if not self._commanded:
                pass  # held, as by the brakes of a drive not yet enabled (see the class)
            elif not pending or pending[0][0] >= end:
                self.bank.step(self.voltages)
            else:
                durations = []
                segments = []
                at = start
                while pending and pending[0][0] < end:
                    arrival, voltages = pending.popleft()
                    arrival = max(arrival, start)
                    if arrival > at:
                        durations.append((arrival - at) * 1e-9)
                        segments.append(self.voltages)
                        at = arrival
                    self.voltages = voltages
                durations.append(ts - sum(durations))
                segments.append(self.voltages)
                self.bank.step_segments(durations, segments)
            self.now_ns = end
        counts = self.counts
        counts.samples += count
        counts.skipped += count - 1
        if not self._commanded:
            pass  # before the first command nothing is expected (the path has not started)
        elif self.published_ns is not None and not self._answered:
            counts.held_periods += count
        elif count > 1:
            counts.held_periods += count - 1
        lag = wall_ns - (self.now_ns - count * ts_ns + ts_ns)
        if lag > counts.max_lag_ns:
            counts.max_lag_ns = lag
        return count

    def published(self) -> None:
        """Note that the state at :attr:`now_ns` went out and awaits its command."""
        self.published_ns = self.now_ns
        self._answered = False

    def hold(self, voltages: Sequence[float], wall_ns: int) -> None:
        """Apply ``voltages`` from ``wall_ns`` (a watchdog's zero volts: not a command)."""
        self._pending.append((wall_ns, tuple(voltages)))
        self._commanded = True

    @property
    def sim_time(self) -> float:
        """Return the simulated time since the first grid instant [s]."""
        return (self.now_ns - self.first_ns) * 1e-9
