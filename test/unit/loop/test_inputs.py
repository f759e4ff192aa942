"""The controller's loop logic without ROS: lockstep pairing, realtime stale inputs."""

import itertools

import pytest
from resonant_ctrl.loop.inputs import (
    CONTROL, Cycle, InputWatch, JOINT_STATES, LockstepPairing, NOTHING, SETPOINTS, ZERO_VOLTS)
from support.clock import FakeClock

MS = 1_000_000
TIMEOUT = 0.2


def point(k):
    return (0.001 * k, -0.002 * k, 0.5 + k)


def setpoint(k):
    return (1.0 + k, 2.0 + k, 3.0 + k)


# -- lockstep --------------------------------------------------------------------------------


@pytest.mark.parametrize('order', list(itertools.permutations(range(4))))
def test_pairs_by_stamp_in_any_arrival_order(order):
    # Two cycles, their setpoint and state each: events 0, 1 = setpoint, state of cycle 0;
    # 2, 3 = of cycle 1. Every interleaving answers each cycle once, when its second half comes.
    pairing = LockstepPairing(holding=False)
    answered = []
    for event in order:
        k, is_state = divmod(event, 2)
        if is_state:
            cycle = pairing.add_state(k * MS, point(k))
        else:
            cycle = pairing.add_setpoint(k * MS, setpoint(k))
        if cycle is not None:
            answered.append(cycle)
            assert cycle == Cycle(k * MS, setpoint(k), point(k))
            partner = 2 * k + (1 - is_state)
            assert order.index(partner) < order.index(event), 'answered before its partner'
    assert sorted(answered) == [Cycle(k * MS, setpoint(k), point(k)) for k in (0, 1)]
    assert pairing.setpoints == {} and pairing.states == {}


def test_pending_limit_drops_the_oldest_unmatched():
    pairing = LockstepPairing(limit=3, holding=False)
    for k in range(5):
        assert pairing.add_state(k * MS, point(k)) is None
    assert list(pairing.states) == [2 * MS, 3 * MS, 4 * MS]
    # The dropped states are gone: their setpoints wait in turn, the kept ones pair.
    assert pairing.add_setpoint(0, setpoint(0)) is None
    assert pairing.add_setpoint(3 * MS, setpoint(3)) == Cycle(3 * MS, setpoint(3), point(3))
    for k in range(5, 9):
        pairing.add_setpoint(k * MS, setpoint(k))
    assert list(pairing.setpoints) == [6 * MS, 7 * MS, 8 * MS]


def test_cycles_before_the_first_design_are_held_then_released_in_order():
    pairing = LockstepPairing()
    assert pairing.holding
    assert pairing.add_setpoint(0, setpoint(0)) is None
    assert pairing.add_state(0, point(0)) is None  # paired, but no design to answer it
    assert pairing.add_state(MS, point(1)) is None
    assert pairing.add_setpoint(MS, setpoint(1)) is None
    assert pairing.setpoints == {} and pairing.states == {}
    assert pairing.release() == [Cycle(0, setpoint(0), point(0)),
                                 Cycle(MS, setpoint(1), point(1))]
    assert not pairing.holding and pairing.held == []
    assert pairing.release() == []  # a later design releases nothing
    pairing.add_state(2 * MS, point(2))
    assert pairing.add_setpoint(2 * MS, setpoint(2)) == Cycle(2 * MS, setpoint(2), point(2))


def test_pairing_refuses_a_limit_below_one():
    with pytest.raises(ValueError, match='limit'):
        LockstepPairing(limit=0)


# -- realtime --------------------------------------------------------------------------------


def flow(watch, clock, k0, count, states=True, setpoints=True):
    """Feed ``count`` cycles 1 ms apart from cycle k0; return the replies and the events."""
    replies, events = [], []
    for k in range(k0, k0 + count):
        clock.advance(0.001)
        if setpoints:
            event = watch.add_setpoint(k * MS, setpoint(k), (0.0, 0.0, 0.0))
            if event is not None:
                events.append(event)
        if states:
            reply = watch.answer(k * MS)
            replies.append(reply)
            events.extend(reply.events)
    return replies, events


def test_a_state_before_the_first_setpoint_gets_no_answer():
    clock = FakeClock()
    watch = InputWatch(TIMEOUT, 'zero', clock)
    assert watch.answer(0).action == NOTHING
    clock.advance(10.0)  # no setpoint ever: waiting, not stale
    assert watch.answer(MS).action == NOTHING
    assert watch.check() == () and watch.stale_inputs() == []
    assert watch.setpoints.missing == 0  # the buffer is not asked before the first setpoint
    watch.add_setpoint(5 * MS, setpoint(5), (0.0, 0.0, 0.0))
    assert watch.answer(4 * MS).action == NOTHING  # older than every setpoint
    assert watch.values()['states_before_first_setpoint'] == 1


