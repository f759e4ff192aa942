"""Tests of the closed-loop figures of a run-time path switch (study/switching.py, no ROS)."""

import math

import numpy as np
import pytest
from resonant_ctrl.config import default_config
from resonant_ctrl.config.run import load_run_config
from resonant_ctrl.study.switching import (
    CONTINUITY_RATIO_MAX, default_cases, main, RECOVERY_TARGET_PERIODS, retune_lead,
    simulate_switch, switch_figures, VOLTAGE_STEP_TARGET_V)
from resonant_ctrl.trajectory.switch import DEFAULT_BLEND_PERIODS, SwitchedTrajectory


@pytest.fixture(scope='module')
def config():
    return load_run_config(default_config())


@pytest.fixture(scope='module')
def cases(config):
    return {label: (old, new) for label, old, new, _ in default_cases(config)}


@pytest.mark.parametrize('label', ['ellipse -> lemniscate', 'ellipse -> circle'])
def test_the_switch_meets_the_issue_targets(config, cases, label):
    """Voltage step <= 0.1 V, steady again within 2 new periods, no jump at 1 ms."""
    old, new = cases[label]
    figures = switch_figures(config, old, new, 1.4 * old.period, label=label)
    assert figures.blend_s == pytest.approx(DEFAULT_BLEND_PERIODS * new.period)
    assert figures.retune_lead_s == retune_lead(config) == pytest.approx(0.05)
    assert figures.voltage_step_v <= VOLTAGE_STEP_TARGET_V
    # The switch adds at most a fifth to the per-sample change the paths' voltages make anyway.
    assert figures.voltage_step_v <= 1.2 * max(figures.steady_voltage_step_v,
                                               figures.old_voltage_step_v)
    assert figures.recovery_periods <= RECOVERY_TARGET_PERIODS
    assert figures.position_step_ratio <= CONTINUITY_RATIO_MAX
    assert figures.velocity_step_ratio <= CONTINUITY_RATIO_MAX
    assert figures.max_speed_m_s <= 1.3 * figures.path_max_speed_m_s
    assert figures.meets_targets()
    assert 0.0 < figures.steady_error_mm < 0.01 and figures.max_error_mm < 0.05
    data = figures.to_dict()
    assert data['label'] == label and data['voltage_step_v'] == figures.voltage_step_v


def test_a_jump_fails_the_figures(config, cases):
    """A 2 ms blend over the same gap is a jump: big voltage step, continuity ratios >> 1."""
    old, new = cases['ellipse -> circle']
    figures = switch_figures(config, old, new, 1.4 * old.period, blend_duration=0.002,
                             after_periods=2.0)
    assert figures.voltage_step_v > 1.0
    assert figures.position_step_ratio > 2.0
    assert not figures.meets_targets()


def test_the_controller_is_redesigned_before_the_switch(config, cases):
    """The loop ends on the new ω0: the error then is the new path's steady error."""
    old, new = cases['ellipse -> circle']
    switched = SwitchedTrajectory(old, new, 1.2 * old.period)
    steps = int(math.ceil((switched.blend_end + 3 * new.period) / config.ts))
    run = simulate_switch(config, switched, steps, retune_at=switched.switch_time - 0.05,
                          start_omega0=old.omega0)
    assert run.retune_step == math.ceil((switched.switch_time - 0.05) / config.ts)
    stale = simulate_switch(config, switched, steps, start_omega0=old.omega0)
    assert stale.retune_step is None
    # A resonant pair at the new ω0 removes the new fundamental from the steady joint error:
    # its Fourier component over the last whole period, without the re-design and with it.
    last = int(round(new.period / config.ts))

    def fundamental(result):
        t = result.time[-last:]
        error = result.positions[-last:] - result.setpoints[-last:]
        return np.linalg.norm(2.0 / last * (np.exp(-1j * new.omega0 * t) @ error))

    assert fundamental(run) < 0.01 * fundamental(stale)


def test_arguments_are_checked(config, cases):
    old, new = cases['ellipse -> circle']
    with pytest.raises(ValueError, match='switch_time must be >= the old period'):
        switch_figures(config, old, new, 0.5 * old.period)
    with pytest.raises(ValueError, match='after_periods must be >= 2'):
        switch_figures(config, old, new, old.period, after_periods=1.0)


def test_default_cases_are_reachable_paths_of_the_configuration(config):
    cases = default_cases(config)
    assert [label for label, *_ in cases][::2] == [
        'ellipse -> lemniscate', 'ellipse -> circle', 'lemniscate -> ellipse']
    for _, old, new, t_s in cases:
        assert t_s >= old.period
        for path in (old, new):
            t = np.linspace(0.0, path.period, 200)
            for time in t:
                config.arm.inverse(path.state(float(time)).position, elbow=config.elbow)
    assert callable(main)
