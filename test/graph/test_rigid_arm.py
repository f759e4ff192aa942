"""
The real node graph with ``motor_sim`` on the rigid arm in MuJoCo (``dynamics: mujoco``).

Two two-loop lockstep runs with recording: every step recorded, the load torque on each motor
recorded with every state, both runs bit-identical, and the recorded states, commands and load
torques equal to the closed-loop simulation of the same configuration (the oracle); the
analysis of the bag has the harmonics of ω0 of the load torque and the joint error over loop 2,
those of the oracle.
"""

import numpy as np
import pytest
from resonant_ctrl.analysis.report import analyze, render_markdown
from resonant_ctrl.analysis.spectrum import steady_spectrum
from resonant_ctrl.bag.reader import BagReader
from resonant_ctrl.study import simulate_config
from support import ROOT
from support.ros import resonant_ctrl
from support.verdict import check_realtime_verdict

pytestmark = pytest.mark.graph

OVERRIDE = 'motor_sim:dynamics:=mujoco'
LOOPS = 2
TOPICS = ['/joint_states', '/motor_commands', '/motor_sim/load_torque']


def record(bag):
    resonant_ctrl('run', '--mode', 'lockstep', '--loops', LOOPS, '--bag', bag, '--no-analysis',
                  '-p', OVERRIDE)
    reader = BagReader(bag)
    series = reader.series(TOPICS)
    return reader, series


def test_lockstep_graph_on_the_rigid_arm_is_deterministic_and_the_oracle(tmp_path):
    runs = [record(tmp_path / name) for name in ('first', 'second')]
    oracle, _ = simulate_config(ROOT / 'config' / 'tracking.yaml', LOOPS,
                                overrides={'motor_sim': {'dynamics': 'mujoco'}})
    steps = len(oracle.time)
    for reader, series in runs:
        for topic in TOPICS:
            assert reader.topics[topic].count == steps, topic
        states = series['/joint_states']
        assert np.array_equal(series['/motor_sim/load_torque'].stamp_ns, states.stamp_ns)
        # The tolerances of test_graph.py's oracle check (measured: equal).
        assert np.max(np.abs(states.values['position'] - oracle.positions)) < 1e-12
        assert np.max(np.abs(series['/motor_commands'].values['effort']
                             - oracle.voltages)) < 1e-9
        assert np.max(np.abs(series['/motor_sim/load_torque'].values['effort']
                             - oracle.load_torques)) < 1e-12
    # Gravity on joints 2 and 3 loads their motors (mN m at the shaft, through the gears).
    loads = runs[0][1]['/motor_sim/load_torque'].values['effort']
    assert np.all(np.abs(loads[1:, 1:]).max(axis=0) > 5e-3)
    for topic in TOPICS:
        for name in ('position', 'effort'):
            first, second = (series[topic].values.get(name) for _, series in runs)
            if first is not None:
                assert np.array_equal(first, second), (topic, name)

    # The analysis: the spectrum over loop 2, the oracle's (the same samples), gravity's
    # constant on motors 2 and 3 (8.3 and 10.3 mN m, docs/design.md §10).
    analysis = analyze(runs[0][0].path)
    assert analysis.spectrum is not None
    (spectrum,) = analysis.spectrum
    assert spectrum.segment == 1 and spectrum.loops == (2,)
    period = analysis.table.period_s
    expected = steady_spectrum(1, 2 * np.pi / period, [(2, period, 2 * period)],
                               ('joint1', 'joint2', 'joint3'), oracle.time - oracle.time[0],
                               oracle.load_torques, oracle.time - oracle.time[0],
                               oracle.positions - oracle.setpoints)
    assert expected is not None
    np.testing.assert_allclose(spectrum.load_torque_nm, expected.load_torque_nm, atol=1e-9)
    np.testing.assert_allclose(spectrum.joint_error_rad, expected.joint_error_rad, atol=1e-9)
    assert np.all((spectrum.load_torque_nm[0, 1:] > 5e-3)
                  & (spectrum.load_torque_nm[0, 1:] < 15e-3))
    assert [h.harmonic for h in spectrum.limiting] == [h.harmonic for h in expected.limiting]
    for limit in spectrum.limiting:
        assert 0 < limit.share <= limit.captured <= 1 + 1e-9
    assert '## Harmonics of ω0: load torque and joint error' in render_markdown(analysis)


def test_realtime_on_the_rigid_arm_tracks_as_its_model(tmp_path):
    """Realtime with MuJoCo: the arm is held until the loop closes, then tracks as modelled."""
    bag = tmp_path / 'realtime'
    result = resonant_ctrl('run', '--mode', 'realtime', '--loops', 2, '--bag', bag,
                           '--no-analysis', '-p', 'motor_sim:dynamics:=mujoco', timeout=300,
                           check=False)
    # Exit 0 includes the run's own checks: the time base, and each loop within 10 times the
    # closed loop of the configuration (the rigid arm's) with the recorded answer delay; a
    # stall of the VM must fail the run and be named (support/verdict.py).
    table = analyze(bag).table
    errors = [loop.max_error_mm for loop in table.loops]
    if check_realtime_verdict(result.returncode, result.stdout, errors, float('inf')):
        assert table.loops[0].max_error_mm < 3.0, table.loops  # not the 25 mm of a fallen arm
    # One load torque with every state; a recorder starved beside the FIFO graph loses
    # best-effort messages of both alike (its 'lost in transport'), so they are compared.
    topics = BagReader(bag).topics
    assert topics['/motor_sim/load_torque'].count >= 0.5 * topics['/joint_states'].count > 0
