"""
The pieces of the realtime mode with a process or a recording.

Real-time scheduling of a process (a probe subprocess each) and the time-base check of a
recorded run (a synthetic bag with rclpy's CDR). The ROS-free pieces:
``test/unit/sim/test_realtime.py``.
"""

import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest
from resonant_ctrl.analysis.report import analyze
from resonant_ctrl.cli import analyze as analyze_cli
from support import ROOT
from support.bags import ellipse_period, write_synthetic_run


# -- scheduling ----------------------------------------------------------------------------

_PROBE = """
import json, os, sys
from resonant_ctrl.scheduling import enter_realtime
status = enter_realtime(int(sys.argv[1]), lock=True, freeze_gc=True)
policy = os.sched_getscheduler(0)
print(json.dumps({'summary': status.summary(), 'refused': status.refused,
                  'fifo': policy == os.SCHED_FIFO, 'locked': status.memory_locked}))
"""


def _probe(priority, prefix=()):
    result = subprocess.run([*prefix, sys.executable, '-c', _PROBE, str(priority)],
                            capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    import json
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_priority_zero_leaves_the_scheduling_alone():
    got = _probe(0)
    assert not got['fifo'] and got['refused'] == []
    assert got['summary'].startswith('SCHED_OTHER')


@pytest.mark.skipif(not sys.platform.startswith('linux'), reason='Linux scheduling')
def test_fifo_is_granted_or_refused_with_one_clear_reason():
    got = _probe(10)
    if got['fifo']:
        assert got['summary'].startswith('SCHED_FIFO 10')
    else:
        assert len([r for r in got['refused'] if 'SCHED_FIFO' in r]) == 1
        assert 'CAP_SYS_NICE' in got['refused'][0]


@pytest.mark.skipif(os.geteuid() != 0 or not Path('/usr/bin/setpriv').exists(),
                    reason='needs root to drop CAP_SYS_NICE with setpriv')
def test_without_cap_sys_nice_the_process_falls_back_to_normal_scheduling():
    got = _probe(50, ('setpriv', '--bounding-set=-sys_nice,-ipc_lock', '--'))
    assert not got['fifo']
    assert any('SCHED_FIFO 50 refused' in r and 'CAP_SYS_NICE' in r for r in got['refused'])
    assert got['summary'].startswith('SCHED_OTHER')


# -- the time base of a recording ----------------------------------------------------------


def test_a_realtime_bag_on_the_wall_clock_passes_the_time_base_check(tmp_path):
    bag = write_synthetic_run(tmp_path / 'kept', loops=1.2, wall_stamps=True).path
    base = analyze(bag).timing.time_base
    assert base.wall_clock
    assert base.sim_wall_ratio == pytest.approx(1.0, abs=1e-4)
    assert abs(base.drift_us) < 100 and base.problem() == ''
    assert analyze_cli.main([str(bag), '--out', str(tmp_path / 'r'), '--no-plots']) == 0


def test_a_recorder_that_stalls_at_the_ends_does_not_fail_an_arm_on_the_wall_clock(tmp_path):
    # 30 ms stalls of the recorder over the first and the last states (a loaded machine):
    # the end points alone would give 1 + 0.03 / 5.8 s.
    loops = 1.2
    end = loops * ellipse_period()
    bag = write_synthetic_run(tmp_path / 'stalled', loops=loops, wall_stamps=True,
                              stalls=((0.0, 0.03), (end - 0.01, 0.04))).path
    base = analyze(bag).timing.time_base
    assert base.sim_wall_ratio == pytest.approx(1.0, abs=1e-5)
    assert base.lag_us.max > 30_000 and base.problem() == ''


def test_an_arm_that_falls_behind_the_wall_clock_fails_the_analysis(tmp_path, capsys):
    bag = write_synthetic_run(tmp_path / 'slow', loops=1.2, wall_stamps=True,
                              sim_per_wall=0.95).path
    base = analyze(bag).timing.time_base
    assert base.sim_wall_ratio == pytest.approx(0.95, abs=1e-3)
    assert 'simulated time / wall time = 0.95' in base.problem()
    assert analyze_cli.main([str(bag), '--out', str(tmp_path / 'r'), '--no-plots']) == 1
    assert 'did not keep the wall clock' in capsys.readouterr().err
    assert (tmp_path / 'r' / 'report.json').is_file()  # the report is still written


def test_lockstep_stamps_are_not_checked_against_the_wall_clock(tmp_path):
    bag = write_synthetic_run(tmp_path / 'lockstep', loops=1.2, sim_per_wall=0.5).path
    base = analyze(bag).timing.time_base
    assert not base.wall_clock and base.problem() == ''
    assert np.isnan(base.sim_wall_ratio)


# -- the tracking of a realtime run against its model ---------------------------------------


def test_a_realtime_bag_tracking_like_its_model_passes_and_one_far_worse_fails(tmp_path):
    from resonant_ctrl.config.run import load_run_config
    from resonant_ctrl.study.run_checks import check_realtime_bag
    config = load_run_config(ROOT / 'config' / 'tracking.yaml')
    fine = write_synthetic_run(tmp_path / 'fine', loops=2.2, wall_stamps=True).path
    check = check_realtime_bag(fine, config)
    assert check.passed
    assert any('realtime tracking within its model: loop 1' in line for line in check.lines)
    # 30 times the error: loop 1 (0.54 mm of transient) becomes 16 mm, as a saturating loop.
    bad = write_synthetic_run(tmp_path / 'bad', loops=2.2, wall_stamps=True,
                              error_scale=30.0).path
    check = check_realtime_bag(bad, config)
    assert not check.passed
    assert check.lines[-1].startswith(
        '[run] FAILED: the realtime loop did not track as its configuration does: loop 1'), \
        check.lines
