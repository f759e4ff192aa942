"""
Pure helpers of the recorder (``mcap_logger``): run configuration metadata and QoS choice.

No rclpy here: the node hands in the offered QoS profiles (duck-typed rclpy ``QoSProfile``
objects or :class:`~resonant_ctrl.bag.qos.QosProfileData`) and the params file path.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

from resonant_ctrl.bag.qos import DURABILITY, QosProfileData, RELIABILITY

#: Name of the MCAP metadata record the recorder writes.
RUN_CONFIG_RECORD = 'run_config'


def _value(item: Any) -> Any:
    """Return ``item.value`` for an enum member, else ``item``."""
    return getattr(item, 'value', item)


def _nanoseconds(duration: Any) -> int:
    """Return a duration (rclpy ``Duration``, ns or ``(sec, nsec)``) as integer ns."""
    if hasattr(duration, 'nanoseconds'):
        return int(duration.nanoseconds)
    if isinstance(duration, (tuple, list)):
        return int(duration[0]) * 1_000_000_000 + int(duration[1])
    return int(duration)


def offered_profile(qos: Any) -> QosProfileData:
    """
    Convert an offered QoS profile (rclpy ``QoSProfile`` or alike) to :class:`QosProfileData`.

    Parameters
    ----------
    qos
        An object with ``history``, ``depth``, ``reliability``, ``durability``, ``deadline``,
        ``lifespan``, ``liveliness``, ``liveliness_lease_duration`` and
        ``avoid_ros_namespace_conventions`` (enums as members or integers, durations as
        rclpy ``Duration`` or ns), or a :class:`QosProfileData` (returned as it is).

    Returns
    -------
    QosProfileData
        The profile with rmw integer enums, as rosbag2 stores it.

    """
    if isinstance(qos, QosProfileData):
        return qos
    return QosProfileData.from_mapping({
        'history': int(_value(qos.history)),
        'depth': int(qos.depth),
        'reliability': int(_value(qos.reliability)),
        'durability': int(_value(qos.durability)),
        'deadline': _nanoseconds(qos.deadline),
        'lifespan': _nanoseconds(qos.lifespan),
        'liveliness': int(_value(qos.liveliness)),
        'liveliness_lease_duration': _nanoseconds(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    })


def subscription_policy(profiles: Iterable[QosProfileData]) -> tuple[bool, bool]:
    """
    Choose the subscription QoS that matches every offered profile (as rosbag2 does).

    Parameters
    ----------
    profiles
        The QoS profiles offered by the publishers of one topic.

    Returns
    -------
    tuple[bool, bool]
        ``(reliable, transient_local)``: reliable if every publisher is reliable (else best
        effort, which matches both), transient local if every publisher is (latched topics:
        the subscriber then receives their history), else volatile.

    """
    profiles = list(profiles)
    if not profiles:
        return True, False
    reliable = all(p.reliability == RELIABILITY['reliable'] for p in profiles)
    transient = all(p.durability == DURABILITY['transient_local'] for p in profiles)
    return reliable, transient


def compatible(reliable: bool, transient_local: bool, profile: QosProfileData) -> bool:
    """
    Return whether a subscription with this reliability and durability matches a publisher.

    Parameters
    ----------
    reliable, transient_local
        The subscription's policies.
    profile
        The publisher's offered profile.

    Returns
    -------
    bool
        False when the subscription requests more than the publisher offers.

    """
    if reliable and profile.reliability != RELIABILITY['reliable']:
        return False
    if transient_local and profile.durability != DURABILITY['transient_local']:
        return False
    return True


def load_params_file(path: str | os.PathLike) -> tuple[str, dict[str, Any]]:
    """
    Read a ROS 2 params file: its text (stored in the bag) and its data.

    Parameters
    ----------
    path
        The YAML file (``node_name: {ros__parameters: {...}}`` sections, ``/**`` for all).

    Returns
    -------
    tuple[str, dict[str, Any]]
        The text and the parsed document (:func:`resonant_ctrl.config.parse_params`).

    Raises
    ------
    ValueError
        If the file cannot be read or is not a params file; the message names the path.

    """
    from resonant_ctrl.config import parse_params
    try:
        text = Path(path).read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f'cannot read run_config {path}: '
                         f'{getattr(err, "strerror", None) or err}') from None
    return text, parse_params(text, f'run_config {path}')


def design_figures(doc: Mapping[str, Any]) -> dict[str, Any]:
    """
    Compute the controller design figures a params file leads to.

    The controller section's joint parameters (K, T, gear ratio, λ), ``omega0`` and
    ``harmonics`` are used;
    when ``omega0`` is 0 (take it from the trajectory) the ellipse's ω0 (trajectory section)
    is used, as the running graph would.

    Parameters
    ----------
    doc
        The parsed params file.

    Returns
    -------
    dict[str, Any]
        ``omega0`` [rad/s], ``omega0_source`` (``'controller.omega0'`` or ``'ellipse'``),
        ``harmonics`` and per joint ``K``, ``T``, ``gear_ratio``, ``lambda``, ``Ms``, ``Mp``,
        ``Mn``.

    Raises
    ------
    ValueError
        If a value is out of its range or the design fails.

    """
    from resonant_ctrl.config import effective_values
    from resonant_ctrl.controller import design_resonant, design_robustness, MotorPlant
    from resonant_ctrl.params import ellipse_from, JOINTS

    controller = effective_values(doc, 'controller')
    omega0 = controller['omega0']
    source = 'controller.omega0'
    if omega0 <= 0.0:
        omega0 = float(ellipse_from(effective_values(doc, 'trajectory')).omega0)
        source = 'ellipse'
    harmonics = controller['harmonics']
    figures: dict[str, Any] = {'omega0': omega0, 'omega0_source': source,
                               'harmonics': harmonics}
    for joint in JOINTS:
        plant = MotorPlant(K=controller[f'{joint}.K'], T=controller[f'{joint}.T'],
                           gear_ratio=controller[f'{joint}.gear_ratio'])
        lam = controller[f'{joint}.lambda']
        robustness = design_robustness(design_resonant(plant, lam=lam, omega0=omega0,
                                                       harmonics=harmonics))
        figures[joint] = {
            'K': plant.K, 'T': plant.T, 'gear_ratio': plant.gear_ratio, 'lambda': lam,
            'Ms': robustness.Ms.value, 'Mp': robustness.Mp.value,
            'Mn': robustness.Mn.value if math.isfinite(robustness.Mn.value) else None,
        }
    return figures


def run_config_metadata(path: str | os.PathLike | None, version: str) -> dict[str, str]:
    """
    Build the ``run_config`` metadata of a bag: package version, params file, design figures.

    Parameters
    ----------
    path
        The run's params file, or ``None``/``''`` for none.
    version
        The package version (``resonant_ctrl.__version__``).

    Returns
    -------
    dict[str, str]
        ``resonant_ctrl_version``; with a file also ``params_file`` (absolute path),
        ``params_yaml`` (its text), ``omega0``, ``omega0_source``, ``harmonics``, ``design``
        (JSON of
        :func:`design_figures`) and ``<joint>.Ms``/``.Mp``/``.Mn`` (for a quick look), or
        ``design_error`` when the design cannot be computed.

    Raises
    ------
    ValueError
        If the file cannot be read or is not a params file.

    """
    record = {'resonant_ctrl_version': version}
    if not path:
        return record
    text, doc = load_params_file(path)
    record['params_file'] = str(Path(path).resolve())
    record['params_yaml'] = text
    try:
        figures = design_figures(doc)
    except (ValueError, ArithmeticError, KeyError, TypeError) as err:
        record['design_error'] = f'{type(err).__name__}: {err}'
        return record
    record['omega0'] = repr(figures['omega0'])
    record['omega0_source'] = figures['omega0_source']
    record['harmonics'] = str(figures['harmonics'])
    for joint, values in figures.items():
        if isinstance(values, dict):
            for key in ('Ms', 'Mp', 'Mn'):
                record[f'{joint}.{key}'] = f'{values[key]:.6g}' if values[key] is not None \
                    else 'inf'
    record['design'] = json.dumps(figures, sort_keys=True)
    return record


def recorded_arm(record: Mapping[str, str]) -> Any | None:
    """
    Return the arm geometry a run was recorded with, from its ``run_config`` record.

    Parameters
    ----------
    record
        The bag's ``run_config`` metadata (:func:`run_config_metadata`).

    Returns
    -------
    resonant_ctrl.kinematics.ArmGeometry | None
        The ik node's ``arm.*`` parameters (defaults where the params file is silent), or
        ``None`` when the record holds no params file.

    Raises
    ------
    ValueError
        If the recorded params file is not valid YAML or its ``arm.*`` values are invalid.

    """
    from resonant_ctrl.config import effective_values, parse_params
    from resonant_ctrl.params import arm_from

    text = record.get('params_yaml')
    if not text:
        return None
    return arm_from(effective_values(parse_params(text, 'the recorded params file'), 'ik'))
