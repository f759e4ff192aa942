"""The motor simulator's lockstep protocol without ROS (the wall clock: test/unit/sim)."""

import pytest
from resonant_ctrl.loop.plant import FINISHED, FUTURE, LockstepPlant, OUT_OF_ORDER, STEPPED
from resonant_ctrl.motor import MotorPlant
from resonant_ctrl.sim.motor import MotorBank, MotorModel

TS_NS = 1_000_000


def motors():
    return MotorBank([MotorModel(MotorPlant(gear_ratio=1.0), ts=1e-3) for _ in range(3)])


def test_each_step_takes_the_command_stamped_like_its_state():
    bank, reference = motors(), motors()
    plant = LockstepPlant(bank, TS_NS, total_steps=3)
    assert plant.command(0, (1.0, 0.0, 0.0)).outcome == FUTURE  # before the start
    assert plant.start() == 0
    assert plant.command(TS_NS, (1.0, 0.0, 0.0)) == (FUTURE, 0)
    assert plant.command(0, (1.0, 2.0, 3.0)) == (STEPPED, TS_NS)
    reference.step((1.0, 2.0, 3.0))
    assert bank.joint_positions == reference.joint_positions
    assert plant.command(0, (9.0, 9.0, 9.0)) == (OUT_OF_ORDER, TS_NS)  # answered already
    assert bank.joint_positions == reference.joint_positions
    assert plant.command(TS_NS, (0.0, 0.0, 0.0)).outcome == STEPPED
    assert plant.command(2 * TS_NS, (0.0, 0.0, 0.0)) == (FINISHED, 3 * TS_NS)
    assert plant.step == 3 and plant.stale == 3


def test_a_delay_holds_the_previous_command_for_its_part_of_the_sample():
    bank, reference = motors(), motors()
    plant = LockstepPlant(bank, TS_NS, delay=4e-4)
    plant.start()
    plant.command(0, (1.0, 1.0, 1.0))
    plant.command(TS_NS, (-1.0, 2.0, 0.0))
    reference.step_segments((4e-4, 1e-3 - 4e-4), ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0)))
    reference.step_segments((4e-4, 1e-3 - 4e-4), ((1.0, 1.0, 1.0), (-1.0, 2.0, 0.0)))
    assert bank.joint_positions == reference.joint_positions
    with pytest.raises(ValueError, match='delay must be >= 0 and < ts'):
        LockstepPlant(motors(), TS_NS, delay=1e-3)
