"""
The IK node: tip reference to joint setpoints, and measured joints to the actual tip.

Subscribes ``/tip/reference`` (geometry_msgs/PointStamped) and publishes ``/joint_setpoints``
(sensor_msgs/JointState: joint1..joint3 position, and velocity by backward difference of the
stamped positions); samples ``/joint_states`` at ``tip_actual_rate`` (100 Hz by default, for
plots and rviz) and publishes ``/tip/actual`` by forward kinematics (the joints named
``joint_names`` in the states; the sampling subscription is best effort and volatile, so it
matches a robot driver's publisher too). The analysis computes the
tip of every recorded state from ``/joint_states``, so the 1 kHz loop pays neither a fifth
stream nor a callback per state here: the states are read by a depth-1 subscription on a
helper node that no executor spins, taken by the sampling timer (the latest one only). Both
outputs keep the stamp of the message they answer; ``states_in`` on ``/diagnostics`` counts
the states sampled.

For viewers it publishes the arm's URDF on ``robot_description`` (std_msgs/String, latched as
robot_state_publisher does; :mod:`resonant_ctrl.kinematics.urdf`), at start and whenever the arm
parameters change, and every ``marker_period`` ``markers`` (visualization_msgs/MarkerArray): the
reference path (``path.kind``) and the trail of the last loop of ``/tip/actual``, in ``frame_id``;
with each ``/tip/actual`` it publishes ``tip/error`` (geometry_msgs/Vector3Stamped, actual minus
the reference of the same stamp [m], for plots), at once or when that reference arrives
(:class:`resonant_ctrl.loop.ik.TipErrors`). The setpoints' IK and velocity are
:class:`resonant_ctrl.loop.ik.IkCore`, which the closed-loop simulation runs too. It owns the
arm parameters, and all of it rides on the sampling it already does at 100 Hz, so the 1 kHz
loop pays only a dictionary insertion per reference.

A bad message is dropped, counted by reason on ``/diagnostics`` and logged (throttled): a
reference that is not finite, in another frame, out of order or from the future, or that the
arm cannot reach within its joint limits (the last good setpoint stays with the controller);
a joint state with wrong names or lengths, non-finite values or bad stamps.
"""

from __future__ import annotations

from collections import deque
import json
import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, PointStamped, Vector3Stamped
from resonant_ctrl.config.factories import arm_from, trajectory_from
from resonant_ctrl.kinematics.arm import UnreachableError
from resonant_ctrl.kinematics.urdf import robot_description
from resonant_ctrl.loop.ik import IkCore, TipErrors
from resonant_ctrl.monitoring import (
    DropCounter, joint_positions, joint_problem, point_problem, StampGate)
from resonant_ctrl.nodes.common import (
    diagnostics_array, DIAGNOSTICS_QOS, diagnostics_timer, JOINT_NAMES, LATCHED_QOS, run_node,
    SAMPLED_QOS, stamp_to_ns, stream_qos, TakenSubscription, until_shutdown)
from resonant_ctrl.nodes.managed import ManagedNode
from resonant_ctrl.params import IK, TIP_PATH
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

#: Points of the reference path marker.
ELLIPSE_POINTS = 240

#: The parameters of the tip path, which the trajectory node may change at run time.
PATH_PARAMETERS = frozenset(spec.name for spec in TIP_PATH)


