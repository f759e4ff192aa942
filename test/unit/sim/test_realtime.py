"""
The pieces of the realtime mode without ROS.

The arm on the wall clock, the setpoint of a state's instant, the CPU list of real-time
scheduling, the realtime plant against the closed loop. Real-time scheduling of a process and
the time-base check of a recording: ``test/ros/test_realtime.py``.
"""

import ctypes
import math
import os
import threading

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from resonant_ctrl.config.run import load_run_config
from resonant_ctrl.controller.setpoints import SetpointBuffer
from resonant_ctrl.loop.plant import WallClockPlant
from resonant_ctrl.motor import MotorPlant, PAPER_K, PAPER_T
from resonant_ctrl.scheduling import is_user_data_receiver, parse_cpus, select_threads
from resonant_ctrl.sim.motor import MotorBank, MotorModel
from support import ROOT

MS = 1_000_000
T0 = 1_797_000_000_123_456_789  # a wall-clock instant, not on the grid


def exact_motor(theta, omega, u, t, K=PAPER_K, T=PAPER_T):
    """Solve theta' = omega, T omega' = K u - omega in closed form over t seconds."""
    decay = math.exp(-t / T)
    omega_t = K * u + (omega - K * u) * decay
    theta_t = theta + K * u * t + (omega - K * u) * T * (1.0 - decay)
    return theta_t, omega_t


# -- MotorModel.step_segments --------------------------------------------------------------


def test_a_voltage_change_inside_a_sample_matches_the_closed_form():
    motor = MotorModel(MotorPlant(gear_ratio=1.0), ts=1e-3)
    motor.reset(0.3, 5.0)
    motor.step_segments([(0.37e-3, 2.0), (0.63e-3, -7.5)])
    theta, omega = exact_motor(0.3, 5.0, 2.0, 0.37e-3)
    theta, omega = exact_motor(theta, omega, -7.5, 0.63e-3)
    assert motor.motor_angle == pytest.approx(theta, rel=1e-13, abs=1e-15)
    assert motor.motor_speed == pytest.approx(omega, rel=1e-12)
    assert motor.steps == 1 and motor.voltage == -7.5


def test_one_segment_is_the_sample_bit_for_bit_and_bad_segments_are_refused():
    a, b = MotorModel(MotorPlant(gear_ratio=3.0)), MotorModel(MotorPlant(gear_ratio=3.0))
    for k in range(50):
        a.step(math.sin(k))
        b.step_segments([(1e-3, math.sin(k))])
    assert (a.motor_angle, a.motor_speed) == (b.motor_angle, b.motor_speed)
    with pytest.raises(ValueError, match='sum to ts'):
        a.step_segments([(0.4e-3, 1.0), (0.4e-3, 1.0)])
    with pytest.raises(ValueError, match='>= 0'):
        a.step_segments([(-0.1e-3, 1.0), (1.1e-3, 1.0)])


# -- WallClockPlant ------------------------------------------------------------------------


def test_the_arm_is_held_until_the_first_command_then_falls_under_gravity_at_zero_volts():
    from resonant_ctrl.sim.rigid_arm import RigidArmBank
    config = load_run_config(ROOT / 'config' / 'tracking.yaml')
    bank = RigidArmBank(MotorBank.paper().motors, config.arm)
    start = config.start_positions()
    bank.reset_joints(start)
    plant = WallClockPlant(bank, T0)
    plant.advance(T0 + 500 * MS)  # half a second of samples, no command: held
    assert plant.counts.samples == 500 and bank.joint_positions == pytest.approx(start, abs=0)
    plant.command((0.0, 0.0, 0.0), plant.now_ns)
    plant.advance(plant.now_ns + 100 * MS)  # released at 0 V: joints 2 and 3 drop
    moved = np.abs(np.subtract(bank.joint_positions, start))
    assert moved[1] > 1e-4 and moved[2] > 1e-4, moved


