"""
A run-time path switch in the closed loop, without ROS: the targets of issue 14 section 2.

:func:`simulate_switch` runs the tracking loop of a run configuration (its arm, motors and
controller tuning) on a :class:`~resonant_ctrl.trajectory.switch.SwitchedTrajectory`, as the
graph computes it: at step k the reference ``p_d(t_k)`` gives the joint setpoints by IK, the
motors' measured angles the actual tip by FK, the controllers the voltages held over the next
sample. The controllers are re-designed for the new ω0 with the bumpless handover
(:meth:`~resonant_ctrl.controller.bank.ControllerBank.retuned`) ``retune_lead_s`` before the
switch: the trajectory node publishes the new ω0 when it computes the switch, and its
references run ``lookahead_steps`` ahead, so the controller re-designs that much before the
first blended setpoint reaches it.

:func:`switch_figures` measures, against runs without a switch:

- the largest voltage step ``max |u_k - u_{k-1}|`` (any joint) from the re-design to two new
  periods after the blend, beside the same maximum over a steady period of the new path alone
  and over the old path from loop 2 to the re-design (whose own periodic voltages move by that
  much per sample);
- the recovery: the time from the switch after which the tip error stays within 10 % of the
  new path's steady error (the largest error over a period of the new path alone, started on
  it, after three loops), in periods of the new path;
- the continuity of the reference at the 1 ms sampling: within five samples of each end of
  the blend, the largest per-sample change of the position over ``ts`` times the paths'
  largest speed, and of the velocity over ``ts`` times their largest acceleration (either
  path alone, over a period). A jump ``J`` adds ``J / (ts max |v|)``: a ratio at 1 or
  below means no jump above what the paths themselves move in one sample. Over the whole
  blend the reference moves faster than the paths by ``max_speed_m_s / path_max_speed_m_s``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math
from typing import Any

import numpy as np
from resonant_ctrl.config.run import RunConfig
from resonant_ctrl.controller.bank import BankSettings
from resonant_ctrl.loop.closed_loop import Retune, simulate
from resonant_ctrl.omega0 import resolve_omega0
from resonant_ctrl.trajectory.switch import sample_motion, SwitchedTrajectory, Trajectory

#: The issue's targets.
VOLTAGE_STEP_TARGET_V = 0.1
RECOVERY_TARGET_PERIODS = 2.0
#: Continuity: the per-sample change may exceed ``ts`` times the largest rate by this much
#: (the rate's own change within one sample).
CONTINUITY_RATIO_MAX = 1.01
#: "Back to the steady error": within this fraction above it.
RECOVERY_TOLERANCE = 0.10
#: Loops of the new path alone before its steady error is measured (over the next one).
STEADY_AFTER_LOOPS = 3


@dataclass(frozen=True)
class SwitchRun:
    """Sampled signals of a switched run, one row per step."""

    time: np.ndarray
    reference: np.ndarray
    reference_velocity: np.ndarray
    actual: np.ndarray
    setpoints: np.ndarray
    positions: np.ndarray
    voltage: np.ndarray
    retune_step: int | None

    def tip_error(self) -> np.ndarray:
        """Return the Cartesian tip error norm per step [m]."""
        return np.linalg.norm(self.actual - self.reference, axis=1)


def retune_lead(config: RunConfig) -> float:
    """Return the trajectory node's lookahead, ``lookahead_steps / rate`` [s]."""
    values = config.values('trajectory')
    return float(values['lookahead_steps']) / float(values['rate'])


def simulate_switch(config: RunConfig, trajectory: Trajectory, steps: int,
                    retune_at: float | None = None, start_omega0: float | None = None,
                    omega0: float | None = None) -> SwitchRun:
    """
    Run the closed loop of ``config`` on ``trajectory`` for ``steps`` samples.

    Parameters
    ----------
    config
        The run: arm, elbow, motors, controller tuning, ``ts``.
    trajectory
        The reference (any :class:`~resonant_ctrl.trajectory.switch.Trajectory`).
    steps
        Number of samples of ``config.ts``.
    retune_at
        Time [s] from which the controllers are re-designed for ``omega0`` (bumpless);
        ``None``: never.
    start_omega0
        ω0 of the first design [rad/s]; by default ``trajectory.omega0``. The configured
        controller ``omega0`` wins over both when it is > 0 (:func:`resolve_omega0`).
    omega0
        ω0 of the re-design [rad/s]; by default ``trajectory.omega0``.

    Returns
    -------
    SwitchRun
        The signals; the loop starts at the IK of the reference at ``t = 0``.

    """
    ts = config.ts
    configured = config.controller.omega0

    def settings(frequency: float) -> BankSettings:
        return config.controller.settings(config.plants, ts, resolve_omega0(configured,
                                                                            frequency))

    first = settings(trajectory.omega0 if start_omega0 is None else start_omega0)
    retune_step = None if retune_at is None else max(0, int(math.ceil(retune_at / ts - 1e-9)))
    retunes = [] if retune_step is None else [
        Retune(retune_step, settings(trajectory.omega0 if omega0 is None else omega0))]
    run = simulate(trajectory, config.arm, first, config.motor_bank(), steps,
                   elbow=config.elbow, retunes=retunes)
    motion = sample_motion(trajectory, run.time)
    return SwitchRun(run.time, run.reference_tip, motion.velocity, run.actual_tip, run.setpoints,
                     run.positions, run.voltages, retune_step)


