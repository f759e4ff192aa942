"""
The design study tables of docs/design.md, computed without ROS: ``resonant-ctrl study NAME``.

``discretisation``
    how each discretisation method matches the continuous controller, and its Ts limits;
``antiwindup``
    the overshoot of a saturated step for each anti-windup scheme (one joint, 1 kHz);
``realism``
    what encoder quantisation and measurement noise do to the tracking;
``baselines``
    the resonant controller against λ-tuned PD and PID baselines.

Each function returns a :class:`Table`: its lines as printed and one row of values per printed
line (``--json FILE`` writes the rows). ``smoke`` computes a small part of the larger tables,
for the tests. No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable

import numpy as np
from resonant_ctrl.config import default_config, load_run_config
from resonant_ctrl.controller import (
    ANTI_WINDUP_MODES, design_resonant, design_robustness, DiscreteController, discretize,
    max_stable_sample_time, METHODS, MotorPlant, nyquist_limit, PAPER_T, sampled_loop_radius)
from resonant_ctrl.controller.baseline import baseline_robustness, lambda_baseline
from resonant_ctrl.sim.motor import MotorModel
from resonant_ctrl.study.simulation import simulate_config, simulate_run, tuned

__all__ = ['antiwindup_table', 'baselines_table', 'discretisation_table', 'realism_table',
           'Table', 'TABLES']

#: The paper's design point: λ = 10 T, ω0² = 1.677 (its ellipse), Ts = 1 ms.
PAPER_OMEGA0 = math.sqrt(1.677)
#: realism: (harmonics, λ / T) and (encoder counts per revolution, noise [rad]).
REALISM_TUNINGS = ((1, 10.0), (2, 10.0), (2, 4.0))
REALISM_SENSORS = ((0, 0.0), (1024, 0.0), (4096, 0.0), (65536, 0.0), (0, 1e-3), (0, 1e-2))


@dataclass(frozen=True)
class Table:
    """A study table: the lines as printed, and one row of values per line of results."""

    lines: tuple[str, ...]
    rows: tuple[dict[str, Any], ...]

    def text(self) -> str:
        """Return the table as printed."""
        return '\n'.join(self.lines)


def discretisation_table(smoke: bool = False) -> Table:
    """Compare each discretisation method with the continuous controller (paper design)."""
    design = design_resonant(MotorPlant(), 10 * PAPER_T, PAPER_OMEGA0)
    near = PAPER_OMEGA0 * np.array([0.5, 0.9, 0.99, 0.999, 1.001, 1.01, 1.1, 2.0])
    band = np.logspace(-2, math.log10(2 * math.pi * 50), 400)
    lines = [f'paper design (lambda = 10 T, omega0^2 = 1.677), Ts = 1 ms; Nyquist limit '
             f'{nyquist_limit(design) * 1e3:.3f} ms',
             f'{"method":<15} {"err near w0":>12} {"err <= 50 Hz":>13} '
             f'{"resonant angle/Ts":>18} {"loop radius":>12} {"max stable Ts":>14}']
    rows = []
    for method in METHODS:
        discrete = discretize(design, 1e-3, method)
        errors = [float(np.max(np.abs(discrete.frequency_response(w)
                                      / design.frequency_response(1j * w) - 1)))
                  for w in (near, band)]
        poles = np.roots([1.0, discrete.resonant.a1, discrete.resonant.a2])
        angle = float(np.max(np.abs(np.angle(poles)))) / 1e-3
        row = {'method': method, 'error_near_w0': errors[0], 'error_to_50hz': errors[1],
               'resonant_angle_per_ts': angle, 'loop_radius': sampled_loop_radius(discrete),
               'max_stable_ts_ms': max_stable_sample_time(design, method) * 1e3}
        rows.append(row)
        lines.append(f'{method:<15} {errors[0]:>12.3e} {errors[1]:>13.3e} {angle:>18.12f} '
                     f'{row["loop_radius"]:>12.6f} {row["max_stable_ts_ms"]:>11.3f} ms')
    lines.append(f'(omega0 = {PAPER_OMEGA0:.12f} rad/s)')
    return Table(tuple(lines), tuple(rows))


def _overshoot(anti_windup: str, limit: float, step: float) -> tuple[float, float, float]:
    """Return (overshoot %, final error, share of saturated steps) of one saturated step."""
    design = design_resonant(MotorPlant(), 10 * PAPER_T, PAPER_OMEGA0)
    controller = DiscreteController(discretize(design), limit, anti_windup)
    motor = MotorModel()
    peak, saturated, error = -math.inf, 0, math.nan
    for _ in range(6000):
        y = motor.motor_angle
        peak = max(peak, y)
        u = controller.step(step - y)
        saturated += controller.saturated
        motor.step(u)
        error = abs(step - motor.motor_angle)
    return 100 * (peak - step) / step, error, saturated / 6000


def antiwindup_table(smoke: bool = False) -> Table:
    """
    Return the overshoot of a saturated step for each anti-windup scheme.

    The motor (paper values) is sampled exactly (ZOH); the reference steps by 20 and 100 rad
    of motor angle with a 12 V limit, which saturates the controller for tens of milliseconds.
    """
    lines = [f'{"scheme":<17} {"limit":>6} {"step":>6} {"overshoot %":>12} {"|e| at 6 s":>11} '
             f'{"saturated":>10}']
    rows = []
    for step in (20.0, 100.0):
        for scheme, limit in [('none', math.inf)] + [(s, 12.0) for s in ANTI_WINDUP_MODES]:
            over, error, share = _overshoot(scheme, limit, step)
            rows.append({'scheme': scheme, 'limit_v': limit, 'step_rad': step,
                         'overshoot_pct': over, 'final_error_rad': error,
                         'saturated_share': share})
            lines.append(f'{scheme:<17} {limit:>6g} {step:>6g} {over:>12.2f} {error:>11.2e} '
                         f'{share:>10.1%}')
    lines.append("(the unsaturated loop overshoots 41 %: the resonant design's own step "
                 'response)')
    return Table(tuple(lines), tuple(rows))


def realism_table(smoke: bool = False) -> Table:
    """
    Return what encoder quantisation and measurement noise do to the tracking.

    For the paper's tuning (H = 1, λ = 10 T), two resonant pairs at the same λ and the tuning
    ``resonant-ctrl tune`` picks (H = 2, λ = 4 T): the largest tip error from loop 2 on, and
    the RMS of the voltage difference from the ideal-sensor run over loops 2 and 3 (the
    "chatter" the sensor causes). ``smoke``: one tuning, three sensors, two loops.
    """
    tunings = REALISM_TUNINGS[:1] if smoke else REALISM_TUNINGS
    sensors = ((REALISM_SENSORS[0], REALISM_SENSORS[1], REALISM_SENSORS[4]) if smoke
               else REALISM_SENSORS)
    loops = 2 if smoke else 3
    config = str(default_config())
    lines = [f'{"H":>2} {"λ/T":>4} {"encoder":>8} {"noise [rad]":>11} {"loops 2+ [mm]":>14} '
             f'{"u chatter RMS j1, j2, j3 [V]":>30}']
    rows = []
    for harmonics, factor in tunings:
        ideal, period = simulate_config(config, loops, factor, None, harmonics)
        later = ideal.time >= period
        for counts, noise in sensors:
            sensor = {'motor_sim': {'encoder_counts_per_rev': counts, 'noise_std': noise}}
            run, _ = simulate_config(config, loops, factor, None, harmonics, sensor)
            error = max(run.max_error_per_loop(period)[1:]) * 1e3
            chatter = np.sqrt(np.mean((run.voltages[later] - ideal.voltages[later]) ** 2,
                                      axis=0))
            rows.append({'harmonics': harmonics, 'lambda_factor': factor,
                         'encoder_counts_per_rev': counts, 'noise_std_rad': noise,
                         'error_loops2_mm': error, 'chatter_rms_v': chatter.tolist()})
            lines.append(f'{harmonics:>2} {factor:>4g} {counts or "ideal":>8} {noise:>11g} '
                         f'{error:>14.4g} {", ".join(f"{c:.3g}" for c in chatter):>30}')
    return Table(tuple(lines), tuple(rows))


def baselines_table(smoke: bool = False) -> Table:
    """
    Return the resonant controller against λ-tuned PD and PID baselines.

    The same motors, λ, sample time and voltage limit
    (:mod:`resonant_ctrl.controller.baseline`): for each λ / T, the robustness peaks of joint
    2's loop (Ms, Mp, Mn; the joints differ only by the gear, which does not change them) and
    the tip error of loop 1 and of loops 2 on, with the peak voltage; the same as
    ``resonant-ctrl simulate --lambda-factor F [--baseline pd|pid]``. ``smoke``: λ = 10 T
    only, two loops.
    """
    factors = (10.0,) if smoke else (10.0, 3.0, 1.5)
    loops = 2 if smoke else 3
    config = load_run_config(default_config())
    plant = config.plants[1]  # joint2, the largest gear
    lines = [f'{"controller":<10} {"λ/T":>4} {"Ms":>6} {"Mp":>6} {"Mn":>6} {"loop 1 [mm]":>12} '
             f'{"loops 2+ [mm]":>14} {"peak |u| [V]":>13}']
    rows = []
    for factor in factors:
        for kind in ('pd', 'pid', None):
            if kind is None:
                figures = design_robustness(design_resonant(plant, factor * plant.T,
                                                            config.omega0))
            else:
                figures = baseline_robustness(lambda_baseline(kind, plant, factor * plant.T),
                                              plant)
            run = simulate_run(tuned(config, factor), loops, baseline=kind)
            errors = [e * 1e3 for e in run.max_error_per_loop(config.period)]
            peak = float(abs(run.voltages).max())
            rows.append({'controller': kind or 'resonant', 'lambda_factor': factor,
                         'Ms': figures.Ms.value, 'Mp': figures.Mp.value, 'Mn': figures.Mn.value,
                         'error_loop1_mm': errors[0], 'error_loops2_mm': max(errors[1:]),
                         'peak_voltage_v': peak})
            lines.append(f'{kind or "resonant":<10} {factor:>4g} {figures.Ms.value:>6.3f} '
                         f'{figures.Mp.value:>6.3f} {figures.Mn.value:>6.1f} '
                         f'{errors[0]:>12.4g} {max(errors[1:]):>14.4g} {peak:>13.2f}')
    return Table(tuple(lines), tuple(rows))


#: ``resonant-ctrl study NAME``: the tables by name.
TABLES: dict[str, Callable[[bool], Table]] = {
    'discretisation': discretisation_table, 'antiwindup': antiwindup_table,
    'realism': realism_table, 'baselines': baselines_table}