@settings(max_examples=40, deadline=None)
@given(st.lists(st.integers(min_value=1, max_value=7_300_000), min_size=1, max_size=60))
def test_late_and_skipped_ticks_lose_no_time(gaps):
    """However the ticks come, the arm is at the last grid instant, as if stepped every 1 ms."""
    plant = WallClockPlant(MotorBank.paper(), T0)
    plant.command((3.0, -2.0, 1.0), T0)
    wall = T0
    for gap in gaps:
        wall += gap
        plant.advance(wall)
    samples = (wall // MS * MS - plant.first_ns) // MS
    assert plant.now_ns == wall // MS * MS and plant.now_ns % MS == 0 and plant.now_ns <= wall
    assert plant.counts.samples == samples
    assert plant.sim_time == pytest.approx(samples * 1e-3, abs=1e-12)
    # The command arrived at T0, inside the first period: from there on it holds.
    reference = MotorBank.paper()
    reference.step_segments(((T0 - plant.first_ns) * 1e-9, (plant.first_ns + MS - T0) * 1e-9),
                            ((0.0, 0.0, 0.0), (3.0, -2.0, 1.0)))
    for _ in range(samples - 1):
        reference.step((3.0, -2.0, 1.0))
    if samples:
        assert plant.bank.joint_positions == pytest.approx(reference.joint_positions, rel=1e-12)


def test_a_command_is_applied_from_its_arrival_and_late_answers_are_counted():
    plant = WallClockPlant(MotorBank.paper(), T0)
    start = plant.now_ns
    assert plant.advance(start + MS + 10_000) == 1
    plant.published()
    # The answer to the state at start + 1 ms arrives 0.25 ms later: applied from there.
    plant.command((12.0, 0.0, -12.0), start + MS + 250_000, answers_ns=start + MS)
    assert plant.advance(start + 2 * MS + 5_000) == 1
    plant.published()
    expected = MotorBank.paper()
    expected.step((0.0, 0.0, 0.0))
    expected.step_segments((0.25e-3, 0.75e-3), ((0.0, 0.0, 0.0), (12.0, 0.0, -12.0)))
    assert plant.bank.joint_positions == expected.joint_positions
    assert plant.counts.late_commands == 0 and plant.counts.held_periods == 0
    # No answer to the state at start + 2 ms within its period: held, then a late answer.
    assert plant.advance(start + 3 * MS + 1_000) == 1
    plant.published()
    plant.command((1.0, 1.0, 1.0), start + 4 * MS + 100_000, answers_ns=start + 3 * MS)
    assert plant.counts.late_commands == 1
    assert plant.counts.held_periods == 1
    # A tick 3.5 periods late covers the samples it missed and publishes the last one only.
    assert plant.advance(start + 7 * MS + 500_000) == 4
    assert plant.counts.skipped == 3
    assert plant.counts.max_lag_ns == 3 * MS + 500_000


def test_the_longest_gap_between_commands_is_measured_and_a_watchdog_hold_is_no_command():
    plant = WallClockPlant(MotorBank.paper(), T0)
    start = plant.now_ns
    plant.command((1.0, 1.0, 1.0), start + 100_000)
    plant.command((1.0, 1.0, 1.0), start + 1_300_000)
    plant.hold((0.0, 0.0, 0.0), start + 200 * MS)  # the amplifier's watchdog
    assert plant.counts.max_command_gap_ns == 1_200_000
    plant.command((2.0, 2.0, 2.0), start + 250 * MS)
    assert plant.counts.max_command_gap_ns == 250 * MS - 1_300_000


def test_before_the_next_instant_nothing_advances():
    plant = WallClockPlant(MotorBank.paper(), T0)
    assert plant.advance(plant.now_ns + MS - 1) == 0
    assert plant.advance(plant.now_ns + MS) == 1


# -- SetpointBuffer ------------------------------------------------------------------------


def test_the_setpoint_of_the_state_instant_exact_extrapolated_or_none():
    buffer = SetpointBuffer()
    velocity = (1.0, -2.0, 0.5)
    for k in range(10, 20):
        t = k * 1e-3
        buffer.add(k * MS, (t, -2 * t, 0.5 * t), velocity)
    assert buffer.at(9 * MS) is None  # before the path started
    assert buffer.at(12 * MS) == (0.012, -0.024, 0.006)
    assert len(buffer) == 8  # the older ones are gone: the states come in order
    # Between the grid, and past the newest: moved on with the velocity (exact for a line).
    assert buffer.at(int(14.4 * MS)) == pytest.approx((0.0144, -0.0288, 0.0072), abs=1e-15)
    assert buffer.at(25 * MS) == pytest.approx((0.025, -0.05, 0.0125), abs=1e-15)
    assert (buffer.exact, buffer.extrapolated, buffer.missing) == (1, 2, 1)


def test_extrapolation_stops_at_the_horizon_and_capacity_bounds_the_buffer():
    buffer = SetpointBuffer(capacity=5, horizon_ns=10 * MS)
    for k in range(8):
        buffer.add(k * MS, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
    assert len(buffer) == 5
    assert buffer.at(1 * MS) is None  # dropped by the capacity
    assert buffer.at(107 * MS) == pytest.approx((0.01, 0.01, 0.01))


# -- scheduling ----------------------------------------------------------------------------

def test_user_data_receive_threads_are_told_from_discovery_by_their_port():
    # Domain 0: 7400 discovery multicast, 7401 user multicast, 7410 + 2p / 7411 + 2p the
    # discovery / user unicast ports of participant p; domain 5 adds 1250.
    assert is_user_data_receiver('dds.udp.7411', 0)
    assert is_user_data_receiver('dds.shm.7415', 0)
    assert is_user_data_receiver('dds.shm.8663', 5)
    for name in ('dds.udp.7410', 'dds.shm.7400', 'dds.ev.0', 'dds.asyn.0.1', 'dds.shm.wdog',
                 'python', 'dds.udp.8663'):
        assert not is_user_data_receiver(name, 0), name


def test_the_loop_thread_set_is_this_thread_and_the_receivers():
    assert select_threads('main') == [threading.get_native_id()]
    assert threading.get_native_id() in select_threads('loop')
    assert set(select_threads('loop')) <= set(select_threads('all'))
    with pytest.raises(ValueError, match='must be one of all, loop, main, middleware'):
        select_threads('every')


def test_the_middleware_set_is_the_threads_fast_dds_named():
    libc = ctypes.CDLL(None, use_errno=True)  # this process's own symbols: libc's prctl
    named, release = threading.Event(), threading.Event()
    ids = {}

    def thread(name: bytes) -> None:
        libc.prctl(15, name, 0, 0, 0)  # PR_SET_NAME: what Fast DDS does to its threads
        ids[name] = threading.get_native_id()
        named.set() if len(ids) == 2 else None
        release.wait(30)

    threads = [threading.Thread(target=thread, args=(n,)) for n in (b'dds.udp.7411', b'work')]
    for t in threads:
        t.start()
    try:
        assert named.wait(30)
        chosen = select_threads('middleware')
        assert ids[b'dds.udp.7411'] in chosen
        assert ids[b'work'] not in chosen and threading.get_native_id() not in chosen
    finally:
        release.set()
        for t in threads:
            t.join()


def test_cpus_are_checked_against_the_machine():
    assert parse_cpus('') == ()
    assert parse_cpus('0') == (0,)
    with pytest.raises(ValueError, match='comma-separated CPU numbers'):
        parse_cpus(f'0,{os.cpu_count()}')
    with pytest.raises(ValueError, match='cpus'):
        parse_cpus('one')


# -- the realtime plant and the closed loop -----------------------------------------------

def test_the_wall_clock_plant_answered_late_is_the_closed_loop_with_that_delay():
    """The graph's realtime plant, fed answers 0.3 ms after each instant, is the oracle's loop."""
    from resonant_ctrl.config import bank_settings, effective_values, load_params_file
    from resonant_ctrl.config import motor_bank, start_joint_positions
    from resonant_ctrl.controller.bank import ControllerBank
    from resonant_ctrl.config.factories import arm_from, ellipse_from
    from resonant_ctrl.study import simulate_config
    delay_ns, steps = 300_000, 600
    oracle, _ = simulate_config(ROOT / 'config' / 'tracking.yaml', 600 * 1e-3 / 4.844224,
                                delay=delay_ns * 1e-9)
    data = load_params_file(ROOT / 'config' / 'tracking.yaml')
    sim, ctrl = effective_values(data, 'motor_sim'), effective_values(data, 'controller')
    ellipse, arm = ellipse_from(sim), arm_from(sim)
    bank = ControllerBank(bank_settings(ctrl, ellipse.omega0))
    motors = motor_bank(sim)
    motors.reset_joints(start_joint_positions(sim))
    plant = WallClockPlant(motors, T0)
    previous, q_prev = None, None
    positions = []
    for k in range(min(steps, len(oracle.positions))):
        if k:
            plant.advance(plant.now_ns + MS + 5_000)  # each tick a little late
        positions.append(motors.measured_joint_positions)
        state = ellipse.state(k * 1e-3, previous)
        previous = state
        q_prev = arm.inverse(state.position, elbow='up', q_prev=q_prev)
        u = bank.update(tuple(float(v) for v in q_prev), positions[-1])
        plant.published()
        plant.command(u, plant.now_ns + delay_ns, answers_ns=plant.now_ns)
    n = len(positions)
    assert np.max(np.abs(np.array(positions) - oracle.positions[:n])) < 1e-12
    assert plant.counts.late_commands == 0 and plant.counts.held_periods == 0


def test_a_delayed_answer_costs_the_start_transient_not_the_steady_error():
    from resonant_ctrl.study import simulate_config
    config = ROOT / 'config' / 'tracking.yaml'
    errors = {}
    for delay in (0.0, 0.5e-3):
        run, period = simulate_config(config, 2, delay=delay)
        errors[delay] = [e * 1e3 for e in run.max_error_per_loop(period)]
    assert errors[0.5e-3][0] > errors[0.0][0] * 1.05  # the transient grows with the delay
    assert errors[0.5e-3][1] == pytest.approx(errors[0.0][1], rel=1e-3)
    with pytest.raises(ValueError, match='delay must be'):
        simulate_config(config, 0.1, delay=1e-3)