@dataclass(frozen=True)
class SwitchFigures:
    """
    The figures of one switch (see the module docstring).

    Attributes
    ----------
    switch_time_s, blend_s, entry_time_s, gap_m
        ``t_s``, ``T_b``, the new trajectory's entry time and the gap at ``t_s``.
    old_period_s, new_period_s
        The two periods.
    retune_lead_s
        How long before ``t_s`` the controllers were re-designed.
    voltage_step_v
        ``max |u_k - u_{k-1}|`` from the re-design to two new periods after the blend [V].
    steady_voltage_step_v
        The same maximum over a steady period of the new path alone [V].
    old_voltage_step_v
        The same maximum on the old path from loop 2 to the re-design [V].
    peak_voltage_v
        ``max |u|`` over the same window [V].
    steady_error_mm
        The new path's steady tip error (max over a period, alone) [mm].
    recovery_periods
        Time from ``t_s`` after which the error stays within 10 % of the steady error, in new
        periods (inf: not within the run).
    recovery_after_blend_periods
        The same, counted from the end of the blend.
    max_error_mm
        The largest tip error after the switch [mm].
    position_step_mm, position_step_ratio
        The largest per-sample position change within five samples of either end of the blend
        [mm], and that over ``ts`` times the paths' largest speed.
    velocity_step_mm_s, velocity_step_ratio
        The same for the velocity [mm/s], over ``ts`` times the paths' largest acceleration.
    max_speed_m_s, path_max_speed_m_s
        The largest tip speed over the blend, and on either path alone [m/s].

    """

    label: str
    switch_time_s: float
    blend_s: float
    entry_time_s: float
    gap_m: float
    old_period_s: float
    new_period_s: float
    retune_lead_s: float
    voltage_step_v: float
    steady_voltage_step_v: float
    old_voltage_step_v: float
    peak_voltage_v: float
    steady_error_mm: float
    recovery_periods: float
    recovery_after_blend_periods: float
    max_error_mm: float
    position_step_mm: float
    position_step_ratio: float
    velocity_step_mm_s: float
    velocity_step_ratio: float
    max_speed_m_s: float
    path_max_speed_m_s: float

    def meets_targets(self) -> bool:
        """Return whether the voltage step, recovery and continuity targets hold."""
        return (self.voltage_step_v <= VOLTAGE_STEP_TARGET_V
                and self.recovery_periods <= RECOVERY_TARGET_PERIODS
                and self.position_step_ratio <= CONTINUITY_RATIO_MAX
                and self.velocity_step_ratio <= CONTINUITY_RATIO_MAX)

    def to_dict(self) -> dict[str, Any]:
        """Return plain data (inf becomes ``None``)."""
        return {key: (None if isinstance(value, float) and not math.isfinite(value) else value)
                for key, value in asdict(self).items()}


def _max_step(values: np.ndarray) -> float:
    return float(np.max(np.linalg.norm(np.diff(values, axis=0), axis=1))) if len(values) > 1 \
        else 0.0


