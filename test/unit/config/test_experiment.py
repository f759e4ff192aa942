"""
An identification experiment in the run configuration and the loop: what it adds, and refuses.

The controller's ``experiment.kind`` adds its excitation to the controllers' outputs (before the
saturation) from ``experiment.start`` after the first cycle, for ``experiment.duration``; the
closed-loop oracle and the node share :class:`~resonant_ctrl.loop.control.ControlCore`, so the
oracle of an experiment run is the run. The identified model is the controller's own
(``jointN.design_K`` / ``design_T``): the simulated motors stay as they are.
"""

import numpy as np
import pytest
from resonant_ctrl.config import ConfigError, load_run_config
from resonant_ctrl.config.run import check_run
from resonant_ctrl.identification import EXPERIMENTS, identify_joints
from resonant_ctrl.params import EXPERIMENTS as EXPERIMENT_CHOICES
from resonant_ctrl.study import simulate_run
from support import ROOT

CONFIG = ROOT / 'config' / 'tracking.yaml'


def config_with(**controller):
    return load_run_config(CONFIG, {'controller': {k.replace('__', '.'): v
                                                   for k, v in controller.items()}})


def test_the_parameter_offers_the_librarys_experiments():
    assert EXPERIMENT_CHOICES == ('none', *EXPERIMENTS)


def test_the_excitation_is_added_from_its_start_and_identifies_the_motors():
    plain = simulate_run(config_with(), 2)
    config = config_with(experiment__kind='prbs', experiment__start=1.0, experiment__duration=4.0)
    excited = simulate_run(config, 2)
    start = int(round(1.0 / config.ts))
    # Identical until the excitation starts, then not (the excitation is on the voltages).
    assert np.array_equal(plain.voltages[:start], excited.voltages[:start])
    change = excited.voltages[start:start + 4000] - plain.voltages[start:start + 4000]
    assert np.abs(change).max() > 0.5
    results = identify_joints(excited.time, excited.voltages, excited.positions,
                              [185.0, 632.0, 140.0])
    for result, plant in zip(results, config.plants):
        assert result.value('K') == pytest.approx(plant.K, rel=1e-3)
        assert result.value('T') == pytest.approx(plant.T, rel=1e-3)


def test_an_experiment_too_strong_or_too_long_is_refused_before_the_run():
    with pytest.raises(ConfigError, match='experiment.amplitude 30 V of joint2 must be below '
                                          'joint2.voltage_limit = 24 V'):
        check_run(config_with(experiment__kind='chirp', experiment__amplitude=[1.0, 30.0, 1.0]))
    config = config_with(experiment__kind='steps')
    with pytest.raises(ConfigError, match='before the experiment steps .* run more loops'):
        check_run(config, duration=config.steps(1) * config.ts)
    check_run(config, duration=config.steps(2) * config.ts)


def test_the_design_model_is_the_controllers_not_the_simulators():
    config = config_with(joint1__design_T=0.0078, joint1__design_K=20.0)
    assert config.plants[0].T == pytest.approx(0.0056409)  # the simulated motor
    assert (config.controller_plants[0].K, config.controller_plants[0].T) == (20.0, 0.0078)
    assert config.controller_plants[1] == config.plants[1]  # 0: the shared value
    joint = config.bank_settings().joints[0]
    assert joint.plant == config.controller_plants[0]


def test_a_retune_during_the_experiment_hands_over_with_the_excitation():
    """A λ change mid-experiment (``ros2 param set``): the bumpless handover keeps the sum."""
    config = config_with(experiment__kind='chirp', experiment__duration=6.0)
    retuned = config_with(experiment__kind='chirp', experiment__duration=6.0,
                          joint2__lambda=0.04).bank_settings()
    step = 3000  # inside the experiment (1 s to 7 s)
    run = simulate_run(config, 2, retunes=[(step, retuned)])
    base = simulate_run(config, 2)
    assert np.array_equal(run.voltages[:step], base.voltages[:step])
    # Bumpless: the first retuned command continues the old one (no step of the voltage).
    jump = np.abs(run.voltages[step] - run.voltages[step - 1]).max()
    assert jump <= 2.0 * np.abs(base.voltages[step] - base.voltages[step - 1]).max() + 1e-9
    assert not np.array_equal(run.voltages[step + 100:], base.voltages[step + 100:])