def test_each_state_gets_the_setpoint_of_its_instant():
    clock = FakeClock()
    watch = InputWatch(TIMEOUT, 'zero', clock)
    replies, events = flow(watch, clock, 0, 10)
    assert [r.action for r in replies] == [CONTROL] * 10
    assert [r.setpoint for r in replies] == [setpoint(k) for k in range(10)]
    assert events == []
    assert watch.values()['setpoints_exact'] == 10


@pytest.mark.parametrize('action', ['zero', 'hold'])
def test_stale_setpoints_give_the_safe_output_until_they_return(action):
    clock = FakeClock()
    watch = InputWatch(TIMEOUT, action, clock)
    flow(watch, clock, 0, 50)
    # The setpoints stop; the states go on. Within the timeout: extrapolated setpoints.
    replies, events = flow(watch, clock, 50, 190, setpoints=False)
    assert {r.action for r in replies} == {CONTROL} and events == []
    replies, events = flow(watch, clock, 240, 20, setpoints=False)
    assert len(events) == 1
    event = events[0]
    assert event.what == SETPOINTS and event.stale and event.age > TIMEOUT
    assert event.zero_volts == (action == 'zero') and not event.publish_zero
    assert ('zero volts' if action == 'zero' else 'holding the last setpoint') in (
        event.describe())
    expected = ((ZERO_VOLTS, None) if action == 'zero' else (CONTROL, setpoint(49)))
    stale_from = next(i for i, r in enumerate(replies) if r.events)
    assert all(r.action == CONTROL for r in replies[:stale_from])
    assert [(r.action, r.setpoint) for r in replies[stale_from:]] == (
        [expected] * (20 - stale_from))
    assert watch.safe_cycles == 20 - stale_from and watch.stale_events == 1
    assert watch.stale_inputs() == [SETPOINTS]
    assert watch.problem() == ('setpoints stale: safe output '
                               f'({"zero volts" if action == "zero" else "hold"})')
    # Fresh setpoints: one recovery, then control to them again.
    replies, events = flow(watch, clock, 260, 5)
    assert [(e.what, e.stale) for e in events] == [(SETPOINTS, False)]
    assert events[0].describe() == 'setpoints fresh again: control resumes'
    assert [(r.action, r.setpoint) for r in replies] == [
        (CONTROL, setpoint(k)) for k in range(260, 265)]
    assert watch.problem() == '' and watch.safe_cycles == 20 - stale_from


def test_stale_states_call_for_one_zero_command_then_recover():
    clock = FakeClock()
    watch = InputWatch(TIMEOUT, 'hold', clock)
    flow(watch, clock, 0, 20)
    clock.advance(TIMEOUT - 0.001)
    assert watch.check() == ()  # within the timeout: not yet
    clock.advance(0.011)
    events = watch.check()
    assert [(e.what, e.stale) for e in events] == [(SETPOINTS, True), (JOINT_STATES, True)]
    states = events[1]
    assert states.zero_volts and states.publish_zero  # zero volts even with 'hold'
    assert 'joint states stale: no good message for 0.210 s (timeout 0.2 s): zero volts' == (
        states.describe())
    assert watch.check() == ()  # once
    assert watch.problem() == 'setpoints and joint states stale: safe output (zero volts)'
    assert watch.values()['stale_events'] == 2
    replies, events = flow(watch, clock, 300, 3)
    assert [(e.what, e.stale) for e in events] == [(SETPOINTS, False), (JOINT_STATES, False)]
    assert [r.action for r in replies] == [CONTROL] * 3 and watch.problem() == ''


def test_ages_restart_after_a_design_so_its_pause_is_not_staleness():
    clock = FakeClock()
    watch = InputWatch(TIMEOUT, 'zero', clock)
    flow(watch, clock, 0, 10)
    clock.advance(0.15)  # a design of 150 ms
    watch.resume()
    clock.advance(0.15)  # 300 ms since the last message, 150 ms since the design
    assert watch.check() == ()
    assert watch.values()['setpoint_age_s'] == pytest.approx(0.15)
    clock.advance(0.06)
    assert [e.what for e in watch.check()] == [SETPOINTS, JOINT_STATES]
    # A stale input stays stale through a design, its age untouched: only fresh data end it.
    age = watch.values()['state_age_s']
    watch.resume()
    assert watch.stale_inputs() == [SETPOINTS, JOINT_STATES]
    assert watch.values()['state_age_s'] == age == pytest.approx(0.21)


def test_watch_refuses_an_unknown_stale_action():
    with pytest.raises(ValueError, match='stale_action'):
        InputWatch(TIMEOUT, 'brake', FakeClock())
