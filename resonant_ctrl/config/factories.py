"""
Parameter values to the library's objects: the path, the arm and the motor models.

The nodes (from their ROS parameters) and the run configuration (:mod:`resonant_ctrl.config.
run`, from a params file) build these objects from the same values through these functions,
so they agree by construction. The controller's and the simulator's settings, which take
several groups of values, are built by :class:`~resonant_ctrl.config.run.ControllerConfig` and
:class:`~resonant_ctrl.config.run.SimulatorConfig`. No rclpy here.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from resonant_ctrl.identification.excitation import Excitation, EXPERIMENTS
from resonant_ctrl.kinematics.arm import ArmGeometry
from resonant_ctrl.motor import MotorPlant
from resonant_ctrl.params import JOINTS, PATH_KIND_FIELDS, PATH_KINDS, SPEED_LAWS
from resonant_ctrl.trajectory import (
    Circle, ConstantSpeed, CosineSpeed, Lemniscate, Lissajous12, PathTrajectory, PlaneEllipse,
    RoundedRectangle)
from resonant_ctrl.trajectory.ellipse import Ellipse
from resonant_ctrl.trajectory.path_trajectory import RunTrajectory

__all__ = ['arm_from', 'ellipse_from', 'excitation_from', 'PATH_CLASSES', 'plants_from',
           'trajectory_from']


def plants_from(values: Mapping[str, Any]) -> tuple[MotorPlant, ...]:
    """Return the motor models ``jointN.K``, ``.T``, ``.gear_ratio`` of parameter values."""
    return tuple(MotorPlant(K=values[f'{j}.K'], T=values[f'{j}.T'],
                            gear_ratio=values[f'{j}.gear_ratio']) for j in JOINTS)


def ellipse_from(values: Mapping[str, Any]) -> Ellipse:
    """Return the :class:`~resonant_ctrl.trajectory.Ellipse` of the ellipse and path values."""
    return Ellipse(a=values['ellipse.semi_major'], b=values['ellipse.semi_minor'],
                   center=tuple(values['path.center']), yaw=values['path.yaw'],
                   speed=values['path.speed'], start_phase=values['path.start_phase'])


#: The fields every path and speed law takes from the shared placement and speed parameters.
_FIELD_PARAMETERS = {
    'center': 'path.center', 'yaw': 'path.yaw', 'rotation': 'path.yaw',
    'speed': 'path.speed', 'v0': 'path.speed', 'start_phase': 'path.start_phase',
    'normal': 'path.normal', 'amplitude': 'speed.amplitude', 'cycles': 'speed.harmonic'}
#: The path class of each ``path.kind``; its fields come from the parameters
#: :data:`resonant_ctrl.params.PATH_KIND_FIELDS` names.
PATH_CLASSES: dict[str, type] = {
    'ellipse': PlaneEllipse, 'plane_ellipse': PlaneEllipse, 'circle': Circle,
    'lemniscate': Lemniscate, 'rounded_rectangle': RoundedRectangle, 'lissajous': Lissajous12,
}


def trajectory_from(values: Mapping[str, Any]) -> RunTrajectory:
    """
    Return the tip trajectory the ``path.*``, ``ellipse.*`` and ``speed.*`` values describe.

    ``path.kind`` ellipse with ``speed.law`` constant is the
    :class:`~resonant_ctrl.trajectory.Ellipse` of :func:`ellipse_from` (the paper's run, bit
    for bit); every other choice a
    :class:`~resonant_ctrl.trajectory.path_trajectory.PathTrajectory` of the path (centred at
    ``path.center``, turned by ``path.yaw`` about ``path.normal``; ellipse: about +z)
    and the speed law (``path.speed`` its speed or mean level), started at
    ``path.start_phase``.

    Raises
    ------
    ValueError
        If the values do not describe a valid path (a field out of its range, a corner
        radius above half the width, ...): the message names ``path.kind`` and the parameter.

    """
    kind = values.get('path.kind', 'ellipse')
    law = values.get('speed.law', 'constant')
    try:
        if kind not in PATH_KINDS:
            raise ValueError(f'path.kind must be one of {", ".join(PATH_KINDS)}, got {kind!r}')
        if law not in SPEED_LAWS:
            raise ValueError(f'speed.law must be one of {", ".join(SPEED_LAWS)}, got {law!r}')
        if kind == 'ellipse' and law == 'constant':
            return ellipse_from(values)
        place: dict[str, Any] = {
            'center': tuple(values['path.center']), 'rotation': values['path.yaw'],
            'normal': (0.0, 0.0, 1.0) if kind == 'ellipse' else tuple(values['path.normal'])}
        fields = PATH_KIND_FIELDS[kind]
        path: Any = PATH_CLASSES[kind](**{field: values[name] for field, name in fields.items()},
                                       **place)
        speed = values['path.speed']
        speed_law: Any = (ConstantSpeed(v0=speed) if law == 'constant' else CosineSpeed(
            v0=speed, amplitude=values['speed.amplitude'], cycles=values['speed.harmonic']))
        phase = values['path.start_phase']
        if isinstance(path, PlaneEllipse):
            start = float(getattr(path, '_ellipse').arc_length(phase % (2 * math.pi)))
        else:
            start = phase / (2 * math.pi) * path.perimeter
        return PathTrajectory(path, speed_law, start)
    except ValueError as error:
        raise ValueError(_name_parameter(str(error), kind)) from None


def _name_parameter(message: str, kind: str) -> str:
    """Return a path library message with its field named as the parameter it comes from."""
    field, _, rest = message.partition(' ')
    base = field.split('[')[0]
    own = PATH_KIND_FIELDS.get(kind, {})
    name = own.get(base) or _FIELD_PARAMETERS.get(base)
    if name is not None:
        message = name + field[len(base):] + ' ' + rest
    return f'path.kind {kind}: {message}'


def arm_from(values: Mapping[str, Any]) -> ArmGeometry:
    """Return the :class:`~resonant_ctrl.kinematics.ArmGeometry` of the ``arm.*`` values."""
    return ArmGeometry(base_height=values['arm.base_height'], upper_arm=values['arm.upper_arm'],
                       forearm=values['arm.forearm'],
                       lower_limits=tuple(values['arm.lower_limits']),
                       upper_limits=tuple(values['arm.upper_limits']))


def excitation_from(values: Mapping[str, Any]) -> Excitation | None:
    """
    Return the experiment's excitation of the controller's values, or None (``none``).

    Raises
    ------
    ValueError
        If an amplitude is not below its joint's ``voltage_limit`` (the message names both).

    """
    name = values['experiment.kind']
    if name == 'none':
        return None
    amplitudes = [float(a) for a in values['experiment.amplitude']]
    for joint, amplitude in zip(JOINTS, amplitudes):
        limit = values[f'{joint}.voltage_limit']
        if not amplitude < limit:
            raise ValueError(f'experiment {name}: experiment.amplitude {amplitude:g} V of '
                             f'{joint} must be below {joint}.voltage_limit = {limit:g} V')
    return EXPERIMENTS[name](amplitudes, duration=values['experiment.duration'])
