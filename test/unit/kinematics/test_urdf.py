"""The URDF of the arm, read by an independent URDF library (yourdfpy), against our FK."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest
from resonant_ctrl.kinematics import ArmGeometry
from resonant_ctrl.kinematics.urdf import (
    frame_ids, frame_poses, JOINT_NAMES, robot_description)
from resonant_ctrl.study.simulation import simulate_config

if TYPE_CHECKING:
    import yourdfpy

CONFIG = Path(__file__).resolve().parents[3] / 'config' / 'tracking.yaml'
ARMS = [ArmGeometry(),
        ArmGeometry(base_height=0.25, upper_arm=0.5, forearm=0.3,
                    lower_limits=(-math.inf, -1.0, -2.0), upper_limits=(math.inf, 1.2, 2.5))]


def load(text: str, tmp_path: Path) -> yourdfpy.URDF:
    """Parse URDF text with yourdfpy, validating it."""
    path = tmp_path / 'arm.urdf'
    path.write_text(text, encoding='utf-8')
    import yourdfpy  # here, not at the top (0.4 s): an xdist worker that runs none skips it
    robot = yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=False)
    assert robot.validate(), robot.errors
    return robot


@pytest.fixture(scope='module')
def simulated_states() -> np.ndarray:
    """Joint states of one loop of the default run (the graph's oracle, every 7th)."""
    return simulate_config(CONFIG, 1.0)[0].positions[::7]


@pytest.mark.parametrize('arm', ARMS)
def test_joints_axes_and_limits(arm: ArmGeometry, tmp_path: Path) -> None:
    robot = load(robot_description(arm), tmp_path)
    assert robot.actuated_joint_names == list(JOINT_NAMES)
    assert set(robot.link_map) == set(frame_ids())
    axes = [tuple(robot.joint_map[name].axis) for name in JOINT_NAMES]
    assert axes == [(0.0, 0.0, 1.0), (0.0, -1.0, 0.0), (0.0, -1.0, 0.0)]
    for index, name in enumerate(JOINT_NAMES):
        joint = robot.joint_map[name]
        low, high = arm.lower_limits[index], arm.upper_limits[index]
        if math.isfinite(low) and math.isfinite(high):
            assert joint.type == 'revolute'
            assert (joint.limit.lower, joint.limit.upper) == (low, high)
        else:
            assert joint.type == 'continuous'
    assert robot.joint_map['tip_joint'].type == 'fixed'


def test_fk_at_simulated_states_equals_package_fk(simulated_states: np.ndarray,
                                                  tmp_path: Path) -> None:
    arm = ArmGeometry()
    robot = load(robot_description(arm), tmp_path)
    expected = arm.forward_many(simulated_states)
    for q, tip in zip(simulated_states, expected):
        robot.update_cfg(dict(zip(JOINT_NAMES, q)))
        urdf_tip = robot.get_transform('tip', 'base_link')[:3, 3]
        assert np.max(np.abs(urdf_tip - tip)) < 1e-9
        poses = frame_poses(arm, q)
        for frame in frame_ids():
            assert np.max(np.abs(robot.get_transform(frame, 'base_link') - poses[frame])) < 1e-9


@pytest.mark.parametrize('arm', ARMS)
def test_fk_across_the_joint_ranges(arm: ArmGeometry, tmp_path: Path) -> None:
    robot = load(robot_description(arm, base_frame='world', tip_frame='tool0'), tmp_path)
    rng = np.random.default_rng(13)
    lows = np.maximum(arm.lower_limits, -math.pi)
    highs = np.minimum(arm.upper_limits, math.pi)
    for q in rng.uniform(lows, highs, size=(200, 3)):
        robot.update_cfg(dict(zip(JOINT_NAMES, q)))
        assert np.max(np.abs(robot.get_transform('tool0', 'world')[:3, 3]
                             - arm.forward(q))) < 1e-9


def test_frames_are_distinct() -> None:
    with pytest.raises(ValueError, match='distinct'):
        robot_description(ArmGeometry(), base_frame='link1')
    root = ElementTree.fromstring(robot_description(ArmGeometry()).encode())
    assert [link.get('name') for link in root.iter('link')] == list(frame_ids())
