"""
``resonant-ctrl tune`` in parallel: local worker processes and a real local Dask cluster.

The same grid serial (in this process), on 2 local worker processes and on a Dask cluster of 2
worker processes started here: the same candidates, float for float, in the same order; the
command as a user runs it (a subprocess) with ``--jobs`` and ``--scheduler``. No ROS: this
tier because these tests start processes (``test/unit`` starts none).
"""

import json
import os
import subprocess
import sys

import distributed
import pytest
from resonant_ctrl.config import default_config
from resonant_ctrl.study.tuning import sweep
from support import ROOT

GRID = {'factors': (3.0, 10.0), 'harmonics': (1, 2), 'loops': 2}
#: Seconds to start the cluster and for each call: generous, the machine may be busy.
TIMEOUT = 300


@pytest.fixture(scope='module')
def serial():
    return sweep(default_config(), **GRID, jobs=1)


@pytest.fixture(scope='module')
def cluster():
    # The dashboard on a free port: never the default 8787 another run may hold.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=':0',
                                  timeout=TIMEOUT) as local:
        yield local


def tune(*args):
    return subprocess.run(
        [sys.executable, '-m', 'resonant_ctrl.cli.main', 'tune', '--factors', '3', '10',
         '--loops', '2', '--json', *args], capture_output=True, text=True, cwd=ROOT,
        timeout=TIMEOUT)


def test_local_processes_give_the_serial_candidates(serial):
    calls = []
    parallel = sweep(default_config(), **GRID, jobs=2,
                     progress=lambda done, total: calls.append((done, total)))
    # Dataclass equality: every float equal, not approximately; and the same order.
    assert parallel == serial
    assert [(c.harmonics, c.lambda_factor) for c in parallel] == [
        (1, 3.0), (1, 10.0), (2, 3.0), (2, 10.0)]
    assert calls == [(0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]
    # More jobs than candidates: one worker per candidate, the same result.
    assert sweep(default_config(), factors=(10.0,), harmonics=(2,), loops=2, jobs=8) == [
        c for c in serial if (c.harmonics, c.lambda_factor) == (2, 10.0)]


def test_a_local_dask_cluster_gives_the_serial_candidates(serial, cluster):
    calls = []
    remote = sweep(default_config(), **GRID, scheduler=cluster.scheduler_address,
                   progress=lambda done, total: calls.append((done, total)), timeout=TIMEOUT)
    assert remote == serial
    assert calls == [(0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]


def test_the_command_on_local_processes_and_on_the_cluster(serial, cluster):
    expected = json.loads(json.dumps([c.to_dict() for c in serial]))  # tuples as lists
    local = tune('--jobs', '2', '--progress')
    assert local.returncode == 0, local.stderr
    data = json.loads(local.stdout)
    # JSON floats are written as repr: they read back exactly.
    assert data['candidates'] == expected
    assert [c['max_error_mm'] for c in data['candidates']] == [
        list(c.max_error_mm) for c in serial]
    assert data['ran_on']['jobs'] == 2 and data['ran_on']['scheduler'] is None
    # (text mode reads the bar's carriage returns as line ends)
    assert local.stderr.splitlines()[-1].startswith('tune [##############################] 4/4')
    remote = tune('--scheduler', cluster.scheduler_address, '--scheduler-timeout', str(TIMEOUT))
    assert remote.returncode == 0, remote.stderr
    data = json.loads(remote.stdout)
    assert data['candidates'] == expected
    assert data['ran_on'] == {'jobs': None, 'scheduler': cluster.scheduler_address,
                              'seconds': data['ran_on']['seconds']}
    assert remote.stderr == ''  # no bar: stderr is a pipe here
    # The default: every core.
    default = tune()
    assert default.returncode == 0, default.stderr
    assert json.loads(default.stdout)['ran_on']['jobs'] == min(os.cpu_count(), 4)


def test_a_scheduler_without_workers_is_named():
    with distributed.LocalCluster(n_workers=0, processes=True, host='127.0.0.1',
                                  dashboard_address=':0', timeout=TIMEOUT) as empty:
        address = empty.scheduler_address
        with pytest.raises(ValueError, match=f'the Dask scheduler at {address} has no worker '
                                             rf'after 1 s; start one: dask worker {address}'):
            sweep(default_config(), (10.0,), (1,), loops=2, scheduler=address, timeout=1)