def switch_figures(config: RunConfig, old: Trajectory, new: Trajectory, switch_time: float,
                   blend_duration: float | None = None, entry: str | float = 'blend',
                   lead_s: float | None = None, after_periods: float = 4.0,
                   label: str = '') -> SwitchFigures:
    """
    Simulate a switch from ``old`` to ``new`` at ``switch_time`` and measure it.

    Parameters
    ----------
    config
        The run (arm, motors, tuning, ``ts``; its trajectory is not used).
    old, new
        The trajectories before and after.
    switch_time
        ``t_s`` [s]; at least one period of ``old`` (loop 1 holds the start transient).
    blend_duration, entry
        As :class:`~resonant_ctrl.trajectory.switch.SwitchedTrajectory`.
    lead_s
        Re-design this long before ``t_s`` [s]; by default the trajectory node's lookahead
        (:func:`retune_lead`).
    after_periods
        Periods of ``new`` simulated after the blend.
    label
        A name for the report.

    Returns
    -------
    SwitchFigures
        The figures.

    Raises
    ------
    ValueError
        If ``switch_time`` is shorter than ``old``'s period or ``after_periods`` below 2.

    """
    if not switch_time >= old.period:
        raise ValueError(f'switch_time must be >= the old period {old.period:.6g} s (loop 1 '
                         f'holds the start transient), got {switch_time!r}')
    if not after_periods >= RECOVERY_TARGET_PERIODS:
        raise ValueError(f'after_periods must be >= {RECOVERY_TARGET_PERIODS}, '
                         f'got {after_periods!r}')
    ts = config.ts
    lead = retune_lead(config) if lead_s is None else float(lead_s)
    switched = SwitchedTrajectory(old, new, switch_time, blend_duration, entry)
    t_new = new.period
    end = switched.blend_end + after_periods * t_new
    run = simulate_switch(config, switched, int(math.ceil(end / ts)) + 1,
                          retune_at=switch_time - lead, start_omega0=old.omega0)
    # The new path alone, from its own start, for its steady error and voltage steps.
    alone_steps = int(math.ceil((STEADY_AFTER_LOOPS + 1) * t_new / ts)) + 1
    alone = simulate_switch(config, new, alone_steps)
    steady = alone.time >= STEADY_AFTER_LOOPS * t_new
    steady_error = float(alone.tip_error()[steady].max())
    steady_step = float(np.abs(np.diff(alone.voltage[steady], axis=0)).max())

    t = run.time
    error = run.tip_error()
    window = (t >= switch_time - lead - ts) & (t <= switched.blend_end + 2 * t_new)
    index = np.flatnonzero(window)
    voltage_step = float(np.abs(np.diff(run.voltage[index[0] - 1:index[-1] + 1],
                                        axis=0)).max())
    before = np.flatnonzero((t >= old.period) & (t < switch_time - lead))
    old_step = float(np.abs(np.diff(run.voltage[before], axis=0)).max()) if len(before) > 1 \
        else math.nan
    after = t >= switch_time
    above = np.flatnonzero(after & (error > (1 + RECOVERY_TOLERANCE) * steady_error))
    if not len(above):
        recovered_at = switch_time
    elif t[above[-1]] >= t[-1] - t_new:
        recovered_at = math.inf
    else:
        recovered_at = float(t[above[-1]] + ts)

    # Continuity at the 1 ms sampling: five samples either side of each end of the blend.
    ends = [edge + ts * np.arange(-5, 6) for edge in (switch_time, switched.blend_end)]
    position_step = velocity_step = 0.0
    for times in ends:
        motion = sample_motion(switched, times)
        position_step = max(position_step, _max_step(motion.position))
        velocity_step = max(velocity_step, _max_step(motion.velocity))
    blend = sample_motion(switched, t[(t >= switch_time) & (t <= switched.blend_end)])
    grid = np.arange(int(round(max(old.period, t_new) / ts)) + 1) * ts
    paths = [sample_motion(path, grid) for path in (old, new)]
    path_speed = max(float(np.linalg.norm(p.velocity, axis=1).max()) for p in paths)
    path_acceleration = max(float(np.linalg.norm(p.acceleration, axis=1).max()) for p in paths)
    return SwitchFigures(
        label=label, switch_time_s=float(switch_time), blend_s=switched.blend_duration,
        entry_time_s=switched.entry_time, gap_m=switched.gap(), old_period_s=old.period,
        new_period_s=t_new, retune_lead_s=lead, voltage_step_v=voltage_step,
        steady_voltage_step_v=steady_step, old_voltage_step_v=old_step,
        peak_voltage_v=float(np.abs(run.voltage[window]).max()),
        steady_error_mm=steady_error * 1e3,
        recovery_periods=(recovered_at - switch_time) / t_new,
        recovery_after_blend_periods=max(0.0, recovered_at - switched.blend_end) / t_new,
        max_error_mm=float(error[after].max()) * 1e3,
        position_step_mm=position_step * 1e3,
        position_step_ratio=position_step / (ts * path_speed),
        velocity_step_mm_s=velocity_step * 1e3,
        velocity_step_ratio=velocity_step / (ts * path_acceleration),
        max_speed_m_s=float(np.linalg.norm(blend.velocity, axis=1).max()),
        path_max_speed_m_s=path_speed)


