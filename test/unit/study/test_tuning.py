"""
Tests of the λ / harmonics tuning by closed-loop simulation (no ROS).

The sweeps here run in this process (``jobs=1``, ``--jobs 1``): the unit tier starts no
process. The parallel sweeps (local worker processes, a local Dask cluster) against these are
``test/ros/test_tune_parallel.py``.
"""

import json
import pickle
import socket

import pytest
from resonant_ctrl.cli.main import main
from resonant_ctrl.config import default_config
from resonant_ctrl.config import load_run_config, parse_overrides
from resonant_ctrl.study.tuning import best, check_scheduler_address, evaluate, sweep


@pytest.fixture(scope='module')
def progress_calls():
    return []


@pytest.fixture(scope='module')
def candidates(progress_calls):
    # The factors unsorted and repeated: the sweep sorts and deduplicates them.
    return sweep(default_config(), factors=(10.0, 3.0, 3.0), harmonics=(1, 2), loops=2, jobs=1,
                 progress=lambda done, total: progress_calls.append((done, total)))


def test_the_sweep_shows_the_trade_off(candidates):
    by = {(c.harmonics, c.lambda_factor): c for c in candidates}
    assert len(by) == 4
    for h in (1, 2):
        fast, slow = by[(h, 3.0)], by[(h, 10.0)]
        # A faster loop tracks better but is less robust and needs more voltage at start-up.
        assert fast.steady_error_mm < slow.steady_error_mm
        assert fast.ms > slow.ms and fast.peak_voltage_v > slow.peak_voltage_v
    for factor in (3.0, 10.0):
        # The second resonant pair removes the 2ω0 part of the periodic error.
        assert by[(2, factor)].steady_error_mm < 0.05 * by[(1, factor)].steady_error_mm
    for c in candidates:
        assert c.steady_error_mm == max(c.max_error_mm[1:])
        assert c.feasible == (c.ms <= 2.0 and not c.saturated)


def test_best_is_the_smallest_feasible_steady_error(candidates):
    choice = best(candidates)
    assert choice is not None and choice.feasible
    assert choice.steady_error_mm == min(c.steady_error_mm for c in candidates if c.feasible)
    assert best([c for c in candidates if not c.feasible]) is None


def test_the_paper_tuning_is_reproduced(candidates):
    paper = evaluate(default_config(), 10.0, 1, loops=2)
    assert paper.ms == pytest.approx(1.3602, abs=5e-5)
    assert paper.steady_error_mm < 0.013606  # the paper's Table 1, loops 2 on
    # Alone it is what the sweep found after and before the other candidates.
    assert paper == candidates[1]


def test_tune_command(capsys):
    assert main(['tune', '--factors', '3', '10', '--loops', '2', '--json', '--jobs', '1']) == 0
    data = json.loads(capsys.readouterr().out)
    feasible = [c for c in data['candidates'] if c['feasible']]
    assert data['best'] == min(feasible, key=lambda c: c['steady_error_mm'])
    assert data['ran_on']['jobs'] == 1 and data['ran_on']['scheduler'] is None
    assert main(['tune', '--factors', '10', '--harmonics', '1', '--loops', '2',
                 '--ms-max', '1.2', '--jobs', '1']) == 1
    assert 'no tuning has Ms <= 1.2' in capsys.readouterr().out
    assert main(['tune', '--ms-max', '1.0', '--loops', '2']) == 2
    assert 'ms_max must be a finite number > 1, got 1.0' in capsys.readouterr().err
    assert main(['tune', '--factors', '0', '--loops', '2']) == 2
    assert '--factors must be > 0, got 0.0' in capsys.readouterr().err


def test_simulate_and_tune_take_overrides_as_run_does(capsys):
    from resonant_ctrl.config import parse_overrides
    from resonant_ctrl.study import simulate_config
    config = str(default_config())
    ideal, period = simulate_config(config, 2)
    coarse, _ = simulate_config(config, 2, overrides=parse_overrides(
        ['motor_sim:encoder_counts_per_rev:=1024']))
    # One count at joint 3 is 2 pi / (1024 * 140) rad: the sensor, not the controller, limits.
    assert max(coarse.max_error_per_loop(period)[1:]) > 2 * max(
        ideal.max_error_per_loop(period)[1:])
    assert main(['simulate', '--loops', '2', '-p', 'motor_sim:encoder_count:=1']) == 2
    assert "unknown parameter 'encoder_count'" in capsys.readouterr().err
    assert main(['tune', '--factors', '10', '--harmonics', '1', '--loops', '2', '--jobs', '1',
                 '-p', 'motor_sim:noise_std:=-1']) == 2
    assert 'noise_std' in capsys.readouterr().err


def test_a_run_configuration_pickles_as_an_equal_one():
    # What the parallel sweeps send to their workers: the tuned configuration, -p included.
    config = load_run_config(default_config(), parse_overrides(
        ['motor_sim:encoder_counts_per_rev:=4096', 'controller:harmonics:=2']))
    copy = pickle.loads(pickle.dumps(config))
    assert copy == config and copy.layers == config.layers
    assert copy.simulator.encoder_counts_per_rev == 4096 and copy.controller.harmonics == 2


