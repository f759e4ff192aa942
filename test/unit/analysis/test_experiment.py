"""What an identification writes into the run configuration, and where it fits the shape."""

import numpy as np
import pytest
from resonant_ctrl.analysis.experiment import (
    ExperimentRecord, friction_shape_window, identified_document)
from resonant_ctrl.config import load_run_config
from resonant_ctrl.config.files import default_config
from resonant_ctrl.identification.fit import Estimate, JointIdentification


def _record(config, samples=9688):
    time = np.arange(samples) * 1e-3
    zeros = np.zeros((samples, 3))
    return ExperimentRecord(time, zeros, zeros, ('a', 'b', 'c'), (185.0, 632.0, 140.0),
                            'lockstep', 0, config)


def _soft(joint, lead, width):
    values = {'K': 22.5, 'T': 0.006, 'friction_voltage': 0.0748, 'friction_lead': lead,
              'friction_velocity': width}
    return JointIdentification(joint, 100.0, 1e-3,
                               {name: Estimate(v, v, v, 0.0) for name, v in values.items()},
                               {}, 1e-7, 1000)


def test_a_soft_friction_is_written_as_the_linear_feedforward():
    record = _record(load_run_config(default_config(), {'controller': {
        'experiment.kind': 'prbs'}}))
    results = [_soft('joint1', 0.0094, 8e-4), _soft('joint2', 0.0096, 5e-4),
               _soft('joint3', 0.0095, 1.6e-3)]
    controller = identified_document(record, results)['/**/controller']['ros__parameters']
    assert controller['experiment']['kind'] == 'none'
    assert controller['friction_shape'] == 'linear'
    assert controller['friction_lead'] == pytest.approx(0.0095 + 1e-3)  # mean lead + 1 sample
    assert controller['joint2']['friction_velocity'] == 5e-4
    assert controller['joint3']['design_K'] == 22.5 and controller['joint3']['design_T'] == 0.006
    assert controller['joint1']['friction_voltage'] == 0.0748


def test_the_shape_is_fitted_on_the_tracking_after_the_excitation():
    config = load_run_config(default_config(), {'controller': {'experiment.kind': 'prbs'}})
    # experiment.start 1 s + duration 4 s + 0.2 s settling: from sample 5200 on.
    assert friction_shape_window(_record(config)) == (5200, 9688)
    assert friction_shape_window(_record(config, samples=5600)) is None   # too little after
    assert friction_shape_window(_record(load_run_config(default_config()))) is None


def test_each_sample_holds_the_mean_of_what_was_applied_over_it():
    from resonant_ctrl.analysis.experiment import applied_voltages
    ms = 1_000_000
    grid = np.arange(4, dtype=np.int64) * ms
    stamps = np.array([0, 1, 2, 3], dtype=np.int64) * ms
    # Command 0 at 0.25 ms; 1 at 1.5 ms; 2 late, at 3.25 ms, after 3 (3.1 ms): 2 is dropped.
    arrivals = np.array([250_000, 1_500_000, 3_250_000, 3_100_000], dtype=np.int64)
    volts = np.array([[1.0], [2.0], [3.0], [4.0]])
    out = applied_voltages(grid, ms, stamps, arrivals, volts)[:, 0]
    # Before the first command the first one is taken as held (no earlier one is known).
    assert out == pytest.approx([1.0, 0.5 * 1.0 + 0.5 * 2.0, 2.0, 0.1 * 2.0 + 0.9 * 4.0])
    # A command is never applied before its stamp, and one that never came is held over.
    early = applied_voltages(grid[:2], ms, stamps[[0, 2]], np.array([0, 1_200_000]),
                             volts[[0, 2]])[:, 0]
    assert early == pytest.approx([1.0, 1.0])
