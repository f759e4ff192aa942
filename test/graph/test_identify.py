"""
``resonant-ctrl identify`` on the bag of a real lockstep run: the motors the run was made with.

A one-loop run of the graph (the linear plant, the paper's motors), recorded; ``identify`` pairs
its commands and states by stamp and fits each joint: K and T equal the run's to 1e-6, the
friction is zero within its interval; ``--write`` gives the run's configuration with those
values, which ``design --config`` takes; ``--json`` carries the same.
"""

import json

import pytest
from resonant_ctrl.config import default_config, load_params_file
from support.ros import resonant_ctrl

pytestmark = pytest.mark.graph


def test_identify_recovers_the_motors_of_a_recorded_run(tmp_path):
    bag = tmp_path / 'run'
    resonant_ctrl('run', '--loops', 1, '--bag', bag, '--no-analysis')
    written = tmp_path / 'identified.yaml'
    result = resonant_ctrl('identify', bag, '--json', '--write', written)
    found = json.loads(result.stdout)
    assert found['mode'] == 'lockstep' and found['samples'] > 4000
    shared = load_params_file(default_config()).get('/**', {}).get('ros__parameters', {})
    for joint, data in found['joints'].items():
        estimates = data['estimates']
        for name in ('K', 'T'):
            truth = shared.get(f'{joint}.{name}', {'K': 22.515, 'T': 0.0056409}[name])
            assert estimates[name]['value'] == pytest.approx(truth, rel=1e-6), (joint, name)
            assert estimates[name]['low'] <= truth <= estimates[name]['high']
        friction = estimates['friction_voltage']
        assert friction['low'] <= 0.0 <= friction['high'] and abs(friction['value']) < 1e-6
        assert data['design']['Ms'] == pytest.approx(1.3602, abs=1e-3)
    document = load_params_file(written)
    assert document['/**/controller']['ros__parameters']['joint2']['design_K'] == pytest.approx(
        22.515, rel=1e-6)
    design = resonant_ctrl('design', '--config', written, '--joint', 'joint2')
    assert 'G(s) = 22.515 / (s (0.0056409 s + 1))' in design.stdout


def test_an_experiment_run_identifies_the_motors_through_the_encoder(tmp_path):
    """``run --experiment prbs`` (65536 counts/rev) then ``identify``: K and T to 0.1 %."""
    import numpy as np
    from resonant_ctrl.bag.reader import BagReader
    from resonant_ctrl.config.record import recorded_run_config, RUN_CONFIG_RECORD
    from resonant_ctrl.study import simulate_run

    bag = tmp_path / 'experiment'
    run = resonant_ctrl('run', '--loops', 2, '--experiment', 'prbs', '--bag', bag,
                        '--no-analysis', '-p', 'motor_sim:encoder_counts_per_rev:=65536')
    assert 'the bag holds every step of the run' in run.stdout
    # The graph applied the excitation as the closed-loop oracle does, cycle for cycle.
    reader = BagReader(bag)
    config = recorded_run_config(reader.metadata_records()[RUN_CONFIG_RECORD])
    commands = reader.series(['/motor_commands'])['/motor_commands'].values['effort']
    oracle = simulate_run(config, 2).voltages
    assert np.allclose(commands, oracle[:len(commands)], rtol=0, atol=1e-9)
    found = json.loads(resonant_ctrl('identify', bag, '--json').stdout)
    for joint, data in found['joints'].items():
        for name, truth in (('K', 22.515), ('T', 0.0056409)):
            assert data['estimates'][name]['value'] == pytest.approx(truth, rel=1e-3), joint
            assert data['estimates'][name]['low'] <= truth <= data['estimates'][name]['high']
