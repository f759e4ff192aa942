"""
The trajectory node: the constant-speed ellipse as the desired tip position.

Publishes ``/tip/reference`` (geometry_msgs/PointStamped, base frame) and the trajectory's
fundamental ω0 = 2π/period on the latched ``/trajectory/omega0`` (std_msgs/Float64).

In lockstep mode one reference is published per ``/clock`` tick, stamped with and evaluated
at that time; in realtime mode a wall-clock timer publishes at ``rate``, evaluated at the time
since the node started.
"""

from __future__ import annotations

from typing import Any

from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from resonant_ctrl.nodes.common import (
    declare_parameters, LATCHED_QOS, ParameterGuard, run_node, stamp_to_ns, STREAM_QOS)
from resonant_ctrl.params import ellipse_from, TRAJECTORY
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64


class TrajectoryNode(Node):
    """Publishes the tip reference."""

    def __init__(self) -> None:
        """Declare parameters and start publishing."""
        super().__init__('trajectory')
        self.values = declare_parameters(self, TRAJECTORY)
        self.ellipse = ellipse_from(self.values)
        self.guard = ParameterGuard(self, TRAJECTORY, self.values, self._check)
        self.previous = None
        self.point = PointStamped()
        self.point.header.frame_id = self.values['frame_id']
        self.publisher = self.create_publisher(PointStamped, 'tip/reference', STREAM_QOS)
        self.omega0_publisher = self.create_publisher(Float64, 'trajectory/omega0', LATCHED_QOS)
        self._publish_omega0()
        if self.values['mode'] == 'lockstep':
            self.create_subscription(Clock, '/clock', self._on_clock, STREAM_QOS)
        else:
            self.origin_ns = self.get_clock().now().nanoseconds
            self.create_timer(1.0 / self.values['rate'], self._on_timer)
        self.get_logger().info(
            f'ellipse a={self.ellipse.a} b={self.ellipse.b} m at {self.ellipse.center}, '
            f'speed {self.ellipse.speed} m/s: period {self.ellipse.period:.6f} s, '
            f'omega0 {self.ellipse.omega0:.6f} rad/s')

    def _check(self, values: dict[str, Any]) -> None:
        ellipse = ellipse_from(values)  # raises ValueError naming the field
        if ellipse != self.ellipse:
            self.ellipse = ellipse
            self.previous = None
            self._publish_omega0()

    def _publish_omega0(self) -> None:
        self.omega0_publisher.publish(Float64(data=self.ellipse.omega0))

    def _publish(self, stamp: Any, t: float) -> None:
        state = self.ellipse.state(t, self.previous)
        self.previous = state
        point = self.point
        point.header.stamp = stamp
        point.point.x, point.point.y, point.point.z = state.position
        self.publisher.publish(point)

    def _on_clock(self, msg: Clock) -> None:
        self._publish(msg.clock, stamp_to_ns(msg.clock) * 1e-9)

    def _on_timer(self) -> None:
        now = self.get_clock().now()
        self._publish(now.to_msg(), (now.nanoseconds - self.origin_ns) * 1e-9)


def main(args: list[str] | None = None) -> int:
    """Run the trajectory node."""
    return run_node(TrajectoryNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
