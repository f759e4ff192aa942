"""
The trajectory node: the tip path of the run (``path.kind``, ``speed.law``) as the reference.

Publishes ``/tip/reference`` (geometry_msgs/PointStamped, base frame) and the trajectory's
fundamental ω0 = 2π/period on the latched ``/trajectory/omega0`` (std_msgs/Float64). The path
is :func:`~resonant_ctrl.config.factories.trajectory_from` of the ``path.*``, ``ellipse.*`` and
``speed.*`` parameters (the paper's ellipse by default).

A run-time change of any of them (``ros2 param set /trajectory path.kind lemniscate``) is
validated first: each value against its range, then the path as a whole (a corner radius
above half the width, ...), then the IK along one period of the new path, sampled every
:data:`SWITCH_CHECK_STEP` (reach and joint limits of ``arm.*``); a refused change names the
parameter and what is allowed, and the old path stays. An accepted change goes through
:meth:`~resonant_ctrl.loop.reference.ReferenceScheduler.switch_to`, the one place the
reference changes path: from the next unpublished stamp on the reference blends into the new
path over half its period (:class:`~resonant_ctrl.trajectory.SwitchedTrajectory`: no jump in
position, velocity or acceleration), and the new ω0 is republished on the latched topic just
before that reference, where the controller re-designs bumplessly.

In lockstep mode the references follow ``/clock``: each tick ``t`` releases the references
stamped up to ``t + lookahead_steps / rate`` (each evaluated at its stamp), so that the
setpoints are already at the controller when the simulator's state arrives. A clock that goes
back restarts the references from there; one that jumps further ahead than the references
a tick can release (``lookahead_steps`` + 1000 steps) is not caught up reference by reference
but resynchronised (counted as ``clock_jumps``), so a bad ``/clock`` cannot flood the graph.
In realtime mode the references live on the same time base as the simulated arm: the grid of
instants ``k / rate`` of the system clock. A timer wakes every ``publish_period`` and publishes
each reference stamped up to ``lookahead_steps`` ahead of the wall clock (one message per
reference, evaluated at its stamp), so the controller has the setpoint of each state's instant
before the state. The path starts (t = 0 at the first grid instant after) once the loop is
there: ``wait_for_subscribers`` subscribers of ``/tip/reference`` (ik, the recorder), a
publisher of ``/motor_commands`` and the first ``/joint_states`` message (the simulator waits
for its own subscribers, the recorder's among them), then ``start_delay`` later
(``start: now`` starts at once); ``duration`` counts from there. The counts are on
``/diagnostics``. Which references are due, and what they are, is
:class:`resonant_ctrl.loop.reference.ReferenceScheduler`; this node waits for the loop,
publishes and logs.
"""

from __future__ import annotations

import json
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped
from resonant_ctrl.config.factories import arm_from, trajectory_from
from resonant_ctrl.config.run import check_path, describe_path
from resonant_ctrl.loop.reference import CLOCK_BACK, CLOCK_JUMP, ReferenceScheduler, Release
from resonant_ctrl.nodes.common import (
    diagnostics_array, DIAGNOSTICS_QOS, diagnostics_timer, LATCHED_QOS, run_node, SAMPLED_QOS,
    set_stamp, stamp_to_ns, STREAM_QOS, stream_qos, TakenSubscription, until_shutdown)
from resonant_ctrl.nodes.managed import ManagedNode
from resonant_ctrl.params import TIP_PATH, TRAJECTORY
from resonant_ctrl.trajectory.path_trajectory import RunTrajectory
from resonant_ctrl.trajectory.switch import SwitchedTrajectory, Trajectory
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

#: The sample step of the IK check of a path changed at run time [s] (the check before a run
#: samples every step): one period in some 10 ms, not to stall the publishing.
SWITCH_CHECK_STEP = 0.01