def default_cases(config: RunConfig) -> list[tuple[str, Trajectory, Trajectory, float]]:
    """
    Return the switches of the figures in docs/paths.md: ``(label, old, new, switch_time)``.

    From the configuration's ellipse to a lemniscate of the same half-length and to a circle of
    its semi-minor axis (same centre and plane, same tip speed), and from that lemniscate back
    to the ellipse, each at 1.25 and 1.75 periods of the old path (two points of the loop).

    Parameters
    ----------
    config
        The run; its ``ellipse`` is the old path.

    Returns
    -------
    list[tuple[str, Trajectory, Trajectory, float]]
        The cases.

    """
    from resonant_ctrl.trajectory.path_trajectory import PathTrajectory
    from resonant_ctrl.trajectory.paths import Circle, Lemniscate
    from resonant_ctrl.trajectory.speed import ConstantSpeed
    ellipse = config.ellipse
    speed = ConstantSpeed(ellipse.speed)
    lemniscate = PathTrajectory(Lemniscate(a=ellipse.a, center=ellipse.center,
                                           rotation=ellipse.yaw), speed)
    circle = PathTrajectory(Circle(radius=ellipse.b, center=ellipse.center,
                                   rotation=ellipse.yaw), speed)
    cases: list[tuple[str, Trajectory, Trajectory, float]] = []
    for label, old, new in (('ellipse -> lemniscate', ellipse, lemniscate),
                            ('ellipse -> circle', ellipse, circle),
                            ('lemniscate -> ellipse', lemniscate, ellipse)):
        cases += [(label, old, new, fraction * old.period) for fraction in (1.25, 1.75)]
    return cases


def main(argv: list[str] | None = None) -> int:
    """
    Print the figures of :func:`default_cases` (``python -m resonant_ctrl.study.switching``).

    Parameters
    ----------
    argv
        ``[CONFIG] [--blend-periods F] [--entry blend|nearest] [--json]``.

    Returns
    -------
    int
        0 when every case meets the targets, 1 otherwise.

    """
    import argparse
    import json
    from resonant_ctrl.config import default_config
    from resonant_ctrl.config.run import load_run_config
    from resonant_ctrl.trajectory.switch import DEFAULT_BLEND_PERIODS, ENTRY_MODES
    parser = argparse.ArgumentParser(prog='python -m resonant_ctrl.study.switching',
                                     description='Closed-loop figures of run-time path '
                                                 'switches (issue 14 section 2).')
    parser.add_argument('config', nargs='?', default=None,
                        help='ROS 2 params file (default: config/tracking.yaml)')
    parser.add_argument('--blend-periods', type=float, default=DEFAULT_BLEND_PERIODS,
                        help='blend duration in periods of the new path '
                             f'(default {DEFAULT_BLEND_PERIODS})')
    parser.add_argument('--entry', choices=ENTRY_MODES, default='blend')
    parser.add_argument('--json', action='store_true', help='print the figures as JSON')
    args = parser.parse_args(argv)
    config = load_run_config(args.config or default_config())
    figures = [switch_figures(config, old, new, t_s, args.blend_periods * new.period,
                              args.entry, label=label)
               for label, old, new, t_s in default_cases(config)]
    if args.json:
        print(json.dumps([f.to_dict() for f in figures], indent=2))
    else:
        print(f'{"switch":<22} {"t_s [s]":>7} {"T_b [s]":>7} {"gap [mm]":>8} '
              f'{"max|du| [V]":>11} {"old [V]":>7} {"new [V]":>7} {"recovery [T]":>12} '
              f'{"e_ss [um]":>9} {"max e [um]":>10} {"|dp|/(v ts)":>11} '
              f'{"|dv|/(a ts)":>11} {"v_max [m/s]":>11}')
        for f in figures:
            print(f'{f.label:<22} {f.switch_time_s:7.3f} {f.blend_s:7.3f} {f.gap_m * 1e3:8.1f} '
                  f'{f.voltage_step_v:11.4f} {f.old_voltage_step_v:7.4f} '
                  f'{f.steady_voltage_step_v:7.4f} '
                  f'{f.recovery_periods:12.2f} {f.steady_error_mm * 1e3:9.2f} '
                  f'{f.max_error_mm * 1e3:10.2f} {f.position_step_ratio:11.4f} '
                  f'{f.velocity_step_ratio:11.4f} {f.max_speed_m_s:11.3f}')
    return 0 if all(f.meets_targets() for f in figures) else 1


if __name__ == '__main__':
    raise SystemExit(main())
