"""
The IK node: tip reference to joint setpoints, and measured joints to the actual tip.

Subscribes ``/tip/reference`` (geometry_msgs/PointStamped) and publishes ``/joint_setpoints``
(sensor_msgs/JointState: joint1..joint3 position, and velocity by backward difference of the
stamped positions); subscribes ``/joint_states`` and publishes ``/tip/actual`` by forward
kinematics. Both keep the stamp of the message they answer. An unreachable reference is dropped,
counted and logged (throttled); the last good setpoint stays with the controller.
"""

from __future__ import annotations

from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from resonant_ctrl.kinematics.arm import UnreachableError
from resonant_ctrl.nodes.common import (
    all_finite, declare_parameters, JOINT_NAMES, ParameterGuard, run_node, stamp_to_ns,
    STREAM_QOS)
from resonant_ctrl.params import arm_from, IK
from sensor_msgs.msg import JointState


class IkNode(Node):
    """Inverse kinematics for the setpoints, forward kinematics for the actual tip."""

    def __init__(self) -> None:
        """Declare parameters and wire the topics."""
        super().__init__('ik')
        self.values = declare_parameters(self, IK)
        self.arm = arm_from(self.values)
        self.guard = ParameterGuard(self, IK, self.values, self._check)
        self.unreachable = 0
        self.dropped = 0
        self.previous_q = None
        self.previous_stamp = 0
        self.setpoint = JointState()
        self.setpoint.name = list(JOINT_NAMES)
        self.tip = PointStamped()
        self.tip.header.frame_id = self.values['frame_id']
        self.setpoint_publisher = self.create_publisher(JointState, 'joint_setpoints',
                                                        STREAM_QOS)
        self.tip_publisher = self.create_publisher(PointStamped, 'tip/actual', STREAM_QOS)
        self.create_subscription(PointStamped, 'tip/reference', self._on_reference, STREAM_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_state, STREAM_QOS)
        arm = self.arm
        self.get_logger().info(
            f'arm d1={arm.base_height} l2={arm.upper_arm} l3={arm.forearm} m, elbow '
            f'{self.values["arm.elbow"]}: reach {arm.reach_min:g} to {arm.reach_max:g} m')

    def _check(self, values: dict) -> None:
        self.arm = arm_from(values)  # raises ValueError naming the field
        self.previous_q = None

    def _on_reference(self, msg: PointStamped) -> None:
        p = msg.point
        point = (p.x, p.y, p.z)
        if not all_finite(point):
            self.dropped += 1
            return
        try:
            q = self.arm.inverse(point, elbow=self.values['arm.elbow'], q_prev=self.previous_q)
        except UnreachableError as error:
            self.unreachable += 1
            self.get_logger().error(f'dropped reference: {error}', throttle_duration_sec=1.0)
            return
        stamp = stamp_to_ns(msg.header.stamp)
        q = (float(q[0]), float(q[1]), float(q[2]))
        previous = self.previous_q
        setpoint = self.setpoint
        if previous is not None and stamp > self.previous_stamp:
            dt = (stamp - self.previous_stamp) * 1e-9
            setpoint.velocity = [(q[i] - previous[i]) / dt for i in range(3)]
        else:
            setpoint.velocity = [0.0, 0.0, 0.0]
        setpoint.header.stamp = msg.header.stamp
        setpoint.position = q
        self.setpoint_publisher.publish(setpoint)
        self.previous_q = q
        self.previous_stamp = stamp

    def _on_state(self, msg: JointState) -> None:
        positions = msg.position
        if len(positions) != 3 or not all_finite(positions):
            self.dropped += 1
            return
        x, y, z = self.arm.forward(positions)
        tip = self.tip
        tip.header.stamp = msg.header.stamp
        tip.point.x, tip.point.y, tip.point.z = float(x), float(y), float(z)
        self.tip_publisher.publish(tip)


def main(args: list[str] | None = None) -> int:
    """Run the IK node."""
    return run_node(IkNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
