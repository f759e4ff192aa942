"""
The real node graph, as separate processes started by ``resonant-ctrl run``.

One 5-loop lockstep run with recording is shared by several checks: the per-loop error pattern
of the paper's Table 1, nothing lost, and bit-for-bit agreement with the pure-Python closed-loop
simulation of the same configuration (the oracle). One 1-loop run as a user types it (with the
analysis) is checked for its progress and report, and against two more runs for determinism,
one of them composed (``--compose``: the four nodes in one process), one live (``--live``).
"""

from pathlib import Path
import re

import numpy as np
import pytest
from resonant_ctrl.analysis.report import analyze
from resonant_ctrl.bag.reader import BagReader
from resonant_ctrl.kinematics.arm import ArmGeometry
from resonant_ctrl.study import simulate_config
from support import ROOT
from support.ros import resonant_ctrl
from support.verdict import check_realtime_verdict

PAPER_LOOP2_MM = 0.013606

pytestmark = pytest.mark.graph


LOOPS = 5


@pytest.fixture(scope='module')
def five_loops(tmp_path_factory):
    bag = tmp_path_factory.mktemp('graph') / 'five_loops'
    result = resonant_ctrl('run', '--mode', 'lockstep', '--loops', LOOPS, '--bag', bag,
                           '--no-analysis')
    return bag, result


@pytest.fixture(scope='module')
def one_loop(tmp_path_factory):
    """One loop as ``resonant-ctrl run --loops 1 --bag DIR`` runs it: the analysis included."""
    bag = tmp_path_factory.mktemp('graph') / 'one'
    return bag, resonant_ctrl('run', '--loops', 1, '--bag', bag)


def oracle(steps):
    """Simulate the default config in one process with the same libraries."""
    run, period = simulate_config(ROOT / 'config' / 'tracking.yaml', LOOPS)
    assert len(run.time) >= steps
    return run, period


def test_table1_pattern_in_the_graph(five_loops):
    bag, _ = five_loops
    table = analyze(bag).table
    errors = [loop.max_error_mm for loop in table.loops]
    assert len(errors) == LOOPS
    assert errors[0] > errors[1]
    assert f'{errors[1]:.3g}' == f'{errors[2]:.3g}'
    assert errors[1] <= PAPER_LOOP2_MM
    assert errors[2] <= PAPER_LOOP2_MM


