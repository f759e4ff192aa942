"""The ik node's core without ROS: setpoints with their velocity, and tip errors by stamp."""

import pytest
from resonant_ctrl.config import default_config
from resonant_ctrl.config import load_run_config
from resonant_ctrl.kinematics.arm import UnreachableError
from resonant_ctrl.loop.ik import IkCore, TipErrors

MS = 1_000_000


@pytest.fixture(scope='module')
def config():
    return load_run_config(default_config())


def reference(config, k):
    return tuple(float(v) for v in config.trajectory.state(k * 1e-3).position)


def test_setpoints_are_the_ik_with_the_backward_difference_velocity(config):
    core = IkCore(config.arm, config.elbow)
    first = core.setpoint(0, reference(config, 0))
    assert first.velocity == (0.0, 0.0, 0.0)
    assert first.position == pytest.approx(tuple(config.arm.inverse(reference(config, 0),
                                                                    elbow=config.elbow)))
    second = core.setpoint(2 * MS, reference(config, 2))  # 2 ms later
    for i in range(3):
        assert second.velocity[i] == (second.position[i] - first.position[i]) / 2e-3
    assert any(abs(v) > 0.01 for v in second.velocity)
    assert core.tip(second.position) == pytest.approx(reference(config, 2), abs=1e-12)


def test_a_restart_or_an_old_stamp_gives_zero_velocity(config):
    core = IkCore(config.arm, config.elbow)
    core.setpoint(0, reference(config, 0))
    core.restart()
    assert core.setpoint(MS, reference(config, 1)).velocity == (0.0, 0.0, 0.0)
    assert core.setpoint(MS, reference(config, 2)).velocity == (0.0, 0.0, 0.0)  # same stamp


def test_an_unreachable_reference_keeps_the_previous_setpoint(config):
    core = IkCore(config.arm, config.elbow)
    good = core.setpoint(0, reference(config, 0))
    with pytest.raises(UnreachableError):
        core.setpoint(MS, (10.0, 0.0, 0.0))
    after = core.setpoint(2 * MS, reference(config, 2))
    assert after.velocity[0] == (after.position[0] - good.position[0]) / 2e-3


def test_tip_errors_pair_by_stamp_in_either_order():
    errors = TipErrors(references_kept=3, tips_pending=2)
    assert errors.add_reference(1, (1.0, 2.0, 3.0)) is None
    assert errors.add_tip(1, (1.5, 2.0, 2.0)) == (0.5, 0.0, -1.0)
    assert errors.add_tip(2, (0.0, 0.0, 0.0)) is None  # its reference comes later
    assert errors.add_reference(2, (1.0, 1.0, 1.0)) == (2, (-1.0, -1.0, -1.0))
    for stamp in (3, 4, 5):
        errors.add_tip(stamp, (0.0, 0.0, 0.0))
    assert errors.add_reference(3, (0.0, 0.0, 0.0)) is None  # the oldest tip went
    assert errors.add_reference(5, (0.0, 0.0, 1.0)) == (5, (0.0, 0.0, -1.0))
    assert 1 not in errors.references  # three references kept
    with pytest.raises(ValueError, match='references_kept'):
        TipErrors(references_kept=0)
