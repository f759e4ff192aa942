"""``resonant-ctrl simulate --harmonics`` as a user runs it (the bank: test/unit/controller/)."""

import json
import os
import subprocess
import sys

import pytest
from support import ROOT


def simulate(*args):
    return subprocess.run([sys.executable, '-m', 'resonant_ctrl.cli.main', 'simulate', *args],
                          capture_output=True, text=True, cwd=ROOT, timeout=120,
                          env=dict(os.environ, MPLBACKEND='Agg'))


@pytest.fixture(scope='module')
def two_loops():
    """Return the loop errors of ``simulate --loops 2 --harmonics H --json`` (one run per H)."""
    runs = {}

    def errors(harmonics):
        if harmonics not in runs:
            result = simulate('--loops', '2', '--harmonics', harmonics, '--json')
            assert result.returncode == 0, result.stderr
            runs[harmonics] = json.loads(result.stdout)['max_error_mm']
        return runs[harmonics]
    return errors


def test_simulate_cli_second_harmonic_reduces_the_periodic_error(two_loops):
    errors = {harmonics: two_loops(harmonics) for harmonics in ('1', '2')}
    assert len(errors['1']) == len(errors['2']) == 2
    assert 0.0 < errors['2'][1] < errors['1'][1]
    result = simulate('--loops', '1', '--harmonics', '6')
    assert result.returncode == 2
    assert 'harmonics = 6 is invalid: must be an integer >= 1 and <= 5' in result.stderr


def test_simulate_cli_three_to_five_harmonics_keep_reducing_the_periodic_error(two_loops):
    errors = {harmonics: two_loops(harmonics)[1] for harmonics in ('2', '3', '5')}
    # Measured 6.9e-5, 1.3e-6 and 1.9e-9 mm (docs/design.md, section 6).
    assert 0.0 < errors['5'] < errors['3'] / 100 < errors['2'] / 2000
