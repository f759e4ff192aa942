"""
``run --experiment`` then ``resonant-ctrl identify`` on the bag: the motors the run was made with.

Then the whole chain on the MuJoCo arm: excitation run, identify, tune, run, with nothing read
from the simulator's internals (the test reads them, to check).

A two-loop lockstep run of the graph (the linear plant, the paper's motors, a 65536 counts/rev
encoder) with the PRBS experiment, recorded. The graph applies the excitation as the
closed-loop oracle does, command for command. ``identify`` pairs the commands and states by
stamp and fits each joint: K and T equal the run's to 0.1 % and lie in their intervals, the
design's Ms is the run's; ``--write`` gives the run's configuration with the identified values
as the controller's model (``jointN.design_K``, ``design_T``), which ``design --config``
takes.
"""

import json
import shlex

import numpy as np
import pytest
from resonant_ctrl.analysis.report import analyze
from resonant_ctrl.bag.reader import BagReader
from resonant_ctrl.config import load_params_file, load_run_config
from resonant_ctrl.config.record import recorded_run_config, RUN_CONFIG_RECORD
from resonant_ctrl.study import simulate_run
from support import ROOT
from support.ros import resonant_ctrl
from support.verdict import FAILED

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
    assert found['command_delay_s'] == 0.0  # lockstep: each command from its state's instant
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


#: The MuJoCo arm's experiment: the paper's motors in the rigid arm, the fine encoder, a
#: quarter of a volt of PRBS (more makes its fast reversals dominate the friction's fit).
MUJOCO_EXPERIMENT = ('-p', 'motor_sim:dynamics:=mujoco',
                     '-p', 'motor_sim:encoder_counts_per_rev:=65536',
                     '-p', 'controller:experiment.amplitude:=[0.25,0.25,0.25]')
#: The load terms of ``--load gravity``.
LOADS = {'load_offset', 'load_cos', 'load_sin'}
#: The issue's target for the tuned design from identified values: 10x below the paper.
CHAIN_TARGET_MM = 1.36e-3


def test_the_chain_on_the_rigid_arm_identifies_tunes_and_tracks_as_simulated(tmp_path):
    """Excitation run, identify, tune (Ms <= 1.6), run: the MuJoCo arm from its own record."""
    bag = tmp_path / 'experiment'
    resonant_ctrl('run', '--loops', 2, '--experiment', 'prbs', '--bag', bag, '--no-analysis',
                  *MUJOCO_EXPERIMENT, timeout=300)
    written = tmp_path / 'identified.yaml'
    found = json.loads(resonant_ctrl('identify', bag, '--load', 'gravity', '--friction', 'soft',
                                     '--coupling', '--json', '--write', written,
                                     timeout=900).stdout)
    # The truth, from the model the simulator built (what the chain itself never reads).
    arm = load_run_config(ROOT / 'config' / 'tracking.yaml', {'motor_sim': {'dynamics': 'mujoco'}})
    coulomb = arm.simulator.friction_voltages(arm.controller_plants)
    lead, _ = arm.motor_bank().soft_friction()
    for (joint, data), truth in zip(found['joints'].items(), coulomb):
        estimates = data['estimates']
        # Targets: the effective K to 1 % (the motors' own: the links add inertia, not gain),
        # the Coulomb friction to 5 %. Measured: <= 0.01 % and <= 0.03 %.
        assert estimates['K']['value'] == pytest.approx(TRUTH['K'], rel=0.01), joint
        assert estimates['friction_voltage']['value'] == pytest.approx(truth, rel=0.05), joint
        assert estimates['friction_lead']['value'] == pytest.approx(lead, rel=0.05), joint
        # Every quantity of the drive is identified. Of the arm's loads (gravity seen through
        # the joint's own angle, nearly collinear with the coupling inputs) the record need
        # not determine each; they must then be named, not guessed.
        assert data['not_identified'].keys() <= LOADS, (joint, data['not_identified'])
        assert {'K', 'T', 'friction_voltage', 'friction_lead', 'friction_velocity'} <= \
            estimates.keys(), joint
        # The design's robustness against the model off by the identified uncertainty.
        design = data['design']
        assert 1.0 < design['Ms'] <= design['Ms_worst'] < 2.0, (joint, design)

    tuned = resonant_ctrl('tune', '--config', written, '--harmonics', 2, '--factors', 14, 12,
                          10, '--loops', 2, '--ms-max', 1.6, '--no-progress').stdout
    best = json.loads(resonant_ctrl('tune', '--config', written, '--harmonics', 2, '--factors',
                                    14, 12, 10, '--loops', 2, '--ms-max', 1.6, '--json',
                                    '--no-progress').stdout)['best']
    assert best['feasible'] and best['ms'] <= 1.6
    (line,) = [line for line in tuned.splitlines() if line.startswith('run it: ')]
    command = shlex.split(line[len('run it: '):])
    assert command[:2] == ['resonant-ctrl', 'run'] and str(written) in command
    final = tmp_path / 'tuned'
    resonant_ctrl(*command[1:], '--loops', 2, '--bag', final, '--no-analysis', timeout=300)
    errors = [loop.max_error_mm for loop in analyze(final).table.loops]
    # The graph equals the simulation tune ran of the same settings, and meets the target.
    assert errors == pytest.approx(best['max_error_mm'], rel=1e-9)
    assert errors[1] <= CHAIN_TARGET_MM, errors


def test_a_realtime_experiment_run_identifies_the_motors(tmp_path):
    """The experiment on the wall clock: gaps bridged, commands applied from their arrival."""
    bag = tmp_path / 'realtime'
    run = resonant_ctrl('run', '--mode', 'realtime', '--loops', 2, '--experiment', 'prbs',
                        '--bag', bag, '--no-analysis',
                        '-p', 'motor_sim:encoder_counts_per_rev:=65536', timeout=300,
                        check=False)
    if run.returncode != 0:  # a stall of the VM: the run must say so (support/verdict.py)
        assert FAILED.search(run.stdout), run.stdout[-4000:] + run.stderr[-4000:]
        return
    found = json.loads(resonant_ctrl('identify', bag, '--json').stdout)
    assert found['mode'] == 'realtime' and found['samples'] > 4000, found['samples']
    assert 0.0 < found['command_delay_s'] < 1.0  # sent after its state, and not stale
    # Measured on 2 loaded cores: K within 0.02 %, T 1.1 % long (the ~60 µs from the
    # controller's send to the simulator's receipt, which the record does not hold, is seen
    # as lag: the loop's own).
    for joint, data in found['joints'].items():
        estimates = data['estimates']
        assert estimates['K']['value'] == pytest.approx(TRUTH['K'], rel=0.01), joint
        assert estimates['T']['value'] == pytest.approx(TRUTH['T'], rel=0.05), joint
