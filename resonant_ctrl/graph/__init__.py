"""Start the node graph as separate OS processes and supervise it (no rclpy, no ROS launch)."""

from resonant_ctrl.graph.plan import GraphPlan, NodeLaunch, plan_graph
from resonant_ctrl.graph.supervisor import Supervisor

__all__ = ['GraphPlan', 'NodeLaunch', 'plan_graph', 'Supervisor']
