"""The controller node's core without ROS: design and ω0, the cycle, the safe outputs."""

import dataclasses
import math
import random

import numpy as np
import pytest
from resonant_ctrl.config import bank_settings, default_config, load_run_config
from resonant_ctrl.controller.bank import ControllerBank
from resonant_ctrl.loop.control import ControlCore, ERROR, OK, WARN
from resonant_ctrl.loop.inputs import JOINT_STATES, SETPOINTS
from support.clock import FakeClock

MS = 1_000_000


@pytest.fixture(scope='module')
def config():
    return load_run_config(default_config())


def controller_values(config, **changes):
    """Return the controller node's values of the run, with the path's ω0 unless told."""
    values = config.values('controller')
    values['omega0'] = config.omega0
    values.update(changes)
    return values


def inputs(k):
    """Setpoint, measured state and setpoint velocity of cycle ``k`` (a slow sweep)."""
    setpoint = (0.1 * math.sin(0.01 * k), 0.5 + 0.05 * math.cos(0.01 * k), -0.2)
    state = (setpoint[0] - 1e-4, setpoint[1] + 2e-4, setpoint[2])
    return setpoint, state, (0.001 * math.cos(0.01 * k), 0.0, 0.0)


def summary(cycles=10, missed=0, late=0):
    return {'cycles': cycles, 'missed': missed, 'late': late}


# -- design and ω0 ---------------------------------------------------------------------------


def test_the_reference_omega0_designs_when_the_parameter_is_zero(config):
    core = ControlCore(settings_of=bank_settings)
    assert core.configure(controller_values(config, omega0=0.0)) is None  # ω0 unknown
    assert core.bank is None
    design = core.reference_omega0(2.0)
    assert design.what == 'initial design' and design.settings.omega0 == 2.0
    assert core.reference_omega0(3.0).what == 're-designed'
    assert core.settings.omega0 == 3.0


def test_the_configured_omega0_wins_over_the_reference(config):
    core = ControlCore(settings_of=bank_settings)
    core.configure(controller_values(config, omega0=1.5))
    assert core.reference_omega0(4.0) is None  # not the ω0 that counts: no re-design
    assert core.settings.omega0 == 1.5


def test_a_failed_design_changes_nothing(config):
    core = ControlCore(settings_of=bank_settings)
    good = controller_values(config, omega0=0.0)
    core.configure(good)
    core.reference_omega0(2.0)
    bank, values = core.bank, core.values
    bad = dict(good)
    bad['joint1.lambda'] = 1e-9  # far below the sampled loop's limit: no valid discretisation
    with pytest.raises(ValueError, match='joint1'):
        core.configure(bad)
    assert core.bank is bank and core.values is values
    with pytest.raises(ValueError):
        core.reference_omega0(1e6)  # beyond what the sample time can realise
    assert core.topic_omega0 == 2.0 and core.bank is bank  # the topic's ω0 rolled back


def test_a_redesign_is_bumpless_and_records_the_last_answered_stamp(config):
    retuned, kept = ControlCore(settings_of=bank_settings), ControlCore(settings_of=bank_settings)
    for core in (retuned, kept):
        core.configure(controller_values(config))
        for k in range(50):
            core.cycle(k * MS, *inputs(k))
    design = retuned.configure(controller_values(config, **{'joint2.lambda': 0.05}))
    assert design.what == 're-designed' and design.after_stamp_ns == 49 * MS
    assert design.describe() == f're-designed after the cycle stamped {49 * MS} ns'
    # The first answer of the new design is the old design's (bumpless), the next ones differ.
    np.testing.assert_allclose(retuned.cycle(50 * MS, *inputs(50)),
                               kept.cycle(50 * MS, *inputs(50)), rtol=0, atol=1e-12)
    assert list(retuned.cycle(51 * MS, *inputs(51))) != list(kept.cycle(51 * MS, *inputs(51)))


def test_reset_zeroes_the_design_in_force(config):
    core = ControlCore(settings_of=bank_settings)
    assert core.reset() is None  # nothing designed yet
    core.configure(controller_values(config))
    fresh = ControlCore(settings_of=bank_settings)
    fresh.configure(controller_values(config))
    for k in range(20):
        core.cycle(k * MS, *inputs(k))
    design = core.reset()
    assert design.reset and design.what == 'reset' and design.settings == fresh.settings
    assert list(core.cycle(0, *inputs(0))) == list(fresh.cycle(0, *inputs(0)))


# -- the cycle -------------------------------------------------------------------------------


def test_the_cycle_is_the_controller_bank(config):
    core = ControlCore(settings_of=bank_settings)
    core.configure(controller_values(config))
    bank = ControllerBank(core.settings)
    for k in range(200):
        assert core.cycle(k * MS, *inputs(k)) == bank.update(*inputs(k))


