"""The per-joint figures of the rigid-arm study (resonant_ctrl.study.coupled)."""

import numpy as np
import pytest
from resonant_ctrl.kinematics.arm import ArmGeometry
from resonant_ctrl.loop.closed_loop import LoopRun
from resonant_ctrl.study.coupled import tip_error_by_joint


def test_tip_error_by_joint_is_each_joints_share():
    arm = ArmGeometry()
    setpoints = np.tile((0.3, 0.4, -1.0), (4, 1))
    positions = setpoints + (0.0, 1e-5, 0.0)
    run = LoopRun(np.arange(4) * 1e-3, np.zeros((4, 3)), np.zeros((4, 3)), setpoints,
                  positions, np.zeros((4, 3)))
    alone = tip_error_by_joint(run, arm)
    jacobian = arm.jacobian(setpoints[0])
    assert alone[0] == alone[2] == 0.0
    assert alone[1] == pytest.approx(np.linalg.norm(jacobian[:, 1]) * 1e-5, rel=1e-4)