def test_nothing_lost_every_step_recorded_once(five_loops):
    bag, result = five_loops
    reader = BagReader(bag)
    steps = int(result.stdout.split(' steps, sim_time=')[0].rsplit('finished: ', 1)[1])
    for topic in ('/joint_states', '/motor_commands', '/joint_setpoints', '/tip/reference'):
        assert reader.topics[topic].count == steps, topic
    # /tip/actual samples the states at 100 Hz (of sim time: each /clock, every 10 steps), and
    # each sample is the forward kinematics of the state of the same stamp.
    assert 0 < reader.topics['/tip/actual'].count <= steps // 10 + 1
    tips = reader.series(['/tip/actual', '/joint_states'])
    states = tips['/joint_states']
    index = np.searchsorted(states.stamp_ns, tips['/tip/actual'].stamp_ns)
    assert np.array_equal(states.stamp_ns[index], tips['/tip/actual'].stamp_ns)
    expected = ArmGeometry().forward_many(states.values['position'][index])
    assert np.max(np.abs(tips['/tip/actual'].values['point'] - expected)) < 1e-12
    assert reader.topics['/clock'].count == -(-steps // 10)  # clock_every = 10
    series = reader.series(['/joint_states', '/motor_commands'])
    assert np.array_equal(series['/joint_states'].stamp_ns, series['/motor_commands'].stamp_ns)
    assert np.all(np.diff(series['/joint_states'].stamp_ns) == 1_000_000)


def test_graph_equals_the_closed_loop_oracle(five_loops):
    bag, _ = five_loops
    series = BagReader(bag).series(['/joint_states', '/motor_commands', '/joint_setpoints'])
    states = series['/joint_states'].values['position']
    run, _ = oracle(len(states))
    n = len(states)
    assert np.max(np.abs(states - run.positions[:n])) < 1e-12
    assert np.max(np.abs(series['/joint_setpoints'].values['position']
                         - run.setpoints[:n])) < 1e-12
    assert np.max(np.abs(series['/motor_commands'].values['effort'] - run.voltages[:n])) < 1e-9


def test_a_lemniscate_run_equals_the_closed_loop_oracle(tmp_path):
    """path.kind and speed.law chosen with -p: the graph is still the library's simulation."""
    from resonant_ctrl.config import parse_overrides
    bag = tmp_path / 'lemniscate'
    choice = ['path.kind:=lemniscate', 'speed.law:=cosine', 'speed.amplitude:=0.2']
    resonant_ctrl('run', '--mode', 'lockstep', '--loops', 2, '--bag', bag, '--no-analysis',
                  *[arg for value in choice for arg in ('-p', value)])
    series = BagReader(bag).series(['/joint_states', '/motor_commands', '/joint_setpoints',
                                    '/tip/reference', '/trajectory/omega0'])
    run, period = simulate_config(ROOT / 'config' / 'tracking.yaml', 2,
                                  overrides=parse_overrides(choice))
    states = series['/joint_states'].values['position']
    n = len(states)
    assert n == len(run.time)
    assert np.max(np.abs(series['/tip/reference'].values['point'] - run.reference_tip)) < 1e-15
    assert np.max(np.abs(states - run.positions)) < 1e-12
    assert np.max(np.abs(series['/joint_setpoints'].values['position'] - run.setpoints)) < 1e-12
    assert np.max(np.abs(series['/motor_commands'].values['effort'] - run.voltages)) < 1e-9
    omega0 = series['/trajectory/omega0'].values['data']
    assert omega0[-1] == pytest.approx(2 * np.pi / period, rel=1e-15)
    table = analyze(bag).table
    assert table.period_s == pytest.approx(period, rel=1e-12)
    errors = [loop.max_error_mm for loop in table.loops]
    expected = [error * 1e3 for error in run.max_error_per_loop(period)]
    assert errors == pytest.approx(expected, rel=1e-6)
    assert errors[1] < 0.01  # measured 0.0047862 mm (simulate_run)


def test_two_lockstep_runs_are_identical_separate_or_composed(one_loop, tmp_path):
    """Deterministic, the same whether the nodes run in their processes or in one, live or not."""
    tables = []
    data = []
    # The separate processes: the run of test_run_prints_progress_and_table (its analysis
    # runs after the graph, on the bag).
    for name, layout in (('separate', None), ('composed', ('--compose',)),
                         ('live', ('--live', 0))):
        if layout is None:
            bag, result = one_loop
        else:
            bag = tmp_path / name
            result = resonant_ctrl('run', '--loops', 1, '--bag', bag, '--no-analysis', *layout)
        # The supervisor read each node's lines out of the composed process.
        assert '[run] lifecycle: controller, ik, trajectory, motor_sim active' in result.stdout
        assert re.search(r'^\[motor_sim +\] \[INFO\] finished: ', result.stdout, re.M)
        tables.append([(loop.max_error_mm, loop.rms_error_mm, loop.joint_max_error_rad)
                       for loop in analyze(bag).table.loops])
        series = BagReader(bag).series(['/motor_commands', '/joint_states'])
        data.append((series['/motor_commands'].values['effort'],
                     series['/joint_states'].values['position']))
    assert tables[0] == tables[1] == tables[2]
    for a, b, c in zip(*data):
        assert np.array_equal(a, b) and np.array_equal(a, c)


def test_run_prints_progress_and_table(one_loop):
    bag, result = one_loop
    assert '[run] loop 1 of 1' in result.stdout
    assert 'Table 1' in result.stdout or 'loop' in result.stdout.lower()
    assert Path(str(bag) + '_report', 'report.md').is_file()


# 14x the lockstep figure (0.00714 mm): the test's own bound, independent of the model the run
# checks itself against (10x its closed loop with the recorded answer delay, about 0.071 mm).
REALTIME_BOUND_MM = 0.1


def test_realtime_tracks_on_the_wall_clock(tmp_path):
    """Three realtime loops: the paper's accuracy order, on one time base, or a named failure."""
    bag = tmp_path / 'realtime'
    result = resonant_ctrl('run', '--mode', 'realtime', '--loops', 3, '--bag', bag,
                           '--no-analysis', timeout=180, check=False)
    assert 'finished:' in result.stdout, result.stdout[-3000:] + result.stderr[-3000:]
    assert '[run] scheduling: ' in result.stdout
    # The recorder's middleware threads on SCHED_FIFO (its receive threads among them), its
    # Python on normal scheduling (docs/performance.md, "The recorder beside the tools").
    middleware = re.search(r"mcap_logger.*scheduling: the middleware's threads SCHED_FIFO 1 "
                           r'\((\d+) of (\d+) threads\)', result.stdout)
    assert middleware and 3 <= int(middleware[1]) < int(middleware[2]), result.stdout[-3000:]
    analysis = analyze(bag)
    errors = [loop.max_error_mm for loop in analysis.table.loops]
    assert len(errors) == 3, result.stdout
    # A stall of the VM (docs/performance.md, issue 18) must fail the run and be named; a run
    # that passed tracked, and its controller was stopped before its watchdog found the
    # simulator gone (no stale input).
    tracked = check_realtime_verdict(result.returncode, result.stdout, errors,
                                     REALTIME_BOUND_MM)
    base = analysis.timing.time_base
    if tracked:
        assert base.wall_clock and base.problem() == '', base
        # The last state was stamped with the instant it describes: the recorder, on the
        # wall clock, got it within 20 ms of that instant.
        assert 0 <= base.end_lag_us <= 20_000, base
        assert abs(base.sim_wall_ratio - 1.0) <= 1e-3
    reader = BagReader(bag)
    states, commands = reader.series(['/joint_states', '/motor_commands']).values()
    assert np.all(states.stamp_ns % 1_000_000 == 0)  # the sample grid of the wall clock
    statuses = [message for _, message in reader.decoded(['/diagnostics'])]
    controller = [s for array in statuses for s in array.status if 'control loop' in s.name]
    assert controller, 'the controller publishes its statistics on /diagnostics'
    keys = {kv.key for kv in controller[-1].values}
    assert {'cycles', 'compute_mean_us', 'period_max_us', 'late', 'missed', 'scheduling',
            'setpoints_exact', 'setpoints_extrapolated'} <= keys
    simulator = [s for array in statuses for s in array.status if 'simulation' in s.name]
    values = {kv.key: kv.value for kv in simulator[-1].values}
    assert {'late_commands', 'held_periods', 'skipped_samples', 'sim_wall_ratio'} <= set(values)


def test_analyze_gives_the_table_of_the_live_loop(five_loops):
    bag, _ = five_loops
    table = analyze(bag).table
    run, period = oracle(0)
    expected = [e * 1e3 for e in run.max_error_per_loop(period)]
    assert [loop.max_error_mm for loop in table.loops] == pytest.approx(expected, rel=1e-9)


def test_bag_reads_back_with_rosbags_and_mcap_ros2(five_loops):
    from mcap_ros2.reader import read_ros2_messages
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    bag, _ = five_loops
    ours = BagReader(bag)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        first = {}
        for connection, _, raw in reader.messages():
            if connection.topic not in first:
                first[connection.topic] = reader.deserialize(raw, connection.msgtype)
    assert counts == {name: info.count for name, info in ours.topics.items()}
    assert types == {name: info.type_name for name, info in ours.topics.items()}
    decoded = {}
    for mcap_file in sorted(bag.glob('*.mcap')):
        for item in read_ros2_messages(str(mcap_file)):
            decoded.setdefault(item.channel.topic, item.ros_msg)
    assert set(decoded) == set(counts)
    state_a, state_b = first['/joint_states'], decoded['/joint_states']
    assert list(state_a.position) == list(state_b.position)
    assert list(state_a.name) == list(state_b.name) == ['joint1', 'joint2', 'joint3']
    assert first['/tip/reference'].point.x == decoded['/tip/reference'].point.x
    assert first['/trajectory/omega0'].data == pytest.approx(1.297046785, rel=1e-9)


def flushed_states(bag):
    """Return the /joint_states in the closed chunks of a bag being recorded (0 before any)."""
    import warnings
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')
            topic = BagReader(bag).topics.get('/joint_states')
    except Exception:  # noqa: B902 - not created yet, or no complete chunk yet
        return 0
    return topic.count if topic is not None else 0


def test_sigkill_of_the_logger_leaves_a_readable_bag(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    from support.ros import domain_id, ros_env, stop, wait_for_line
    bag = tmp_path / 'killed'
    domain = domain_id()
    run = subprocess.Popen(
        [sys.executable, '-m', 'resonant_ctrl.cli.main', 'run', '--loops', '0', '--bag', str(bag),
         '--domain-id', str(domain)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, cwd=ROOT, env=ros_env(domain), start_new_session=True)
    try:
        wait_for_line(run, 'graph ready', timeout=60)
        # Until closed chunks hold more than 1000 states (an event, not a time: how fast the
        # graph runs is the machine's load).
        deadline = time.monotonic() + 120
        while flushed_states(bag) <= 1000:
            assert time.monotonic() < deadline and run.poll() is None, run.poll()
            time.sleep(0.1)
        children = subprocess.run(['pgrep', '-P', str(run.pid)], capture_output=True,
                                  text=True).stdout.split()
        loggers = [pid for pid in children
                   if b'mcap_logger' in Path(f'/proc/{pid}/cmdline').read_bytes()]
        assert len(loggers) == 1, children
        os.kill(int(loggers[0]), signal.SIGKILL)
        lines = wait_for_line(run, 'FAILED: mcap_logger', timeout=30)
        assert lines
    finally:
        code = stop(run, signal.SIGINT, timeout=60)
    assert code != 0
    reader = BagReader(bag)
    assert reader.truncated
    assert reader.topics['/joint_states'].count > 1000
    result = resonant_ctrl('analyze', bag, '--no-plots', check=False)
    assert result.returncode == 0, result.stderr
    assert 'the bag was not closed' in result.stdout + result.stderr