def test_progress_is_reported_per_candidate_and_the_bar_drawn(candidates, progress_calls,
                                                              capsys):
    # The fixture's factors (10, 3, 3) sorted and deduplicated, by harmonics then factor.
    assert [(c.harmonics, c.lambda_factor) for c in candidates] == [
        (1, 3.0), (1, 10.0), (2, 3.0), (2, 10.0)]
    assert progress_calls == [(0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]
    assert main(['tune', '--factors', '3', '10', '--harmonics', '1', '--loops', '2',
                 '--jobs', '1', '--progress']) == 0
    captured = capsys.readouterr()
    bar = captured.err.split('\r')
    assert bar[1].startswith('tune [..............................] 0/2 tunings')
    assert bar[-1].startswith('tune [##############################] 2/2 tunings')
    assert captured.err.endswith('\n') and '\r' not in captured.out
    assert '(2 tunings on this process in ' in captured.out
    # Off by default when stderr is not a terminal (as here), and with --no-progress.
    assert main(['tune', '--factors', '10', '--harmonics', '1', '--loops', '2',
                 '--jobs', '1']) == 0
    assert main(['tune', '--factors', '10', '--harmonics', '1', '--loops', '2',
                 '--jobs', '1', '--no-progress', '--json']) == 0
    assert capsys.readouterr().err == ''


@pytest.mark.parametrize('jobs', [0, -2, 1.5, True])
def test_jobs_must_be_a_whole_number_of_one_or_more(jobs):
    with pytest.raises(ValueError, match=r'jobs must be an integer >= 1 \(1 = one after the '
                                         rf'other, in this process\), got {jobs!r}'):
        sweep(default_config(), (10.0,), (1,), loops=2, jobs=jobs)


def test_bad_parallel_settings_are_refused_by_the_command(capsys):
    tune = ['tune', '--factors', '10', '--harmonics', '1', '--loops', '2']
    assert main(tune + ['--jobs', '0']) == 2
    assert ('--jobs must be >= 1 (1 = one after the other, in this process), got 0'
            in capsys.readouterr().err)
    assert main(tune + ['--jobs', '2', '--scheduler', 'tcp://127.0.0.1:8786']) == 2
    assert '--jobs and --scheduler exclude each other' in capsys.readouterr().err
    assert main(tune + ['--scheduler', 'tcp://127.0.0.1:8786', '--scheduler-timeout', '0']) == 2
    assert '--scheduler-timeout must be a number of seconds > 0, got 0' in capsys.readouterr().err
    assert main(tune + ['--scheduler', 'http://127.0.0.1:8786']) == 2
    err = capsys.readouterr().err
    assert "unknown scheme 'http'" in err and 'tcp://, tls://' in err
    with pytest.raises(ValueError, match='jobs and scheduler exclude each other'):
        sweep(default_config(), (10.0,), (1,), loops=2, jobs=2, scheduler='tcp://h:8786')
    with pytest.raises(ValueError, match='timeout must be a finite number of seconds > 0'):
        sweep(default_config(), (10.0,), (1,), loops=2, scheduler='tcp://h:8786', timeout=-1)


@pytest.mark.parametrize('address, scheme, location', [
    ('tcp://10.0.0.5:8786', 'tcp', '10.0.0.5:8786'), ('cluster:8786', 'tcp', 'cluster:8786'),
    ('tls://[::1]:8786', 'tls', '[::1]:8786'), ('inproc://10.0.0.5/1/2', 'inproc', '10.0.0.5/1/2'),
])
def test_scheduler_addresses_are_read_as_dask_reads_them(address, scheme, location):
    assert check_scheduler_address(address) == (scheme, location)


@pytest.mark.parametrize('address, why', [
    ('http://cluster:8786', "unknown scheme 'http'"),
    ('tcp://cluster', 'expected tcp://HOST:PORT with a port 1..65535'),
    ('cluster', 'expected tcp://HOST:PORT'), ('tcp://:8786', 'expected tcp://HOST:PORT'),
    ('tcp://cluster:0', 'port 1..65535'), ('tcp://cluster:http', 'port 1..65535'),
])
def test_malformed_scheduler_addresses_are_refused(address, why):
    with pytest.raises(ValueError, match=f'scheduler address {address!r}: .*'
                       + why.replace('.', r'\.').replace('(', r'\(')):
        check_scheduler_address(address)


def test_an_unreachable_scheduler_is_named_with_what_to_do():
    # A port nobody listens on: refused at once, before any Dask client is made.
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        port = probe.getsockname()[1]
    address = f'tcp://127.0.0.1:{port}'
    with pytest.raises(ValueError, match=rf'cannot reach the Dask scheduler at {address} '
                                         r'\(.*refused\); start one there \(`dask scheduler`'):
        sweep(default_config(), (10.0,), (1,), loops=2, scheduler=address)


def test_a_port_that_does_not_answer_as_a_dask_scheduler_is_refused_in_time():
    # Accepts the connection and stays silent (a dashboard port, another server): Dask's own
    # client would wait for ever for the handshake.
    with socket.socket() as server:
        server.bind(('127.0.0.1', 0))
        server.listen()
        address = f'tcp://127.0.0.1:{server.getsockname()[1]}'
        with pytest.raises(ValueError, match=rf'no Dask scheduler answers at {address} within '
                                             r'0\.5 s .*8786 by default; 8787 is its dashboard'):
            sweep(default_config(), (10.0,), (1,), loops=2, scheduler=address, timeout=0.5)
