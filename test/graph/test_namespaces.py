"""
Two complete graphs side by side in one ROS domain, under /arm1 and /arm2.

Each ``resonant-ctrl run --namespace`` records its own bag; in lockstep each keeps its own
simulated clock (``/arm1/clock``) and its Table 1 equals a single run's (the closed-loop
oracle, which the single graph equals bit for bit: test_graph.py), in realtime each keeps the
wall clock.
"""

import subprocess
import sys

import pytest
from resonant_ctrl.analysis.report import analyze
from resonant_ctrl.bag.reader import BagReader
from resonant_ctrl.study import simulate_config
from support import ROOT
from support.ros import domain_id, ros_env
from support.verdict import check_realtime_verdict

pytestmark = pytest.mark.graph

ARMS = ('arm1', 'arm2')
#: The test's own bound on loop 2, 14x the lockstep figure (0.00714 mm at 1 kHz and at 500 Hz).
REALTIME_BOUND_MM = 0.1


def run_side_by_side(tmp_path, *args, check=True):
    """
    Start one ``resonant-ctrl run`` per arm at once in one domain.

    Return the bags, the outputs and the exit codes; with ``check`` every run must exit 0.
    """
    domain = domain_id()
    runs = {}
    for arm in ARMS:
        command = [sys.executable, '-m', 'resonant_ctrl.cli.main', 'run', '--namespace', arm,
                   '--bag', str(tmp_path / arm), '--no-analysis', *map(str, args)]
        runs[arm] = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, cwd=ROOT, env=ros_env(domain))
    outputs = {}
    for arm, process in runs.items():
        try:
            outputs[arm] = process.communicate(timeout=420)[0]
        finally:
            process.kill()
    codes = {arm: process.returncode for arm, process in runs.items()}
    if check:
        for arm, code in codes.items():
            assert code == 0, f'{arm}:\n{outputs[arm][-4000:]}'
    return {arm: tmp_path / arm for arm in ARMS}, outputs, codes


def test_two_lockstep_graphs_keep_their_own_clock_and_table(tmp_path):
    loops = 2
    bags, outputs, _ = run_side_by_side(tmp_path, '--mode', 'lockstep', '--loops', loops)
    oracle, period = simulate_config(ROOT / 'config' / 'tracking.yaml', loops)
    expected = oracle.max_error_per_loop(period)
    steps = len(oracle.time)
    for arm, bag in bags.items():
        assert f'namespace /{arm}' in outputs[arm]
        reader = BagReader(bag)
        other = 'arm2' if arm == 'arm1' else 'arm1'
        assert all(topic.startswith(f'/{arm}/') for topic in reader.topics), reader.topics
        assert not any(other in topic for topic in reader.topics)
        assert reader.topics[f'/{arm}/joint_states'].count == steps
        assert reader.topics[f'/{arm}/clock'].count == -(-steps // 10)  # its own clock only
        table = analyze(bag).table
        errors = [loop.max_error_mm * 1e-3 for loop in table.loops]
        assert errors == pytest.approx(expected, rel=1e-9, abs=1e-15), arm
        # Diagnostics carry the namespace.
        statuses = {status.name for _, array in reader.decoded([f'/{arm}/diagnostics'])
                    for status in array.status}
        assert f'{arm}/controller: control loop' in statuses, statuses


def test_two_realtime_graphs_keep_the_wall_clock(tmp_path):
    # At 1 kHz one realtime graph takes about 1.2 cores (docs/performance.md): two of them are
    # more than a 2-core machine has, so each runs at 500 Hz here (bench/namespaces.py measures
    # the pair at 1 kHz).
    # Two graphs of FIFO threads on 2 cores can stall each other; a run that did not keep the
    # wall clock or did not track must fail and say why (support/verdict.py), and either way
    # each bag holds its own arm's topics only.
    bags, outputs, codes = run_side_by_side(tmp_path, '--mode', 'realtime', '--loops', 2,
                                            '-p', 'ts:=0.002', '-p', 'trajectory:rate:=500.0',
                                            check=False)
    for arm, bag in bags.items():
        topics = BagReader(bag).topics
        assert topics and all(topic.startswith(f'/{arm}/') for topic in topics), (arm, topics)
        errors = [loop.max_error_mm for loop in analyze(bag).table.loops]
        if check_realtime_verdict(codes[arm], outputs[arm], errors, REALTIME_BOUND_MM):
            assert f'namespace /{arm}' in outputs[arm]
