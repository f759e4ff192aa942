"""
The trajectory node's core: which references are due, stamped and evaluated, and path switches.

:class:`ReferenceScheduler` releases the references of a grid of stamps ``k / rate``, each
evaluated at its own stamp, ``lookahead_steps`` ahead of a clock:

- **lockstep** (:meth:`ReferenceScheduler.on_clock`): the simulated ``/clock``; each tick
  ``t`` releases the stamps up to ``t + lookahead``. A clock that goes back restarts the
  references there; one that jumps further ahead than a tick can release (``lookahead_steps``
  + :data:`CATCH_UP_STEPS`) is resynchronised instead of caught up reference by reference.
- **realtime** (:meth:`ReferenceScheduler.on_wall_clock`): the system clock, once the path has
  started (:meth:`ReferenceScheduler.start`, at a grid instant); the path's t = 0 is that
  stamp. References that fell further behind than a catch-up are resynchronised likewise.
- ``duration`` (> 0) ends the path: no stamp at or after it (counted from the start).
- **A path switch** (:meth:`ReferenceScheduler.switch_to`) takes effect from the next stamp
  not yet released, through :class:`~resonant_ctrl.trajectory.switch.SwitchedTrajectory`
  (no jump in position, velocity or acceleration); before the start the new path simply
  replaces the old.

The clock is an argument (integer nanoseconds); the node publishes what is returned and logs
the clock events. :func:`resonant_ctrl.loop.closed_loop.simulate` takes its references from
the same class, ticked like the lockstep graph's ``/clock``.
"""

from __future__ import annotations

from typing import NamedTuple

from resonant_ctrl.trajectory.ellipse import TipState
from resonant_ctrl.trajectory.switch import SwitchedTrajectory, Trajectory

__all__ = ['CATCH_UP_STEPS', 'Release', 'ReferenceScheduler']

#: The most references beyond the lookahead that one tick releases before it resynchronises.
CATCH_UP_STEPS = 1000

#: What a :class:`Release` reports besides its references.
CLOCK_BACK = 'clock went back'
CLOCK_JUMP = 'clock jumped'


class Release(NamedTuple):
    """
    The references due at a tick: ``(stamp_ns, state)`` in stamp order.

    ``event`` is None, :data:`CLOCK_BACK` (the references restarted at ``at_ns``) or
    :data:`CLOCK_JUMP` (resynchronised at ``at_ns``, ``behind_ns`` past the next reference).
    """

    references: list[tuple[int, TipState]]
    event: str | None = None
    at_ns: int = 0
    behind_ns: int = 0


class ReferenceScheduler:
    """
    The tip references of a trajectory on a grid of stamps (see the module docstring).

    Parameters
    ----------
    trajectory
        The path.
    rate
        References per second [Hz], > 0.
    lookahead_steps
        How many steps ahead of the clock the references are released, >= 0.
    duration
        The path's duration [s]; 0: endless.

    """

    def __init__(self, trajectory: Trajectory, rate: float, lookahead_steps: int,
                 duration: float = 0.0) -> None:
        """Start with no reference released (lockstep: the first tick starts the grid)."""
        if not rate > 0.0:
            raise ValueError(f'rate must be > 0 Hz, got {rate!r}')
        if lookahead_steps < 0:
            raise ValueError(f'lookahead_steps must be >= 0, got {lookahead_steps!r}')
        #: The configured path, and what is evaluated (it blends into the path after a switch).
        self.path = trajectory
        self.trajectory = trajectory
        self.step_ns = int(round(1e9 / rate))
        self.lookahead_ns = lookahead_steps * self.step_ns
        self.max_catch_up_ns = (lookahead_steps + CATCH_UP_STEPS) * self.step_ns
        self.end_ns = int(round(duration * 1e9))
        #: The next stamp to release (None before the first tick or the start).
        self.next_ns: int | None = None
        #: Realtime: the stamp of the path's t = 0 (None: not started).
        self.start_ns: int | None = None
        self.previous: TipState | None = None
        self.released = 0
        self.clock_restarts = 0
        self.clock_jumps = 0
        self.switches = 0

    @property
    def started(self) -> bool:
        """Whether references are out (lockstep: after the first tick; realtime: the start)."""
        return self.next_ns is not None

    def on_clock(self, now_ns: int) -> Release:
        """Lockstep: the references due at the simulated time ``now_ns`` (t = stamp)."""
        event, behind = None, 0
        if self.next_ns is None or now_ns < self.next_ns - self.lookahead_ns - self.step_ns:
            if self.next_ns is not None:
                self.clock_restarts += 1
                event = CLOCK_BACK
            self.next_ns = now_ns  # first tick, or the clock went back: restart from here
            self.previous = None
        elif now_ns - self.next_ns > self.max_catch_up_ns and (
                not self.end_ns or self.next_ns < self.end_ns):
            self.clock_jumps += 1
            event, behind = CLOCK_JUMP, now_ns - self.next_ns
            self.next_ns = now_ns
            self.previous = None
        last_ns = now_ns + self.lookahead_ns
        if self.end_ns:
            last_ns = min(last_ns, self.end_ns - 1)
        return Release(self._release(last_ns, 0), event, now_ns, behind)

    def start(self, at_ns: int) -> int:
        """Realtime: start the path at the first grid stamp at or after ``at_ns``; return it."""
        step = self.step_ns
        self.start_ns = self.next_ns = -(-at_ns // step) * step
        self.previous = None
        return self.start_ns

    def on_wall_clock(self, now_ns: int) -> Release:
        """Realtime: the references due at the wall-clock time ``now_ns`` (t from the start)."""
        assert self.next_ns is not None and self.start_ns is not None, 'not started'
        last_ns = now_ns + self.lookahead_ns
        if self.end_ns:
            last_ns = min(last_ns, self.start_ns + self.end_ns - 1)
        event, behind = None, 0
        if last_ns - self.next_ns > self.max_catch_up_ns:
            self.clock_jumps += 1
            event, behind = CLOCK_JUMP, last_ns - self.next_ns
            self.next_ns = last_ns - self.lookahead_ns
            self.previous = None
        return Release(self._release(last_ns, self.start_ns), event, now_ns, behind)

    def switch_to(self, trajectory: Trajectory) -> int | None:
        """
        Make ``trajectory`` the path from the next unreleased stamp on; return that stamp.

        None: the path has not started (lockstep: no tick yet; realtime: no start), and the
        new path simply replaces the old.
        """
        self.path = trajectory
        self.switches += 1
        at_ns = self.next_ns
        if at_ns is None:
            self.trajectory = trajectory
            self.previous = None
            return None
        t_s = (at_ns - (self.start_ns or 0)) * 1e-9
        self.trajectory = SwitchedTrajectory(self.trajectory, trajectory, t_s)
        self.previous = None
        return at_ns

    def _release(self, last_ns: int, origin_ns: int) -> list[tuple[int, TipState]]:
        stamp = self.next_ns
        assert stamp is not None
        if stamp > last_ns:
            return []
        state = self.trajectory.state
        previous = self.previous
        step = self.step_ns
        references = []
        while stamp <= last_ns:
            previous = state((stamp - origin_ns) * 1e-9, previous)
            references.append((stamp, previous))
            stamp += step
        self.next_ns = stamp
        self.previous = previous
        self.released += len(references)
        return references
