"""
The checks of a finished run, from its bag: what ``resonant-ctrl run`` prints and its verdict.

- :func:`check_realtime_bag`: a realtime run kept the wall clock
  (:meth:`resonant_ctrl.analysis.timing.TimeBase.problem`) and tracked as its configuration
  does (:func:`check_realtime_tracking`).
- :func:`check_realtime_tracking`: every loop within
  :data:`~resonant_ctrl.study.model_check.REALTIME_ERROR_FACTOR` of the run's own closed loop
  with the recorded answer delay, re-tunes and resets included
  (:func:`resonant_ctrl.study.model_check.check_tracking`).
- :func:`check_lockstep_steps`: a lockstep bag of a planned length holds every step's messages
  once and in order (:mod:`resonant_ctrl.analysis.integrity`).

Each returns a :class:`RunCheck`: whether the run passes, and the lines that say why. No rclpy.
"""

from __future__ import annotations

import json
import os
from typing import Any, NamedTuple, Sequence

from resonant_ctrl.analysis.designs import bag_designs, re_designs, recorded_designs
from resonant_ctrl.config.run import RunConfig
from resonant_ctrl.study.model_check import check_tracking

__all__ = ['check_lockstep_steps', 'check_realtime_bag', 'check_realtime_tracking',
           'recorded_figures', 'RunCheck']


class RunCheck(NamedTuple):
    """The verdict of one check: ``passed``, and the lines to print (``[run] ...``)."""

    passed: bool
    lines: tuple[str, ...] = ()


def check_realtime_tracking(config: RunConfig, measured_mm: Sequence[float], delay_s: float,
                            designs: Any = (), t0_ns: int = 0) -> RunCheck:
    """Fail a realtime run whose loops tracked far worse than its model (re-tunes included)."""
    check = check_tracking(config, list(measured_mm), delay_s,
                           designs=re_designs(designs, t0_ns), t0_ns=t0_ns)
    lines = []
    for loop, what in check.retunes:
        if what.startswith('reset'):
            lines.append(f'[run] controller reset in loop {loop} ({what}): the model resets at '
                         'the same cycle')
        else:
            lines.append(f'[run] re-tuned in loop {loop} ({what}): the model re-designs at the '
                         'same cycle')
    if check.unchecked:
        lines.append(f'[run] not checked against the model {check.unchecked}')
    problem = check.problem()
    if problem:
        lines.append('[run] FAILED: the realtime loop did not track as its configuration does: '
                     f'{problem}')
        return RunCheck(False, tuple(lines))
    if check.measured_mm:
        lines.append('[run] realtime tracking within its model: ' + ', '.join(
            f'loop {k} {got:.4g} mm (model {model:.4g})' for k, (got, model) in
            enumerate(zip(check.measured_mm, check.model_mm), start=1)))
    return RunCheck(True, tuple(lines))


def check_realtime_bag(bag: str | os.PathLike[str], config: RunConfig) -> RunCheck:
    """Check a realtime bag without the full analysis: its time base, then its tracking."""
    from resonant_ctrl.analysis.table import align, load_run, trajectory_period, tracking_table
    from resonant_ctrl.analysis.timing import control_timing, time_base
    run = load_run(bag)
    base = time_base(run)
    problem = base.problem() if base is not None else ''
    if problem:
        return RunCheck(False, (
            f'[run] FAILED: the simulated arm did not keep the wall clock: {problem}',))
    aligned = align(run)
    table = tracking_table(aligned, *trajectory_period(run))
    control = control_timing(run)
    latency = control.latency_us if control is not None else None
    return check_realtime_tracking(config, [loop.max_error_mm for loop in table.loops],
                                   latency.p50 * 1e-6 if latency is not None else 0.0,
                                   recorded_designs(run), aligned.t0_ns)


def recorded_figures(report: str | os.PathLike[str],
                     bag: str | os.PathLike[str]) -> tuple[list[float], float, Any, int]:
    """Return a report's max tip error per loop [mm], median latency [s], designs and t0."""
    with open(os.path.join(report, 'report.json'), encoding='utf-8') as stream:
        data = json.load(stream)
    latency = ((data['timing'].get('control') or {}).get('latency_us') or {}).get('p50')
    return ([loop['max_error_mm'] for loop in data['table']['loops']],
            latency * 1e-6 if latency is not None else 0.0, bag_designs(bag),
            int(data['table']['t0_ns']))


def check_lockstep_steps(bag: str | os.PathLike[str], config: RunConfig,
                         namespace: str = '/') -> RunCheck:
    """Fail a lockstep run of a planned length unless its bag holds every planned message."""
    from resonant_ctrl.analysis.integrity import check_lockstep_bag, lockstep_plan
    plan = lockstep_plan(config, namespace)
    if plan is None or not plan.topics:
        return RunCheck(True)
    problems = check_lockstep_bag(bag, plan)
    if problems:
        return RunCheck(False, tuple(f'[run] FAILED: the lockstep bag {bag} is incomplete: '
                                     f'{problem}' for problem in problems))
    return RunCheck(True, ('[run] the bag holds every step of the run: ' + ', '.join(
        f'{plan.expected_count(t)} on {t}' for t in plan.topics),))