class TrajectoryNode(ManagedNode):
    """Publishes the tip reference."""

    def __init__(self) -> None:
        """Declare the parameters; configure builds the path, activate starts publishing."""
        super().__init__('trajectory', TRAJECTORY)

    def configure(self) -> None:
        """Build the path and its scheduler, publish ω0 and wire the topics."""
        self.scheduler = ReferenceScheduler(trajectory_from(self.values), self.values['rate'],
                                            self.values['lookahead_steps'],
                                            self.values['duration'])
        self.point = PointStamped()
        self.point.header.frame_id = self.values['frame_id']
        self.publisher = self.create_publisher(PointStamped, 'tip/reference',
                                               stream_qos(self.values['mode']))
        self.omega0_publisher = self.create_publisher(Float64, 'trajectory/omega0', LATCHED_QOS)
        self._publish_omega0()
        self.path_publisher = self.create_publisher(String, 'trajectory/path', LATCHED_QOS)
        self._publish_path(self.values)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                 DIAGNOSTICS_QOS)
        diagnostics_timer(self, self.values['diagnostics_period'], self._publish_diagnostics)
        self.graph_since: float | None = None
        self.states_seen = False
        self.state_reader: TakenSubscription | None = None
        if self.lockstep:
            self.create_subscription(Clock, '/clock', self.gated(self._on_clock), STREAM_QOS)
        else:
            ahead = self.values['lookahead_steps'] / self.values['rate']
            if self.values['publish_period'] >= ahead:
                raise ValueError(
                    f'publish_period = {self.values["publish_period"]:g} s must be shorter '
                    f'than the lookahead ({self.values["lookahead_steps"]} steps = {ahead:g} '
                    's), or references would arrive after their instant')
            # The simulator publishes once its subscribers (the recorder's among them) are
            # there: its first state says the loop can start.
            self.state_reader = self.reader(JointState, 'joint_states', SAMPLED_QOS,
                                            'state_reader')
            self.create_timer(self.values['publish_period'],
                              until_shutdown(self, self._on_timer))
        self.get_logger().info(self._describe(self.scheduler.trajectory, self.values))

    def activated(self) -> None:
        """Realtime with ``start: now``: the path starts at once."""
        if (not self.lockstep and self.values['start'] == 'now'
                and self.scheduler.start_ns is None):
            self._start(time.time_ns() + self.scheduler.lookahead_ns)

    @staticmethod
    def _describe(trajectory: Trajectory, values: dict[str, Any]) -> str:
        return (f'path.kind {values["path.kind"]}, speed.law {values["speed.law"]}, v0 '
                f'{values["path.speed"]} m/s: period {trajectory.period:.6f} s, omega0 '
                f'{trajectory.omega0:.6f} rad/s')

    def check_change(self, values: dict[str, Any]) -> None:
        """Check a changed path (its IK along one period) and switch to it."""
        trajectory = trajectory_from(values)  # raises ValueError naming the parameter
        if trajectory == self.scheduler.path:
            return
        try:
            check_path(trajectory, arm_from(values), values['arm.elbow'], SWITCH_CHECK_STEP)
        except ValueError as error:
            raise ValueError(f'{describe_path(values)} is not reachable by the arm (arm.*) '
                             f'within its joint limits: {error}') from None
        self._switch_to(trajectory, values)

    def _switch_to(self, trajectory: RunTrajectory, values: dict[str, Any]) -> None:
        """
        Make ``trajectory`` the reference from the next unpublished stamp on.

        The one place the path changes (:meth:`ReferenceScheduler.switch_to`): a quintic
        cross-fade over half a period of the new path into it, entered at the phase nearest
        the old path over the blend, so position, velocity and acceleration are continuous;
        before the first reference the new path simply replaces the old. The new ω0 is
        published now, before the reference of the switch: the analysis starts the segment
        there (:func:`resonant_ctrl.analysis.table.omega0_segments`).
        """
        at_ns = self.scheduler.switch_to(trajectory)
        switched = self.scheduler.trajectory
        where = ('before the start' if not isinstance(switched, SwitchedTrajectory) else
                 f'blending from stamp {at_ns} ns over {switched.blend_duration:.3f} s')
        self.get_logger().info(f'switched {where} to {self._describe(trajectory, values)}')
        self._publish_omega0()
        self._publish_path(values)

    def _publish_path(self, values: dict[str, Any]) -> None:
        """Publish the path's parameters (``trajectory/path``, latched): what ik draws."""
        self.path_publisher.publish(String(data=json.dumps(
            {spec.name: values[spec.name] for spec in TIP_PATH}, sort_keys=True)))

    def _publish_omega0(self) -> None:
        self.omega0_publisher.publish(Float64(data=self.scheduler.trajectory.omega0))

    def _publish(self, release: Release) -> None:
        if release.event == CLOCK_BACK:
            self.get_logger().warning(f'/clock went back to {release.at_ns} ns: the references '
                                      'restart from there')
        elif release.event == CLOCK_JUMP:
            what = (f'/clock jumped ahead to {release.at_ns} ns,' if self.lockstep else
                    'the references fell')
            self.get_logger().error(
                f'{what} {release.behind_ns * 1e-9:.3f} s '
                f'{"past the next reference" if self.lockstep else "behind the wall clock"}: '
                'resynchronised there', throttle_duration_sec=1.0)
        point = self.point
        for stamp_ns, state in release.references:
            set_stamp(point.header.stamp, stamp_ns)
            point.point.x, point.point.y, point.point.z = state.position
            self.publisher.publish(point)

    def _on_clock(self, msg: Clock) -> None:
        self._publish(self.scheduler.on_clock(stamp_to_ns(msg.clock)))

    def _graph_ready(self) -> bool:
        if not self.states_seen and self.state_reader is not None:
            self.states_seen = self.state_reader.take() is not None
        return (self.states_seen
                and self.publisher.get_subscription_count() >= self.values['wait_for_subscribers']
                and self.count_publishers(self.resolve_topic_name('motor_commands')) > 0)

    def _start(self, at_ns: int) -> None:
        if self.state_reader is not None:  # no 1 kHz states into this process from here on
            self.release_reader(self.state_reader)
            self.state_reader = None
        start_ns = self.scheduler.start(at_ns)
        self.get_logger().info(f'path starts at stamp {start_ns} ns')

    def _on_timer(self) -> None:
        if not self.active:
            return
        now = time.time_ns()
        if self.scheduler.start_ns is None:
            if not self._graph_ready():
                self.graph_since = None
                self.get_logger().info(
                    f'waiting for the loop: {self.values["wait_for_subscribers"]} '
                    'subscriber(s) of tip/reference, a publisher of motor_commands and the '
                    'first joint_states message', throttle_duration_sec=5.0)
                return
            if self.graph_since is None:
                self.graph_since = time.monotonic()
            if time.monotonic() - self.graph_since < self.values['start_delay']:
                return
            self._start(now + self.scheduler.lookahead_ns)
        self._publish(self.scheduler.on_wall_clock(now))

    def _publish_diagnostics(self) -> None:
        level, message = DiagnosticStatus.OK, 'publishing'
        scheduler = self.scheduler
        if scheduler.clock_jumps:
            level, message = DiagnosticStatus.WARN, f'{scheduler.clock_jumps} /clock jumps'
        values: dict[str, Any] = {
            'references_out': scheduler.released, 'clock_restarts': scheduler.clock_restarts,
            'clock_jumps': scheduler.clock_jumps, 'omega0': scheduler.trajectory.omega0,
            'path_kind': self.values['path.kind'], 'speed_law': self.values['speed.law'],
            'path_switches': scheduler.switches,
            'rejected_parameter_changes': self.guard.rejected}
        values.update(self.scheduling.values())
        self.diagnostics.publish(diagnostics_array(self, 'reference', level, message, values))


def main(args: list[str] | None = None) -> int:
    """Run the trajectory node."""
    return run_node(TrajectoryNode, args, 'trajectory', TRAJECTORY)


if __name__ == '__main__':
    raise SystemExit(main())