class IkNode(ManagedNode):
    """Inverse kinematics for the setpoints, forward kinematics for the actual tip."""

    def __init__(self) -> None:
        """Declare the parameters; configure builds the arm and wires the topics."""
        super().__init__('ik', IK)

    def configure(self) -> None:
        """Build the arm and the IK core, publish the robot description, wire the topics."""
        self.arm = arm_from(self.values)
        #: The names of joints 1..3 in the joint states (a robot's: other joints are ignored).
        self.state_names = list(self.values['joint_names'])
        self.other_joints = self.state_names != JOINT_NAMES
        self.drops = DropCounter(('references', 'states'))
        self.counts = {'references': 0, 'setpoints': 0, 'states': 0, 'tips': 0, 'errors': 0}
        self.last_dropped = 0
        tolerance = int(round(self.values['future_tolerance'] * 1e9))
        self.reference_gate = StampGate(tolerance, self._now_ns)
        self.state_gate = StampGate(tolerance, self._now_ns)
        self.frame = self.values['frame_id']
        self.core = IkCore(self.arm, self.values['arm.elbow'])
        self.tip_errors = TipErrors()
        self.setpoint = JointState()
        self.setpoint.name = list(JOINT_NAMES)
        self.tip = PointStamped()
        self.tip.header.frame_id = self.frame
        self.description_publisher = self.create_publisher(String, 'robot_description',
                                                           LATCHED_QOS)
        self._publish_description(self.values)
        self.trail: deque[tuple[float, float, float]] = deque(maxlen=1)
        #: The trajectory node's path values that changed at run time (what the markers draw).
        self.followed: dict[str, Any] = {}
        self._set_ellipse(self.values)
        #: Realtime: what the loop thread runs besides the references, (period [s], task).
        self.periodic: list[tuple[float, Any]] = []
        self.marker_publisher = None
        if self.values['marker_period'] > 0.0:
            self.marker_publisher = self.create_publisher(MarkerArray, 'markers', LATCHED_QOS)
            self._every(self.values['marker_period'], self._publish_markers)
            # The reference is the trajectory node's: its path, latched, redraws it. (Not
            # /parameter_events: that would match every participant's writer that joins,
            # discovery work in this realtime process; docs/performance.md.)
            self.create_subscription(String, 'trajectory/path', self._on_path, LATCHED_QOS)
        qos = stream_qos(self.values['mode'])
        self.setpoint_publisher = self.create_publisher(JointState, 'joint_setpoints', qos)
        self.tip_publisher = self.create_publisher(PointStamped, 'tip/actual', qos)
        self.error = Vector3Stamped()
        self.error.header.frame_id = self.frame
        self.error_publisher = self.create_publisher(Vector3Stamped, 'tip/error', qos)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                 DIAGNOSTICS_QOS)
        self.reference_reader: TakenSubscription | None = None
        if self.lockstep:
            self.create_subscription(PointStamped, 'tip/reference',
                                     self.gated(self._on_reference), qos)
        else:
            # The references come ahead in bursts: the loop thread wakes once per burst and
            # takes them all, instead of one executor event per reference.
            self.reference_reader = self.reader(PointStamped, 'tip/reference', qos,
                                                'reference_reader')
        self.sampler: TakenSubscription | None = None
        if self.values['tip_actual_rate'] > 0.0:
            self.sampler = self.reader(JointState, 'joint_states', SAMPLED_QOS,
                                       'state_sampler')
            self._every(1.0 / self.values['tip_actual_rate'], self._sample_state)
        diagnostics_timer(self, self.values['diagnostics_period'], self._publish_diagnostics)
        arm = self.arm
        self.get_logger().info(
            f'arm d1={arm.base_height} l2={arm.upper_arm} l3={arm.forearm} m, elbow '
            f'{self.values["arm.elbow"]}: reach {arm.reach_min:g} to {arm.reach_max:g} m')
        self.due: list[float] = []
        if not self.lockstep:
            self.loop_cycle = self._realtime_cycle

    def activated(self) -> None:
        """Realtime: the loop thread's periodic tasks are due one period from now."""
        now = time.monotonic()
        self.due = [now + period for period, _ in self.periodic]

    def _every(self, period: float, task: Any) -> None:
        """Run ``task`` every ``period``: an executor timer (lockstep) or the loop thread's."""
        if self.lockstep:
            self.create_timer(period, until_shutdown(self, self._when_active(task)))
        else:
            self.periodic.append((period, task))

    def _realtime_cycle(self) -> None:
        """Take every reference that has arrived, then run the tasks due (the loop thread)."""
        reader = self.reference_reader
        assert reader is not None
        due = self.due
        reader.wait(max(0.0, min(due, default=time.monotonic() + 0.05) - time.monotonic()))
        msg = reader.take()
        while msg is not None:
            self._on_reference(msg)
            msg = reader.take()
        now = time.monotonic()
        for index, (period, task) in enumerate(self.periodic):
            if now >= due[index]:
                due[index] = max(due[index] + period, now)
                task()

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _when_active(self, task: Any) -> Any:
        def run() -> None:
            if self.active:
                task()
        return run

    def check_change(self, values: dict) -> None:
        """Take a changed arm or path: the markers, the description and the IK core."""
        arm = arm_from(values)  # raises ValueError naming the field
        self._set_ellipse(values)
        if arm != self.arm:
            self.arm = arm
            self._publish_description(values)
        self.core.restart(arm, values['arm.elbow'])

    def _publish_description(self, values: dict) -> None:
        text = robot_description(arm_from(values), values['frame_id'], values['tip_frame'])
        self.description_publisher.publish(String(data=text))

    def _on_path(self, msg: String) -> None:
        """Draw the trajectory node's path (``trajectory/path``: at start, after a switch)."""
        try:
            path = {k: v for k, v in json.loads(msg.data).items() if k in PATH_PARAMETERS}
            values = {**self.values, **path}
            self._set_ellipse(values)
        except (ValueError, TypeError, AttributeError) as error:
            # Only the drawing is lost: the reference is the trajectory node's own.
            self.get_logger().warning(f'cannot draw the path of trajectory/path: {error}')
            return
        changed = {k: v for k, v in path.items() if self.followed.get(k, self.values[k]) != v}
        self.followed = path
        if changed:
            self.get_logger().info("markers: the trajectory's path ("
                                   + ', '.join(f'{k} = {v!r}' for k, v in changed.items()) + ')')

    def _set_ellipse(self, values: dict) -> None:
        path = trajectory_from(values)  # the tip path of path.kind
        times = [path.period * i / ELLIPSE_POINTS for i in range(ELLIPSE_POINTS + 1)]
        reference = self._line_strip('reference', 0, (0.1, 0.5, 1.0))
        reference.points = [Point(x=float(x), y=float(y), z=float(z))
                            for x, y, z in path.sample(times).position]
        self.reference_marker = reference  # whole: the realtime loop thread publishes it
        self.trail_marker = self._line_strip('tip_trail', 1, (1.0, 0.4, 0.1))
        rate = self.values['tip_actual_rate']
        length = max(2, int(math.ceil(path.period * rate)) + 1)
        if length != self.trail.maxlen:
            self.trail = deque(self.trail, maxlen=length)

    def _line_strip(self, namespace: str, ident: int,
                    rgb: tuple[float, float, float]) -> Marker:
        marker = Marker()
        marker.header.frame_id = self.frame
        marker.ns = namespace
        marker.id = ident
        marker.type = Marker.LINE_STRIP
        marker.action = Marker.ADD
        marker.pose.orientation.w = 1.0
        marker.scale.x = 0.003
        marker.color.r, marker.color.g, marker.color.b = rgb
        marker.color.a = 1.0
        marker.frame_locked = True
        return marker

    def _publish_markers(self) -> None:
        assert self.marker_publisher is not None
        stamp = self.tip.header.stamp
        reference, trail = self.reference_marker, self.trail_marker
        reference.header.stamp = trail.header.stamp = stamp
        trail.points = [Point(x=x, y=y, z=z) for x, y, z in self.trail]
        self.marker_publisher.publish(MarkerArray(markers=[reference, trail]))

    def _drop(self, input_name: str, reason: str, what: str = '') -> None:
        self.drops.add(input_name, reason)
        self.get_logger().error(
            f'dropped {input_name[:-1]} ({reason}){": " + what if what else ""}; '
            f'{self.drops.total(input_name)} so far', throttle_duration_sec=1.0)

    def _on_reference(self, msg: PointStamped) -> None:
        self.counts['references'] += 1
        p = msg.point
        point = (p.x, p.y, p.z)
        problem = point_problem(point)
        if problem:
            self._drop('references', problem, f'point {point}')
            return
        frame = msg.header.frame_id
        if frame and frame != self.frame:
            self._drop('references', 'frame', f'frame {frame!r}, expected {self.frame!r}')
            return
        stamp = stamp_to_ns(msg.header.stamp)
        problem = self.reference_gate.check(stamp)
        if problem:
            self._drop('references', problem, f'stamp {stamp} ns')
            return
        try:
            q, velocity = self.core.setpoint(stamp, point)
        except UnreachableError as error:
            self._drop('references', 'unreachable', str(error))
            return
        waiting = self.tip_errors.add_reference(stamp, point)
        if waiting is not None:
            self._publish_error(msg.header.stamp, waiting[1])
        setpoint = self.setpoint
        setpoint.header.stamp = msg.header.stamp
        setpoint.position = q
        setpoint.velocity = velocity
        self.setpoint_publisher.publish(setpoint)
        self.counts['setpoints'] += 1

    def _sample_state(self) -> None:
        assert self.sampler is not None
        message = self.sampler.take()
        if message is not None:
            self._on_state(message)

    def _on_state(self, msg: JointState) -> None:
        self.counts['states'] += 1
        names, others = self.state_names, self.other_joints
        positions = joint_positions(msg.name, msg.position, names, others=others)
        if positions is None:
            self._drop('states', joint_problem(msg.name, msg.position, names,
                                               others=others) or 'range')
            return
        stamp = stamp_to_ns(msg.header.stamp)
        problem = self.state_gate.check(stamp)
        if problem:
            self._drop('states', problem, f'stamp {stamp} ns')
            return
        actual = self.core.tip(positions)
        tip = self.tip
        tip.header.stamp = msg.header.stamp
        tip.point.x, tip.point.y, tip.point.z = actual
        self.tip_publisher.publish(tip)
        self.counts['tips'] += 1
        self.trail.append(actual)
        error = self.tip_errors.add_tip(stamp, actual)
        if error is not None:
            self._publish_error(msg.header.stamp, error)

    def _publish_error(self, stamp: Any, difference: tuple[float, float, float]) -> None:
        error = self.error
        error.header.stamp = stamp
        error.vector.x, error.vector.y, error.vector.z = difference
        self.error_publisher.publish(error)
        self.counts['errors'] += 1

    def _publish_diagnostics(self) -> None:
        dropped = self.drops.total()
        new, self.last_dropped = dropped - self.last_dropped, dropped
        if new:
            level, message = DiagnosticStatus.WARN, f'{new} messages dropped in this period'
        else:
            level, message = DiagnosticStatus.OK, 'running'
        values: dict[str, Any] = {f'{key}_in' if key in ('references', 'states') else
                                  f'{key}_out': count for key, count in self.counts.items()}
        values.update(self.drops.values())
        values['rejected_parameter_changes'] = self.guard.rejected
        values.update(self.scheduling.values())
        self.diagnostics.publish(diagnostics_array(self, 'kinematics', level, message, values))


def main(args: list[str] | None = None) -> int:
    """Run the IK node."""
    return run_node(IkNode, args, 'ik', IK)


if __name__ == '__main__':
    raise SystemExit(main())
