"""
``run --experiment`` then ``resonant-ctrl identify`` on the bag: the motors the run was made with.

A two-loop lockstep run of the graph (the linear plant, the paper's motors, a 65536 counts/rev
encoder) with the PRBS experiment, recorded. The graph applies the excitation as the
closed-loop oracle does, command for command. ``identify`` pairs the commands and states by
stamp and fits each joint: K and T equal the run's to 0.1 % and lie in their intervals, the
design's Ms is the run's; ``--write`` gives the run's configuration with the identified values
as the controller's model (``jointN.design_K``, ``design_T``), which ``design --config``
takes.
"""

import json

import numpy as np
import pytest
from resonant_ctrl.bag.reader import BagReader
from resonant_ctrl.config import load_params_file
from resonant_ctrl.config.record import recorded_run_config, RUN_CONFIG_RECORD
from resonant_ctrl.study import simulate_run
from support.ros import resonant_ctrl

pytestmark = pytest.mark.graph

TRUTH = {'K': 22.515, 'T': 0.0056409}


def test_an_experiment_run_identifies_the_motors_through_the_encoder(tmp_path):
    bag = tmp_path / 'experiment'
    run = resonant_ctrl('run', '--loops', 2, '--experiment', 'prbs', '--bag', bag,
                        '--no-analysis', '-p', 'motor_sim:encoder_counts_per_rev:=65536')
    assert 'the bag holds every step of the run' in run.stdout
    reader = BagReader(bag)
    config = recorded_run_config(reader.metadata_records()[RUN_CONFIG_RECORD])
    commands = reader.series(['/motor_commands'])['/motor_commands'].values['effort']
    oracle = simulate_run(config, 2).voltages
    assert np.allclose(commands, oracle[:len(commands)], rtol=0, atol=1e-9)
    # The excitation reached the controller (a params file that lost `experiment` would
    # give a tracking run, equal to its oracle all the same): ±1 V on top of the tracking.
    assert config.excitation is not None and config.excitation.name == 'prbs'
    tracking = simulate_run(config.with_overrides(
        {'controller': {'experiment.kind': 'none'}}, 'the same run, tracking'), 2).voltages
    difference = np.abs(commands - tracking[:len(commands)])
    assert float(np.max(difference)) > 0.5

    written = tmp_path / 'identified.yaml'
    found = json.loads(resonant_ctrl('identify', bag, '--json', '--write', written).stdout)
    assert found['mode'] == 'lockstep' and found['samples'] > 9000
    for joint, data in found['joints'].items():
        for name, truth in TRUTH.items():
            estimate = data['estimates'][name]
            assert estimate['value'] == pytest.approx(truth, rel=1e-3), (joint, name)
            assert estimate['low'] <= truth <= estimate['high'], (joint, name)
        friction = data['estimates']['friction_voltage']
        assert friction['low'] <= 0.0 <= friction['high']
        assert data['design']['Ms'] == pytest.approx(1.3602, abs=1e-3)
    controller = load_params_file(written)['/**/controller']['ros__parameters']
    assert controller['joint2']['design_K'] == pytest.approx(TRUTH['K'], rel=1e-3)
    assert controller['experiment']['kind'] == 'none'
    design = resonant_ctrl('design', '--config', written, '--joint', 'joint2')
    assert 'G(s) = 22.51' in design.stdout
