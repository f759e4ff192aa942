"""The trajectory node's core without ROS: references due at a clock, and path switches."""

import pytest
from resonant_ctrl.config import default_config
from resonant_ctrl.config import load_run_config
from resonant_ctrl.loop.reference import (
    CATCH_UP_STEPS, CLOCK_BACK, CLOCK_JUMP, ReferenceScheduler)
from resonant_ctrl.trajectory.switch import SwitchedTrajectory

MS = 1_000_000
LOOKAHEAD = 5


@pytest.fixture(scope='module')
def config():
    return load_run_config(default_config())


def stamps(release):
    return [stamp for stamp, _ in release.references]


def test_lockstep_releases_the_lookahead_each_evaluated_at_its_stamp(config):
    scheduler = ReferenceScheduler(config.trajectory, 1000.0, LOOKAHEAD)
    first = scheduler.on_clock(0)
    assert stamps(first) == [k * MS for k in range(LOOKAHEAD + 1)] and first.event is None
    assert stamps(scheduler.on_clock(MS)) == [(LOOKAHEAD + 1) * MS]
    assert scheduler.on_clock(MS).references == []  # the same tick again: nothing new
    for stamp, state in first.references:
        expected = config.trajectory.state(stamp * 1e-9).position
        assert tuple(state.position) == pytest.approx(tuple(expected), abs=1e-12)
    assert scheduler.released == LOOKAHEAD + 2


def test_a_clock_that_goes_back_restarts_there(config):
    scheduler = ReferenceScheduler(config.trajectory, 1000.0, LOOKAHEAD)
    for k in range(20):
        scheduler.on_clock(k * MS)
    back = scheduler.on_clock(3 * MS)
    assert back.event == CLOCK_BACK and back.at_ns == 3 * MS
    assert stamps(back)[0] == 3 * MS and scheduler.clock_restarts == 1


def test_a_clock_jump_is_resynchronised_not_caught_up(config):
    scheduler = ReferenceScheduler(config.trajectory, 1000.0, LOOKAHEAD)
    scheduler.on_clock(0)
    far = (LOOKAHEAD + CATCH_UP_STEPS + 50) * MS
    jump = scheduler.on_clock(far)
    assert jump.event == CLOCK_JUMP and scheduler.clock_jumps == 1
    assert stamps(jump) == [far + k * MS for k in range(LOOKAHEAD + 1)]
    assert jump.behind_ns == far - (LOOKAHEAD + 1) * MS
    near = scheduler.on_clock(far + (CATCH_UP_STEPS // 2) * MS)  # within a catch-up: all
    assert near.event is None and len(near.references) == CATCH_UP_STEPS // 2


def test_the_duration_ends_the_references(config):
    scheduler = ReferenceScheduler(config.trajectory, 1000.0, LOOKAHEAD, duration=0.01)
    released = []
    for k in range(30):
        released += stamps(scheduler.on_clock(k * MS))
    assert released == [k * MS for k in range(10)]


def test_realtime_starts_on_the_grid_and_counts_time_from_the_start(config):
    scheduler = ReferenceScheduler(config.trajectory, 1000.0, LOOKAHEAD)
    assert not scheduler.started
    start = scheduler.start(123_456_789)
    assert start == 124 * MS and scheduler.started
    release = scheduler.on_wall_clock(start)
    assert stamps(release) == [start + k * MS for k in range(LOOKAHEAD + 1)]
    assert tuple(release.references[0][1].position) == pytest.approx(
        tuple(config.trajectory.state(0.0).position), abs=1e-12)
    late = scheduler.on_wall_clock(start + (LOOKAHEAD + CATCH_UP_STEPS + 10) * MS)
    assert late.event == CLOCK_JUMP and len(late.references) == LOOKAHEAD + 1


def test_a_switch_before_the_start_replaces_the_path(config):
    scheduler = ReferenceScheduler(config.trajectory, 1000.0, LOOKAHEAD)
    new = load_run_config(default_config(), {'/**': {'path.speed': 0.05}}).trajectory
    assert scheduler.switch_to(new) is None
    assert scheduler.trajectory is new and scheduler.path is new and scheduler.switches == 1


def test_a_switch_blends_from_the_next_unreleased_stamp(config):
    scheduler = ReferenceScheduler(config.trajectory, 1000.0, LOOKAHEAD)
    for k in range(100):
        before = scheduler.on_clock(k * MS)
    new = load_run_config(default_config(), {'/**': {'path.speed': 0.05}}).trajectory
    at = scheduler.switch_to(new)
    assert at == (99 + LOOKAHEAD + 1) * MS
    assert isinstance(scheduler.trajectory, SwitchedTrajectory) and scheduler.path is new
    after = scheduler.on_clock(100 * MS)
    assert stamps(after) == [at]
    step = [a - b for a, b in zip(after.references[0][1].position,
                                  before.references[-1][1].position)]
    assert max(abs(v) for v in step) < 2e-3 * 0.1  # no jump: within what 1 ms moves the tip
