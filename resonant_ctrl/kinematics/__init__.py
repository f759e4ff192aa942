"""Position kinematics of the 3-joint anthropomorphic arm (no rclpy)."""

from resonant_ctrl.kinematics.arm import (
    ArmGeometry,
    Elbow,
    JointLimitError,
    UnreachableError,
    workspace_margins,
    WorkspaceMargins,
)

__all__ = [
    'ArmGeometry',
    'Elbow',
    'JointLimitError',
    'UnreachableError',
    'WorkspaceMargins',
    'workspace_margins',
]
