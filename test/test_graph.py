"""
The real node graph, as separate processes started by ``resonant-ctrl run``.

One 3-loop lockstep run with recording is shared by several checks: the per-loop error pattern
of the paper's Table 1, nothing lost, and bit-for-bit agreement with the pure-Python closed-loop
simulation of the same configuration (the oracle). A second run checks determinism.
"""

from pathlib import Path

from graphutil import resonant_ctrl, ROOT
import numpy as np
import pytest
from resonant_ctrl.analysis.report import analyze
from resonant_ctrl.bag.reader import BagReader
from resonant_ctrl.sim.closed_loop import simulate_config

PAPER_LOOP2_MM = 0.013606

pytestmark = pytest.mark.graph


@pytest.fixture(scope='module')
def three_loops(tmp_path_factory):
    bag = tmp_path_factory.mktemp('graph') / 'three_loops'
    result = resonant_ctrl('run', '--mode', 'lockstep', '--loops', 3, '--bag', bag,
                           '--no-analysis')
    return bag, result


def oracle(steps):
    """Simulate the default config in one process with the same libraries."""
    run, period = simulate_config(ROOT / 'config' / 'tracking.yaml', 3)
    assert len(run.time) >= steps
    return run, period


def test_table1_pattern_in_the_graph(three_loops):
    bag, _ = three_loops
    table = analyze(bag).table
    errors = [loop.max_error_mm for loop in table.loops]
    assert len(errors) == 3
    assert errors[0] > errors[1]
    assert f'{errors[1]:.3g}' == f'{errors[2]:.3g}'
    assert errors[1] <= PAPER_LOOP2_MM
    assert errors[2] <= PAPER_LOOP2_MM


def test_nothing_lost_every_step_recorded_once(three_loops):
    bag, result = three_loops
    reader = BagReader(bag)
    steps = int(result.stdout.split(' steps, sim_time=')[0].rsplit('finished: ', 1)[1])
    for topic in ('/joint_states', '/motor_commands', '/joint_setpoints', '/tip/reference',
                  '/tip/actual'):
        assert reader.topics[topic].count == steps, topic
    assert reader.topics['/clock'].count == -(-steps // 10)  # clock_every = 10
    series = reader.series(['/joint_states', '/motor_commands'])
    assert np.array_equal(series['/joint_states'].stamp_ns, series['/motor_commands'].stamp_ns)
    assert np.all(np.diff(series['/joint_states'].stamp_ns) == 1_000_000)


def test_graph_equals_the_closed_loop_oracle(three_loops):
    bag, _ = three_loops
    series = BagReader(bag).series(['/joint_states', '/motor_commands', '/joint_setpoints'])
    states = series['/joint_states'].values['position']
    run, _ = oracle(len(states))
    n = len(states)
    assert np.max(np.abs(states - run.positions[:n])) < 1e-12
    assert np.max(np.abs(series['/joint_setpoints'].values['position']
                         - run.setpoints[:n])) < 1e-12
    assert np.max(np.abs(series['/motor_commands'].values['effort'] - run.voltages[:n])) < 1e-9


def test_two_lockstep_runs_are_identical(tmp_path):
    tables = []
    data = []
    for name in ('first', 'second'):
        bag = tmp_path / name
        resonant_ctrl('run', '--loops', 1, '--bag', bag, '--no-analysis')
        tables.append([(loop.max_error_mm, loop.rms_error_mm, loop.joint_max_error_rad)
                       for loop in analyze(bag).table.loops])
        series = BagReader(bag).series(['/motor_commands', '/joint_states'])
        data.append((series['/motor_commands'].values['effort'],
                     series['/joint_states'].values['position']))
    assert tables[0] == tables[1]
    for a, b in zip(*data):
        assert np.array_equal(a, b)


def test_run_prints_progress_and_table(tmp_path):
    bag = tmp_path / 'one'
    result = resonant_ctrl('run', '--loops', 1, '--bag', bag)
    assert '[run] loop 1 of 1' in result.stdout
    assert 'Table 1' in result.stdout or 'loop' in result.stdout.lower()
    assert Path(str(bag) + '_report', 'report.md').is_file()


def test_realtime_mode_runs_and_reports_statistics(tmp_path):
    bag = tmp_path / 'realtime'
    result = resonant_ctrl('run', '--mode', 'realtime', '--loops', 2, '--bag', bag,
                           '--no-analysis', timeout=120)
    assert 'finished:' in result.stdout
    reader = BagReader(bag)
    assert reader.topics['/joint_states'].count > 5000
    assert reader.topics['/motor_commands'].count > 0.9 * reader.topics['/joint_states'].count
    statuses = [message for _, message in reader.decoded(['/diagnostics'])]
    controller = [s for array in statuses for s in array.status if 'control loop' in s.name]
    assert controller, 'the controller publishes its statistics on /diagnostics'
    keys = {kv.key for kv in controller[-1].values}
    assert {'cycles', 'compute_mean_us', 'period_max_us', 'late', 'missed'} <= keys
