"""
The closed loop of a run configuration, simulated without ROS (the graph's oracle).

:func:`simulate_run` takes the motors, the controllers, the tip path (``path.kind``,
``speed.law``), the arm and the start pose from one
:class:`~resonant_ctrl.config.run.RunConfig`, the same values the nodes get, and runs
:func:`resonant_ctrl.loop.closed_loop.simulate`.
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Sequence

from resonant_ctrl.config.run import load_run_config, RunConfig
from resonant_ctrl.controller.bank import BankSettings
from resonant_ctrl.loop.closed_loop import LoopRun, Retune, simulate
from resonant_ctrl.params import JOINTS


def tuned(config: RunConfig, lambda_factor: float | None = None,
          omega0: float | None = None, harmonics: int | None = None,
          source: str = 'the simulation settings') -> RunConfig:
    """
    Return ``config`` with another tuning, checked as ``-p controller:...`` overrides are.

    Parameters
    ----------
    config
        The run.
    lambda_factor
        If given, every joint's λ = factor · T.
    omega0
        If given, the resonant frequency [rad/s] (the controller's ``omega0`` parameter).
    harmonics
        If given, the number of resonant pairs.
    source
        How error messages name these settings.

    Raises
    ------
    ConfigError
        If a value is out of its range (the message names it and what is allowed).

    """
    given: dict[str, Any] = {}
    if lambda_factor is not None:
        given.update({f'{j}.lambda': lambda_factor * plant.T
                      for j, plant in zip(JOINTS, config.controller_plants)})
    if harmonics is not None:
        given['harmonics'] = harmonics
    if omega0 is not None:
        given['omega0'] = omega0
    return config.with_overrides({'controller': given}, source) if given else config


def simulate_run(config: RunConfig, loops: float, baseline: str | None = None,
                 delay: float = 0.0,
                 retunes: Sequence[tuple[int, BankSettings] | Retune] = ()) -> LoopRun:
    """
    Simulate ``loops`` trajectory loops of a run (as ``resonant-ctrl run`` would start it).

    Parameters
    ----------
    config
        The run.
    loops
        Number of trajectory loops.
    baseline
        ``'pd'`` or ``'pid'`` to simulate the λ-tuned baseline controllers instead.
    delay
        Input delay of the loop [s] (:func:`~resonant_ctrl.loop.closed_loop.simulate`): the
        realtime graph's answer time.
    retunes
        Re-designs ``(step, settings)`` and resets
        (:class:`~resonant_ctrl.loop.closed_loop.Retune`) during the run
        (:func:`~resonant_ctrl.loop.closed_loop.simulate`).

    Raises
    ------
    ValueError
        If the design fails or the start is unreachable.

    """
    return simulate(config.trajectory, config.arm, config.bank_settings(), config.motor_bank(),
                    config.steps(loops), config.start_positions(), config.elbow, baseline,
                    delay, retunes, config.excitation, config.excitation_start)


def simulate_config(config: str | os.PathLike, loops: float,
                    lambda_factor: float | None = None, omega0: float | None = None,
                    harmonics: int | None = None,
                    overrides: Mapping[str, Mapping[str, Any]] | None = None,
                    baseline: str | None = None, delay: float = 0.0) -> tuple[LoopRun, float]:
    """
    Simulate the configuration of a params file (:func:`simulate_run` of :func:`tuned`).

    Parameters
    ----------
    config
        Path of a ROS 2 params file (config/tracking.yaml).
    loops
        Number of trajectory loops.
    lambda_factor, omega0, harmonics
        As :func:`tuned` (None: the file's).
    overrides
        ``{node: {name: value}}`` set on top of the file, as ``resonant-ctrl run -p`` does
        (:func:`resonant_ctrl.config.parse_overrides`), e.g. the simulator's encoder.
    baseline, delay
        As :func:`simulate_run`.

    Returns
    -------
    tuple[LoopRun, float]
        The signals and the trajectory period [s].

    Raises
    ------
    ValueError
        If a value of the file or an override is invalid (the message names it and what is
        allowed), or the design fails.

    """
    run = tuned(load_run_config(config, overrides), lambda_factor, omega0, harmonics)
    return simulate_run(run, loops, baseline, delay), run.period
