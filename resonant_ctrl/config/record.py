"""
The record a bag keeps of its run: the params file, the package version, the design figures.

The recorder stores :func:`run_config_metadata` as the MCAP metadata record
:data:`RUN_CONFIG_RECORD`; the analysis reads the run back with :func:`recorded_run_config`.
No rclpy here.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

from resonant_ctrl.config.factories import arm_from
from resonant_ctrl.config.files import ConfigError, effective_values, parse_params
from resonant_ctrl.config.run import run_config_from_text, RunConfig
from resonant_ctrl.controller.design import design_resonant
from resonant_ctrl.controller.robustness import design_robustness
from resonant_ctrl.kinematics.arm import ArmGeometry
from resonant_ctrl.params import JOINTS

#: Name of the MCAP metadata record the recorder writes.
RUN_CONFIG_RECORD = 'run_config'


def design_figures(config: RunConfig) -> dict[str, Any]:
    """
    Compute the controller design figures of a run (as the running graph designs).

    Parameters
    ----------
    config
        The run.

    Returns
    -------
    dict[str, Any]
        ``omega0`` [rad/s] (:attr:`RunConfig.omega0`), ``omega0_source``
        (``'controller.omega0'``, ``'ellipse'`` for the paper's path, else ``'path.kind
        KIND, speed.law LAW'``), ``harmonics`` and per joint ``K``, ``T``,
        ``gear_ratio``, ``lambda``, ``Ms``, ``Mp``, ``Mn``.

    Raises
    ------
    ValueError
        If the design fails.

    """
    tuning = config.controller
    figures: dict[str, Any] = {
        'omega0': config.omega0,
        'omega0_source': ('controller.omega0' if tuning.omega0 > 0.0 else 'ellipse'
                          if (config.path_kind, config.speed_law) == ('ellipse', 'constant')
                          else f'path.kind {config.path_kind}, speed.law {config.speed_law}'),
        'harmonics': tuning.harmonics}
    for joint, plant, lam in zip(JOINTS, config.controller_plants, tuning.lambdas):
        robustness = design_robustness(design_resonant(plant, lam=lam, omega0=config.omega0,
                                                       harmonics=tuning.harmonics))
        figures[joint] = {
            'K': plant.K, 'T': plant.T, 'gear_ratio': plant.gear_ratio, 'lambda': lam,
            'Ms': robustness.Ms.value, 'Mp': robustness.Mp.value,
            'Mn': robustness.Mn.value if math.isfinite(robustness.Mn.value) else None,
        }
    return figures


def run_config_metadata(path: str | os.PathLike | None, version: str) -> dict[str, str]:
    """Return the ``run_config`` metadata of a bag (:func:`read_run_record`'s record)."""
    return read_run_record(path, version)[0]


def read_run_record(path: str | os.PathLike | None,
                    version: str) -> tuple[dict[str, str], RunConfig | None]:
    """
    Read a run's params file once: the bag's ``run_config`` metadata and the configuration.

    The metadata holds the package version, the params file and the design figures.

    Parameters
    ----------
    path
        The run's params file, or ``None``/``''`` for none.
    version
        The package version (``resonant_ctrl.__version__``).

    Returns
    -------
    tuple[dict[str, str], RunConfig | None]
        The metadata: ``resonant_ctrl_version``; with a file also ``params_file`` (absolute path),
        ``params_yaml`` (its text), ``omega0``, ``omega0_source``, ``harmonics``, ``design``
        (JSON of :func:`design_figures`) and ``<joint>.Ms``/``.Mp``/``.Mn`` (for a quick look),
        or ``design_error`` when the configuration is invalid or the design fails. Then the
        configuration, or None without a file or when it is refused.

    Raises
    ------
    ValueError
        If the file cannot be read.

    """
    record = {'resonant_ctrl_version': version}
    if not path:
        return record, None
    try:
        text = Path(path).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f'cannot read run_config {path}: '
                         f'{getattr(err, "strerror", None) or err}') from None
    record['params_file'] = str(Path(path).resolve())
    record['params_yaml'] = text
    config = None
    try:
        config = run_config_from_text(text, f'run_config {path}')
        figures = design_figures(config)
    except (ValueError, ArithmeticError) as err:
        record['design_error'] = f'{type(err).__name__}: {err}'
        return record, config
    record['omega0'] = repr(figures['omega0'])
    record['omega0_source'] = figures['omega0_source']
    record['harmonics'] = str(figures['harmonics'])
    for joint in JOINTS:
        for key in ('Ms', 'Mp', 'Mn'):
            value = figures[joint][key]
            record[f'{joint}.{key}'] = f'{value:.6g}' if value is not None else 'inf'
    record['design'] = json.dumps(figures, sort_keys=True)
    return record, config


def recorded_arm(record: Mapping[str, str]) -> ArmGeometry | None:
    """
    Return the arm a run was recorded with (the ik node's ``arm.*``), or None without a file.

    A bag recorded before the shared quantities were declared once may give the nodes
    different arms; the ik node's is the one that computed the setpoints.

    Raises
    ------
    ConfigError
        If the recorded params file is not valid.

    """
    try:
        config = recorded_run_config(record)
    except ConfigError:
        text = record.get('params_yaml') or ''
        return arm_from(effective_values(parse_params(text, 'the recorded params file'), 'ik'))
    return config.arm if config is not None else None


def recorded_run_config(record: Mapping[str, str]) -> RunConfig | None:
    """
    Return the configuration a run was recorded with, from its ``run_config`` record.

    Parameters
    ----------
    record
        The bag's ``run_config`` metadata (:func:`run_config_metadata`).

    Returns
    -------
    RunConfig | None
        The run (defaults where the params file is silent), or ``None`` when the record holds
        no params file.

    Raises
    ------
    ConfigError
        If the recorded params file is not valid (the message says so).

    """
    text = record.get('params_yaml')
    if not text:
        return None
    return run_config_from_text(text, 'the recorded params file')


__all__ = ['ConfigError', 'design_figures', 'recorded_arm', 'recorded_run_config',
           'read_run_record', 'run_config_metadata',
           'RUN_CONFIG_RECORD']
