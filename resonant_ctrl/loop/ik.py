"""
The ik node's core: the joint setpoint of each tip reference, and the tip of each joint state.

:class:`IkCore` solves the IK of each reference on the branch of the one before (the branch
continuity of :meth:`~resonant_ctrl.kinematics.arm.ArmGeometry.inverse`) and gives the
setpoint velocity by backward difference of the stamped positions (zero for the first setpoint,
and after a restart), which the controllers' friction feedforward takes. The node publishes what
it returns; :func:`resonant_ctrl.loop.closed_loop.simulate` runs the same object, so the graph
and the oracle compute their setpoints with the same code.

:class:`TipErrors` pairs each actual tip with the reference of its stamp for ``tip/error``: a
reference may reach ik just after the joint state of its instant, so a tip waits for it.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

from resonant_ctrl.kinematics.arm import ArmGeometry, Elbow

__all__ = ['IkCore', 'JointSetpoint', 'REFERENCES_KEPT', 'TIPS_PENDING', 'TipErrors']

Point = tuple[float, float, float]
Joints = tuple[float, float, float]

#: References kept by stamp for ``tip/error`` (2 s at 1 kHz: more than the lookahead).
REFERENCES_KEPT = 2000
#: Sampled tips kept waiting for the reference of their stamp.
TIPS_PENDING = 100

_STILL: Joints = (0.0, 0.0, 0.0)


class JointSetpoint(NamedTuple):
    """The joint setpoint of one reference: angles [rad] and their velocity [rad/s]."""

    position: Joints
    velocity: Joints


class IkCore:
    """
    Turn stamped tip references into joint setpoints with their velocity.

    Parameters
    ----------
    arm
        The arm's geometry and joint limits.
    elbow
        The IK branch.

    """

    def __init__(self, arm: ArmGeometry, elbow: Elbow) -> None:
        """Start with no previous setpoint."""
        self.arm = arm
        self.elbow = elbow
        self.previous: Joints | None = None
        self.previous_stamp = 0

    def restart(self, arm: ArmGeometry | None = None, elbow: Elbow | None = None) -> None:
        """
        Forget the previous setpoint (new parameters), optionally with a new arm or branch.

        The next setpoint is solved without branch continuity and its velocity is zero.
        """
        if arm is not None:
            self.arm = arm
        if elbow is not None:
            self.elbow = elbow
        self.previous = None

    def setpoint(self, stamp_ns: int, point: Sequence[float]) -> JointSetpoint:
        """
        Return the joint setpoint of the reference ``point`` [m] stamped ``stamp_ns``.

        Raises
        ------
        resonant_ctrl.kinematics.arm.UnreachableError
            If the arm cannot reach ``point`` within its joint limits; the previous setpoint
            stays the one the next velocity is taken from.

        """
        previous = self.previous
        solution = self.arm.inverse(point, elbow=self.elbow, q_prev=previous)
        q = (float(solution[0]), float(solution[1]), float(solution[2]))
        if previous is not None and stamp_ns > self.previous_stamp:
            dt = (stamp_ns - self.previous_stamp) * 1e-9
            velocity = ((q[0] - previous[0]) / dt, (q[1] - previous[1]) / dt,
                        (q[2] - previous[2]) / dt)
        else:
            velocity = _STILL
        self.previous = q
        self.previous_stamp = stamp_ns
        return JointSetpoint(q, velocity)

    def tip(self, positions: Sequence[float]) -> Point:
        """Return the tip [m] of measured joint angles (forward kinematics)."""
        x, y, z = self.arm.forward(positions).tolist()
        return x, y, z


class TipErrors:
    """
    Pair actual tips with the reference of the same stamp: ``actual - reference`` [m].

    Parameters
    ----------
    references_kept
        How many references are kept by stamp (the oldest goes first).
    tips_pending
        How many tips wait for a reference that has not arrived (the oldest goes first).

    """

    def __init__(self, references_kept: int = REFERENCES_KEPT,
                 tips_pending: int = TIPS_PENDING) -> None:
        """Start with nothing kept."""
        if references_kept < 1 or tips_pending < 1:
            raise ValueError('references_kept and tips_pending must be >= 1, got '
                             f'{references_kept!r} and {tips_pending!r}')
        self.references_kept = references_kept
        self.tips_pending = tips_pending
        self.references: dict[int, Point] = {}
        self.pending: dict[int, Point] = {}

    def add_reference(self, stamp_ns: int, point: Point) -> tuple[int, Point] | None:
        """Keep a reference; return ``(stamp, error)`` of a tip that was waiting for it."""
        references = self.references
        references[stamp_ns] = point
        if len(references) > self.references_kept:
            del references[next(iter(references))]
        actual = self.pending.pop(stamp_ns, None) if self.pending else None
        return None if actual is None else (stamp_ns, _difference(actual, point))

    def add_tip(self, stamp_ns: int, actual: Point) -> Point | None:
        """Return the error of a tip whose reference is there, else keep the tip and None."""
        reference = self.references.get(stamp_ns)
        if reference is not None:
            return _difference(actual, reference)
        pending = self.pending
        pending[stamp_ns] = actual
        if len(pending) > self.tips_pending:
            del pending[next(iter(pending))]
        return None


def _difference(actual: Point, reference: Point) -> Point:
    return actual[0] - reference[0], actual[1] - reference[1], actual[2] - reference[2]