def test_the_lockstep_messages_give_the_cycles_of_the_simulation(config):
    # The node feeds setpoints and states one message at a time, in any order; the closed-loop
    # simulation calls cycle() with both. They answer with the same voltages.
    messages = ControlCore(settings_of=bank_settings)
    simulation = ControlCore(settings_of=bank_settings)
    messages.configure(controller_values(config))
    simulation.configure(controller_values(config))
    order = random.Random(7)
    answers = {}
    pending = []
    for k in range(300):
        setpoint, state, velocity = inputs(k)
        pending += [('setpoint', k, setpoint, velocity), ('state', k, state)]
        if len(pending) >= 6 or k == 299:
            order.shuffle(pending)
            for item in pending:
                answer = (messages.on_setpoint(item[1] * MS, item[2], item[3])
                          if item[0] == 'setpoint' else messages.on_state(item[1] * MS, item[2]))
                if answer.command is not None:
                    answers[answer.command.stamp_ns] = list(answer.command.voltages)
            pending = []
    # A cycle is answered when its second message comes: compare in the order of the answers.
    stamps = list(answers)
    reference = {stamp: list(simulation.cycle(stamp, *inputs(stamp // MS))) for stamp in stamps}
    assert len(answers) == 300 and answers == reference


def test_lockstep_cycles_wait_for_the_first_design(config):
    core = ControlCore(settings_of=bank_settings)
    core.configure(controller_values(config, omega0=0.0))
    for k in range(3):
        setpoint, state, velocity = inputs(k)
        assert core.on_setpoint(k * MS, setpoint, velocity).command is None
        assert core.on_state(k * MS, state).command is None
    design = core.reference_omega0(1.3)
    assert [command.stamp_ns for command in design.commands] == [0, MS, 2 * MS]
    assert core.on_setpoint(3 * MS, *inputs(3)[::2]).command is None
    assert core.on_state(3 * MS, inputs(3)[1]).command.stamp_ns == 3 * MS


def test_a_nonfinite_output_goes_out_as_zero_volts_and_resets(config):
    core = ControlCore(settings_of=bank_settings)
    core.configure(controller_values(config))
    setpoint, state, velocity = inputs(0)
    core.cycle(0, setpoint, state, velocity)
    core.on_setpoint(MS, setpoint, velocity)
    command = core.on_state(MS, (math.inf, state[1], state[2])).command
    assert command.voltages == [0.0, 0.0, 0.0] and not command.safe
    assert command.nonfinite is not None and not math.isfinite(sum(command.nonfinite))
    assert core.nonfinite_outputs == 1
    fresh = ControlCore(settings_of=bank_settings)
    fresh.configure(controller_values(config))
    assert list(core.cycle(2 * MS, *inputs(2))) == list(fresh.cycle(2 * MS, *inputs(2)))
    assert core.status(summary())[2]['nonfinite_outputs'] == 1


# -- realtime --------------------------------------------------------------------------------


def realtime_core(config, clock, stale_action='zero'):
    values = controller_values(config, mode='realtime', stale_action=stale_action)
    core = ControlCore.from_values(values, bank_settings, clock)
    core.configure(values)
    return core


def test_realtime_answers_each_state_with_the_setpoint_of_its_instant(config):
    clock = FakeClock()
    core = realtime_core(config, clock)
    bank = ControllerBank(core.settings)
    assert core.on_state(0, inputs(0)[1]).command is None  # before the first setpoint
    for k in range(1, 20):
        setpoint, state, velocity = inputs(k)
        core.on_setpoint(k * MS, setpoint, velocity)
        command = core.on_state(k * MS, state).command
        assert command.stamp_ns == k * MS and command.voltages == bank.update(*inputs(k))


def test_stale_setpoints_give_the_safe_output_and_recover(config):
    clock = FakeClock()
    core = realtime_core(config, clock)
    setpoint, state, velocity = inputs(1)
    core.on_setpoint(MS, setpoint, velocity)
    assert core.on_state(MS, state).command.safe is False
    clock.now += 0.5
    answer = core.on_state(2 * MS, state)
    assert answer.command.safe and answer.command.voltages == [0.0, 0.0, 0.0]
    assert [(e.what, e.stale) for e in answer.events] == [(SETPOINTS, True)]
    level, message, values = core.status(summary())
    assert level == ERROR and 'setpoints stale' in message and values['stale_events'] == 1
    recovery = core.on_setpoint(3 * MS, setpoint, velocity)
    assert [(e.what, e.stale) for e in recovery.events] == [(SETPOINTS, False)]
    assert core.status(summary())[0] == OK


def test_stale_states_call_for_one_zero_command_at_the_last_stamp(config):
    clock = FakeClock()
    core = realtime_core(config, clock)
    assert core.watchdog().command is None
    for k in (1, 2):
        setpoint, state, velocity = inputs(k)
        core.on_setpoint(k * MS, setpoint, velocity)
        core.on_state(k * MS, state)
    clock.now += 0.5
    core.on_setpoint(3 * MS, *inputs(3)[::2])  # fresh setpoints, no state
    answer = core.watchdog()
    assert [(e.what, e.stale) for e in answer.events] == [(JOINT_STATES, True)]
    assert answer.command.stamp_ns == 2 * MS and answer.command.safe
    assert core.watchdog().command is None  # once


def test_status_levels(config):
    core = ControlCore(settings_of=bank_settings)
    assert core.status(summary())[:2] == (WARN, 'waiting for omega0')
    core.configure(controller_values(config))
    assert core.status(summary(cycles=0))[:2] == (WARN, 'no cycles in this period')
    assert core.status(summary(late=1))[:2] == (WARN, 'late or missed cycles')
    level, message, values = core.status(summary())
    assert (level, message) == (OK, 'running')
    assert values['omega0'] == core.settings.omega0 and values['saturated_joints'] == 0


def test_a_baseline_cannot_be_redesigned(config):
    core = ControlCore(baseline='pd', settings_of=bank_settings)
    core.design(config.bank_settings())
    assert core.settings == config.bank_settings()
    with pytest.raises(ValueError, match='baseline'):
        core.design(dataclasses.replace(config.bank_settings(), omega0=2.0))
