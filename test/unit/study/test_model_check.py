"""A realtime run's Table 1 against the closed loop of its configuration (study.model_check)."""

from dataclasses import replace

import pytest
from resonant_ctrl.config.run import load_run_config
from resonant_ctrl.study.model_check import check_tracking, REALTIME_ERROR_FACTOR
from resonant_ctrl.study.simulation import simulate_run
from support import ROOT


@pytest.fixture(scope='module')
def config():
    return load_run_config(ROOT / 'config' / 'tracking.yaml')


def test_the_model_is_the_closed_loop_with_the_delay_and_bounds_every_later_loop(config):
    model = [e * 1e3 for e in simulate_run(config, 2, delay=0.4e-3).max_error_per_loop(
        config.period)]
    check = check_tracking(config, [model[0], model[1], model[1]], 0.4e-3)
    assert check.model_mm == (model[0], model[1], model[1])
    assert check.delay_s == 0.4e-3 and check.problem() == ''


def test_a_loop_far_worse_than_its_model_is_named(config):
    check = check_tracking(config, [1.0, 0.0072, 0.5], 0.3e-3)
    problem = check.problem()
    assert problem.startswith('loop 3 max tip error 0.5 mm')
    assert f'bound {REALTIME_ERROR_FACTOR:g} times' in problem


def test_the_delay_is_clamped_below_a_period_and_the_factor_checked(config):
    assert check_tracking(config, [1.0], 5e-3).delay_s == pytest.approx(0.9 * config.ts)
    assert check_tracking(config, [1.0], float('nan')).delay_s == 0.0
    assert check_tracking(config, [], 0.0).problem() == ''
    with pytest.raises(ValueError, match='factor must be a finite number > 1'):
        check_tracking(config, [1.0], 0.0, factor=1.0)


def _retune(config, t0_ns, loops_in, **changes):
    """Return a re-design ``loops_in`` periods after ``t0_ns`` and the step it acts from."""
    from resonant_ctrl.analysis.designs import Design
    values = dict(config.values('controller'))
    values.update(changes)
    ts_ns = int(round(config.ts * 1e9))
    step = int(loops_in * config.period / config.ts)
    return Design('re-designed', t0_ns + (step - 1) * ts_ns, config.omega0, values, 0), step


def test_a_retune_is_modelled_at_its_cycle_and_a_stall_after_it_still_fails(config):
    from resonant_ctrl.config.run import bank_settings
    t0 = 1_797_000_000_000_000_000
    design, step = _retune(config, t0, 1.5, **{'joint2.lambda': 0.02})
    truth = simulate_run(config, 3, retunes=[(step, bank_settings(design.values,
                                                                  design.omega0))])
    measured = [e * 1e3 for e in truth.max_error_per_loop(config.period)]
    check = check_tracking(config, measured, 0.0, designs=[design], t0_ns=t0)
    assert check.problem() == '' and check.retunes == ((2, 're-designed'),)
    assert check.model_mm == pytest.approx(measured, rel=1e-9)
    # The re-designed loop differs from the untuned model's: the design is what the model ran.
    assert abs(measured[1] - check_tracking(config, measured, 0.0).model_mm[1]) > 1e-6
    stalled = list(measured)
    stalled[2] *= 50  # the same model, a loop 50 times worse
    assert replace(check, measured_mm=tuple(stalled)).problem().startswith(
        'loop 3 max tip error')


def test_loops_after_a_path_switch_are_left_unchecked_and_said_so(config):
    t0 = 1_797_000_000_000_000_000
    design, _ = _retune(config, t0, 1.2)
    switched = type(design)(design.what, design.after_stamp_ns, 2.0 * config.omega0,
                            design.values, 0)
    check = check_tracking(config, [1.0, 0.007, 5.0, 5.0], 0.0, designs=[switched], t0_ns=t0)
    assert len(check.measured_mm) == 1 and check.problem() == ''
    assert check.unchecked.startswith('from loop 2 on: the path changed')


def test_a_reset_is_modelled_at_its_cycle(config):
    from resonant_ctrl.analysis.designs import re_designs
    from resonant_ctrl.loop.closed_loop import Retune
    t0 = 1_797_000_000_000_000_000
    design, step = _retune(config, t0, 1.5)
    reset = replace(design, what='reset after the cycle stamped ...', reset=True)
    # The same values as the run's own design: a reset is kept where a repeat is not.
    initial = replace(design, after_stamp_ns=None)
    assert re_designs([initial, reset], t0) == [reset]
    assert re_designs([initial, replace(design, what='again')], t0) == []
    truth = simulate_run(config, 3, retunes=[Retune(step, config.bank_settings(), True)])
    measured = [e * 1e3 for e in truth.max_error_per_loop(config.period)]
    check = check_tracking(config, measured, 0.0, designs=[reset], t0_ns=t0)
    assert check.problem() == '' and check.model_mm == pytest.approx(measured, rel=1e-9)
    assert check.retunes == ((2, reset.what),)
    # Unmodelled, the transient of the zeroed states is far beyond the bound.
    assert check_tracking(config, measured, 0.0).problem().startswith('loop 2 max tip error')
