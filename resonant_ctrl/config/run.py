"""
The run configuration: one typed description of a whole run, read once and checked once.

:func:`load_run_config` reads a params file and the ``-p`` overrides into a frozen
:class:`RunConfig`; every consumer takes its values from it: the params file the nodes read
(:meth:`RunConfig.document`), the closed-loop simulation and the tuning
(:mod:`resonant_ctrl.study`), the design CLI's defaults and the recording's metadata
(:mod:`resonant_ctrl.config.record`). The quantities several nodes need
(:data:`~resonant_ctrl.params.SHARED_PARAMETERS`: the mode, ``ts``, the tip frame, the
tip path (``path.*``, ``ellipse.*``, ``speed.*``), the arm, the motor models) are declared
once, under ``/**``: a configuration that would give two nodes different values is refused
with a message naming both places.

The controller's and the simulator's settings are built here from parameter values, once, for
the run and for the nodes, which read the same values from ROS parameters:
:func:`bank_settings`, :func:`motor_bank`, :func:`start_joint_positions` (the path, the arm
and the motor models: :mod:`resonant_ctrl.config.factories`). No rclpy here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
from types import MappingProxyType
from typing import Any, Mapping, Sequence

from resonant_ctrl.config.factories import (
    arm_from, excitation_from, plants_from, trajectory_from)
from resonant_ctrl.config.files import (
    BUILTIN_PARAMETERS, check_sections, check_value, ConfigError, flatten, load_params_file,
    node_sections, overrides_document, parse_params, set_parameter)
from resonant_ctrl.controller.bank import BankSettings, ControllerBank, JointTuning
from resonant_ctrl.controller.friction import coulomb_voltages, DEFAULT_FRICTION_VELOCITY
from resonant_ctrl.identification.excitation import Excitation
from resonant_ctrl.kinematics.arm import ArmGeometry, Elbow, JointLimitError, UnreachableError
from resonant_ctrl.motor import MotorPlant
from resonant_ctrl.omega0 import resolve_omega0
from resonant_ctrl.params import (
    command_indices, defaults, GRAPH_NODES, JOINTS, NODE_PARAMETERS, PATH_KIND_PARAMETERS,
    SHARED_PARAMETERS, spec_table)
from resonant_ctrl.sim.motor import JointDrives, MotorBank, MotorModel
from resonant_ctrl.sim.rigid_body import RigidArmParameters
from resonant_ctrl.trajectory.ellipse import Ellipse
from resonant_ctrl.trajectory.path_trajectory import RunTrajectory

__all__ = ['bank_settings', 'check_run', 'ControllerConfig', 'Layer', 'load_run_config',
           'motor_bank', 'RunConfig', 'SimulatorConfig', 'start_joint_positions']


# -- parameter values -> the library's objects (the run and the nodes) -----------------------


@dataclass(frozen=True)
class ControllerConfig:
    """The controller node's tuning (its parameters besides the shared ones)."""

    lambdas: tuple[float, ...]
    voltage_limits: tuple[float, ...]
    #: The ``omega0`` parameter: > 0 fixes ω0, 0 takes the reference's (:func:`resolve_omega0`).
    omega0: float
    method: str
    harmonics: int
    anti_windup: str
    #: The Coulomb friction feedforward: each joint's estimate [V] (0 = off) and ``v_s``.
    friction_voltages: tuple[float, ...] = (0.0, 0.0, 0.0)
    friction_velocity: float = DEFAULT_FRICTION_VELOCITY
    friction_lead: float = 0.0
    #: Each joint's own smoothing velocity [rad/s] (0 = ``friction_velocity``) and the shape.
    friction_velocities: tuple[float, ...] = (0.0, 0.0, 0.0)
    friction_shape: str = 'tanh'
    #: The motor model the controllers are designed with, per joint, where it differs from
    #: the shared one (``jointN.design_K``, ``.design_T``; 0 = the shared value).
    design_gains: tuple[float, ...] = (0.0, 0.0, 0.0)
    design_time_constants: tuple[float, ...] = (0.0, 0.0, 0.0)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> ControllerConfig:
        """Return the tuning of the controller's parameter values."""
        return cls(lambdas=tuple(values[f'{j}.lambda'] for j in JOINTS),
                   voltage_limits=tuple(values[f'{j}.voltage_limit'] for j in JOINTS),
                   omega0=values['omega0'], method=values['method'],
                   harmonics=values['harmonics'], anti_windup=values['anti_windup'],
                   friction_voltages=tuple(values[f'{j}.friction_voltage'] for j in JOINTS),
                   friction_velocity=values['friction_velocity'],
                   friction_lead=values['friction_lead'],
                   friction_velocities=tuple(values[f'{j}.friction_velocity'] for j in JOINTS),
                   friction_shape=values['friction_shape'],
                   design_gains=tuple(values[f'{j}.design_K'] for j in JOINTS),
                   design_time_constants=tuple(values[f'{j}.design_T'] for j in JOINTS))

    def models(self, plants: Sequence[MotorPlant]) -> tuple[MotorPlant, ...]:
        """Return the motors as the controllers model them: ``plants`` with ``design_*``."""
        return tuple(MotorPlant(K=k or p.K, T=t or p.T, gear_ratio=p.gear_ratio)
                     for p, k, t in zip(plants, self.design_gains,
                                        self.design_time_constants))

    def settings(self, plants: Sequence[MotorPlant], ts: float, omega0: float) -> BankSettings:
        """Return the :class:`BankSettings` of these motors (as modelled), ts and ω0 [rad/s]."""
        plants = self.models(plants)
        return BankSettings(
            joints=tuple(JointTuning(plant=p, lam=lam, voltage_limit=limit,
                                     friction_voltage=friction, friction_velocity=width)
                         for p, lam, limit, friction, width in zip(
                             plants, self.lambdas, self.voltage_limits, self.friction_voltages,
                             self.friction_velocities)),
            omega0=omega0, ts=ts, method=self.method, anti_windup=self.anti_windup,
            harmonics=self.harmonics, friction_velocity=self.friction_velocity,
            friction_lead=self.friction_lead, friction_shape=self.friction_shape)


def bank_settings(values: Mapping[str, Any], omega0: float) -> BankSettings:
    """Return the :class:`BankSettings` of controller parameter values and ω0 [rad/s]."""
    return ControllerConfig.from_values(values).settings(plants_from(values), values['ts'],
                                                         omega0)


@dataclass(frozen=True)
class SimulatorConfig:
    """The simulator's plant, amplifier, sensor and start pose (besides the shared parameters)."""

    voltage_limit: float
    encoder_counts_per_rev: int
    noise_std: float
    seed: int
    #: The start joint angles, or None for the reference's start (by IK).
    initial_positions: tuple[float, ...] | None
    initial_offset: tuple[float, ...]
    #: The plant: ``linear`` (the paper's decoupled motors) or ``mujoco`` (the rigid arm).
    dynamics: str = 'linear'
    #: The rigid arm of ``mujoco`` (the ``rigid.*`` parameters).
    rigid: RigidArmParameters = field(default_factory=RigidArmParameters)

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> SimulatorConfig:
        """
        Return the simulator settings of motor_sim's parameter values.

        Raises
        ------
        ValueError
            If the ``rigid.*`` values are inconsistent (``rigid.link_wall`` thicker than
            ``rigid.link_radius``, a ``rigid.substep`` that does not divide ``ts``).

        """
        rigid = _rigid_parameters(values)
        if values['dynamics'] == 'mujoco':
            substeps = round(values['ts'] / rigid.substep)
            if substeps < 1 or abs(substeps * rigid.substep - values['ts']) > 1e-9 * values['ts']:
                raise ValueError(f'rigid.substep = {rigid.substep!r} s must divide ts = '
                                 f'{values["ts"]!r} s (ts / rigid.substep a whole number)')
        return cls(voltage_limit=values['voltage_limit'],
                   encoder_counts_per_rev=values['encoder_counts_per_rev'],
                   noise_std=values['noise_std'], seed=values['seed'],
                   initial_positions=(tuple(values['initial_positions'])
                                      if values['use_initial_positions'] else None),
                   initial_offset=tuple(values['initial_offset']),
                   dynamics=values['dynamics'], rigid=rigid)

    def motor_bank(self, plants: Sequence[MotorPlant], ts: float,
                   arm: ArmGeometry | None = None) -> JointDrives:
        """
        Return the simulated plant: the motors (seeded ``seed``, ``seed + 1``, ``seed + 2``).

        ``dynamics: linear`` gives a :class:`~resonant_ctrl.sim.motor.MotorBank`; ``mujoco``
        the same motors driving the rigid ``arm`` (required then), a
        :class:`~resonant_ctrl.sim.rigid_arm.RigidArmBank`.
        """
        motors = MotorBank([
            MotorModel(p, ts=ts, voltage_limit=self.voltage_limit,
                       encoder_counts_per_rev=self.encoder_counts_per_rev or None,
                       noise_std=self.noise_std, seed=self.seed + index)
            for index, p in enumerate(plants)])
        if self.dynamics == 'linear':
            return motors
        if arm is None:
            raise ValueError('dynamics: mujoco needs the arm geometry (arm.*)')
        from resonant_ctrl.sim.rigid_arm import RigidArmBank  # loads MuJoCo
        return RigidArmBank(motors.motors, arm, self.rigid)

    def friction_voltages(self, plants: Sequence[MotorPlant]) -> tuple[float, ...]:
        """
        Return the rigid arm's Coulomb friction as motor voltages [V], one per joint.

        The value of each joint's ``friction_voltage`` that compensates ``rigid.coulomb_friction``
        exactly (:func:`~resonant_ctrl.controller.friction.coulomb_voltages` with
        ``rigid.rotor_inertia``): the estimate of a perfectly identified arm.
        """
        return coulomb_voltages(self.rigid.coulomb_friction, plants, self.rigid.rotor_inertia)

    def start_positions(self, trajectory: RunTrajectory, arm: ArmGeometry,
                        elbow: Elbow) -> list[float]:
        """
        Return the start joint angles: the reference's start (by IK) unless configured.

        ``initial_offset`` is added.

        Raises
        ------
        UnreachableError
            If the start of the path is out of the arm's reach or limits.

        """
        if self.initial_positions is not None:
            start = list(self.initial_positions)
        else:
            start = [float(q) for q in arm.inverse(trajectory.state(0.0).position, elbow=elbow)]
        return [q + offset for q, offset in zip(start, self.initial_offset)]


def _rigid_parameters(values: Mapping[str, Any]) -> RigidArmParameters:
    """Return the rigid arm of motor_sim's ``rigid.*`` values (validated)."""
    try:
        return RigidArmParameters(
            link_density=values['rigid.link_density'], link_radius=values['rigid.link_radius'],
            link_wall=values['rigid.link_wall'], payload_mass=values['rigid.payload_mass'],
            gravity=values['rigid.gravity'],
            viscous_friction=tuple(values['rigid.viscous_friction']),
            coulomb_friction=tuple(values['rigid.coulomb_friction']),
            rotor_inertia=tuple(values['rigid.rotor_inertia']),
            substep=values['rigid.substep'])
    except ValueError as error:
        raise ValueError(f'rigid.{error}') from None


def motor_bank(values: Mapping[str, Any]) -> JointDrives:
    """Return the simulated plant of motor_sim parameter values (:class:`SimulatorConfig`)."""
    return SimulatorConfig.from_values(values).motor_bank(plants_from(values), values['ts'],
                                                          arm_from(values))


def start_joint_positions(values: Mapping[str, Any]) -> list[float]:
    """Return the start joint angles of motor_sim parameter values (:class:`SimulatorConfig`)."""
    return SimulatorConfig.from_values(values).start_positions(
        trajectory_from(values), arm_from(values), values['arm.elbow'])


# -- the run ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Layer:
    """One source of parameters: a params file, the ``-p`` overrides, the run's choices."""

    #: How messages name it (``params file config/tracking.yaml``, ``-p``).
    source: str
    #: Params-file data (section -> ``ros__parameters``).
    data: Mapping[str, Any]


def _layer_values(layer: Layer, node: str) -> list[tuple[str, str, Any]]:
    """Return ``(section, name, value)`` of what ``layer`` gives ``node``, in precedence order."""
    data = dict(layer.data)
    return [(section, name, value)
            for section in node_sections(data, node, relative=True)
            for name, value in flatten((data[section] or {}).get('ros__parameters') or {}).items()]


@dataclass(frozen=True)
class RunConfig:
    """
    A whole run, typed: the shared quantities, each node's tuning and every parameter.

    Build it with :func:`load_run_config` (or :meth:`from_layers`); it is checked on
    construction (every section, key and value, and the shared values agree); the run as a
    whole (reach, start pose, sample grid, design) is :func:`check_run`.
    """

    #: How messages name where it came from.
    source: str
    #: lockstep or realtime.
    mode: str
    #: The sample time of the motors, the controllers and the reference grid [s].
    ts: float
    #: The frame of the tip points.
    frame_id: str
    #: The tip reference (``path.kind``, ``speed.law``: :func:`~resonant_ctrl.params.
    #: trajectory_from`): ``state(t, previous)``, ``period``, ``omega0``, ``sample(t)``.
    trajectory: RunTrajectory
    arm: ArmGeometry
    #: IK branch.
    elbow: Elbow
    #: The motor model of each joint (behind its gear).
    plants: tuple[MotorPlant, ...]
    controller: ControllerConfig
    simulator: SimulatorConfig
    #: Every node's effective parameter values (defaults where the sources are silent).
    parameters: Mapping[str, Mapping[str, Any]]
    #: The sources, lowest precedence first.
    layers: tuple[Layer, ...]

    @classmethod
    def from_layers(cls, layers: Sequence[Layer]) -> RunConfig:
        """
        Merge and check parameter sources (lowest precedence first) into a configuration.

        Raises
        ------
        ConfigError
            For an unknown section or key, an invalid value, or a shared quantity that two
            nodes would get with different values (naming both places).

        """
        for layer in layers:
            check_sections(dict(layer.data), layer.source, validate=False)
        parameters: dict[str, dict[str, Any]] = {}
        origins: dict[str, dict[str, str]] = {}
        for node, specs in NODE_PARAMETERS.items():
            table = spec_table(specs)
            values, where = defaults(specs), {}
            for layer in layers:
                for section, name, value in _layer_values(layer, node):
                    if name in table:  # each value validated once, the message naming it
                        values[name] = check_value(table[name], value, layer.source, section)
                        where[name] = f'{layer.source}, section {section}'
            parameters[node] = values
            origins[node] = where
        _check_shared(parameters, origins)
        traj, ik = parameters['trajectory'], parameters['ik']
        ctrl, sim = parameters['controller'], parameters['motor_sim']
        try:
            trajectory, arm = trajectory_from(traj), arm_from(ik)
        except ValueError as error:
            raise ConfigError(f'{_describe(layers)}: {error}') from None
        return cls(
            source=_describe(layers),
            mode=sim['mode'], ts=sim['ts'], frame_id=ik['frame_id'], trajectory=trajectory,
            arm=arm,
            elbow=ik['arm.elbow'], plants=plants_from(sim),
            controller=ControllerConfig.from_values(ctrl),
            simulator=_simulator(sim, layers),
            parameters=MappingProxyType({node: MappingProxyType(values)
                                         for node, values in parameters.items()}),
            layers=tuple(layers))

    def __reduce__(self) -> tuple[Any, tuple[tuple[Layer, ...]]]:
        """
        Pickle as the layers it was merged from (the parameter maps are read-only views).

        Unpickling merges and checks them again (about 2 ms), which gives an equal
        configuration: the parallel sweeps (:func:`resonant_ctrl.study.tuning.sweep`) send
        it to worker processes and Dask workers this way.
        """
        return (RunConfig.from_layers, (self.layers,))

    def with_overrides(self, overrides: Mapping[str, Mapping[str, Any]],
                       source: str) -> RunConfig:
        """Return this configuration with ``{node: {name: value}}`` on top (``'/**'``: all)."""
        return RunConfig.from_layers(self.layers + (
            Layer(source, overrides_document({n: dict(v) for n, v in overrides.items()})),))

    @property
    def ellipse(self) -> Ellipse:
        """
        Return the reference when it is the paper's constant-speed ellipse.

        Raises
        ------
        ValueError
            For any other ``path.kind`` or ``speed.law``: use :attr:`trajectory`.

        """
        if not isinstance(self.trajectory, Ellipse):
            raise ValueError(f'{self.source}: the path is path.kind '
                             f'{self.path_kind} with speed.law {self.speed_law}, not the '
                             'constant-speed ellipse: use RunConfig.trajectory')
        return self.trajectory

    @property
    def controller_plants(self) -> tuple[MotorPlant, ...]:
        """Return the motors as the controllers model them (``jointN.design_K/T``)."""
        return self.controller.models(self.plants)

    @property
    def path_kind(self) -> str:
        """Return ``path.kind``."""
        return str(self.parameters['trajectory']['path.kind'])

    @property
    def speed_law(self) -> str:
        """Return ``speed.law``."""
        return str(self.parameters['trajectory']['speed.law'])

    @property
    def omega0(self) -> float:
        """Return the ω0 the controllers are designed for [rad/s] (:func:`resolve_omega0`)."""
        return resolve_omega0(self.controller.omega0, self.trajectory.omega0)

    @property
    def period(self) -> float:
        """Return the period of the tip path [s]."""
        return self.trajectory.period

    def bank_settings(self) -> BankSettings:
        """Return the three controllers' settings, designed for :attr:`omega0`."""
        return self.controller.settings(self.plants, self.ts, self.omega0)

    @property
    def excitation(self) -> Excitation | None:
        """Return the excitation of the identification experiment (None: a tracking run)."""
        return excitation_from(self.parameters['controller'])

    @property
    def excitation_start(self) -> float:
        """Return when the excitation starts after the first cycle [s]."""
        return float(self.parameters['controller']['experiment.start'])

    def motor_bank(self) -> JointDrives:
        """Return the simulated plant (``motor_sim``'s ``dynamics``)."""
        return self.simulator.motor_bank(self.plants, self.ts, self.arm)

    def start_positions(self) -> list[float]:
        """Return the simulator's start joint angles (:meth:`SimulatorConfig.start_positions`)."""
        return self.simulator.start_positions(self.trajectory, self.arm, self.elbow)

    def steps(self, loops: float) -> int:
        """Return the number of samples in ``loops`` periods (a whole number of steps)."""
        return int(round(loops * self.period / self.ts))

    def values(self, node: str) -> dict[str, Any]:
        """Return a copy of ``node``'s effective parameter values."""
        return dict(self.parameters[node])

    def document(self, nodes: Sequence[str] | None = None) -> dict[str, Any]:
        """
        Return the params file of the run: ``/**`` the shared values, then each node's own.

        The node sections are keyed ``/**/NODE``, so the file applies to the graph under any
        namespace; the parameters rclpy has besides ours (``use_sim_time``,
        ``qos_overrides.*``) that a source sets for a node are kept.
        """
        data: dict[str, Any] = {}
        for name in SHARED_PARAMETERS:
            holder = next(node for node in GRAPH_NODES if name in self.parameters[node])
            set_parameter(data, '/**', name, _plain(self.parameters[holder][name]))
        for node in nodes or NODE_PARAMETERS:
            key = f'/**/{node}'
            for name, value in self.parameters[node].items():
                if name not in SHARED_PARAMETERS:
                    set_parameter(data, key, name, _plain(value))
            for layer in self.layers:
                for _, name, value in _layer_values(layer, node):
                    if name in BUILTIN_PARAMETERS or name.startswith('qos_overrides.'):
                        set_parameter(data, key, name, value)
        return data


def _simulator(values: Mapping[str, Any], layers: Sequence[Layer]) -> SimulatorConfig:
    """Return motor_sim's :class:`SimulatorConfig`, a problem as a :class:`ConfigError`."""
    try:
        return SimulatorConfig.from_values(values)
    except ValueError as error:
        raise ConfigError(f'{_describe(layers)}: motor_sim: {error}') from None


def _describe(layers: Sequence[Layer]) -> str:
    """Return how messages name a configuration: its file, with what came on top."""
    if not layers:
        return 'the defaults'
    rest = [layer.source for layer in layers[1:]]
    return layers[0].source + (f' with {" and ".join(rest)}' if rest else '')


def _plain(value: Any) -> Any:
    """Return a parameter value as YAML writes it (lists, not tuples)."""
    return list(value) if isinstance(value, tuple) else value


def _check_shared(parameters: Mapping[str, Mapping[str, Any]],
                  origins: Mapping[str, Mapping[str, str]]) -> None:
    """Raise :class:`ConfigError` if two nodes would get a shared quantity differently."""
    for name in SHARED_PARAMETERS:
        holders = [node for node in GRAPH_NODES if name in parameters[node]]
        first = holders[0]
        for node in holders[1:]:
            mine, theirs = parameters[node][name], parameters[first][name]
            if mine == theirs:
                continue
            raise ConfigError(
                f'{name} is shared by {", ".join(holders[:-1])} and {holders[-1]} and must be '
                f'set once, under /** (or -p {name}:=VALUE): {first} gets {theirs!r} from '
                f'{origins[first].get(name, "the default")}, {node} gets {mine!r} from '
                f'{origins[node].get(name, "the default")}')


def load_run_config(path: str | os.PathLike[str],
                    overrides: Mapping[str, Mapping[str, Any]] | None = None,
                    choices: Mapping[str, Mapping[str, Any]] | None = None) -> RunConfig:
    """
    Read a params file and the ``-p`` overrides into a :class:`RunConfig`.

    Parameters
    ----------
    path
        The ROS 2 params file (config/tracking.yaml).
    overrides
        ``{node: {name: value}}`` of ``-p`` (:func:`~resonant_ctrl.config.files.parse_overrides`),
        applied last.
    choices
        The run's own settings (mode, duration, ...), applied between the file and ``-p``.

    Raises
    ------
    ConfigError
        For an unreadable file, an unknown key, an invalid value or a shared quantity set
        differently for two nodes; the message names the place.

    """
    layers = [Layer(f'params file {path}', load_params_file(path))]
    if choices:
        layers.append(Layer("the run's settings",
                            overrides_document({n: dict(v) for n, v in choices.items()})))
    if overrides:
        layers.append(Layer('-p', overrides_document({n: dict(v) for n, v in overrides.items()})))
    return RunConfig.from_layers(layers)


def run_config_from_text(text: str, source: str) -> RunConfig:
    """Return the :class:`RunConfig` of a params file's text (e.g. the one a bag stores)."""
    return RunConfig.from_layers([Layer(source, parse_params(text, source))])


def check_path(trajectory: RunTrajectory, arm: ArmGeometry, elbow: Elbow, step: float,
               duration: float = 0.0) -> None:
    """
    Run the IK along the reference as the ik node will, one sample per ``step``.

    One period is enough for an unlimited run (the path is periodic); a shorter ``duration``
    is sampled up to its end.

    Parameters
    ----------
    trajectory
        The tip reference (:attr:`RunConfig.trajectory`).
    arm, elbow
        The arm and its IK branch.
    step
        Sample step [s] (the reference's, ``1 / rate``).
    duration
        Planned simulated time [s]; 0 = unlimited.

    Raises
    ------
    UnreachableError
        Naming the time, the point and the reach or the joint limit it violates.

    """
    end = min(trajectory.period, duration) if duration > 0 else trajectory.period
    count = int(math.ceil(end / step)) + 1
    previous = q = None
    for k in range(count):
        t = min(k * step, end)
        previous = trajectory.state(t, previous)
        try:
            q = arm.inverse(previous.position, elbow=elbow, q_prev=q)
        except UnreachableError as error:
            raise type(error)(f'at t = {t:.4f} s: {error}') from None


def describe_path(values: Mapping[str, Any]) -> str:
    """Return how messages name the tip path of parameter values and what sets it."""
    kind = values['path.kind']
    names = ('path.center', 'path.yaw') + PATH_KIND_PARAMETERS[kind] + (
        'path.speed', 'path.start_phase', 'speed.law')
    if values['speed.law'] != 'constant':
        names += ('speed.amplitude', 'speed.harmonic')
    return f'the path (path.kind {kind}: {", ".join(names)})'


def check_run(config: RunConfig, duration: float = 0.0) -> None:
    """
    Check a whole run before any process starts.

    The tip path (``path.kind``) is reachable all along within the joint limits, the start pose
    within the limits, the reference grid is the sample grid, the realtime publishing is ahead of
    time, the CPU lists parse, and the controllers are designable.

    Parameters
    ----------
    config
        The run.
    duration
        Planned simulated time [s] (0 = unlimited).

    Raises
    ------
    ConfigError
        For the first problem found.

    """
    source = config.source
    traj, sim = config.parameters['trajectory'], config.parameters['motor_sim']
    try:
        excitation = config.excitation
    except ValueError as error:
        raise ConfigError(f'{source}: controller: {error}') from None
    if excitation is not None and duration > 0.0:
        end = config.excitation_start + excitation.duration
        if end > duration:
            raise ConfigError(
                f'{source}: controller: the run ends at {duration:.3f} s, before the '
                f'experiment {excitation.name} (experiment.start + experiment.duration = '
                f'{end:g} s): run more loops')
    path = describe_path(traj)
    try:
        check_path(config.trajectory, config.arm, config.elbow, 1.0 / traj['rate'], duration)
    except JointLimitError as error:
        raise ConfigError(
            f'{source}: the path violates the joint limits (arm.lower_limits / '
            f'arm.upper_limits) along {path}: {error}') from None
    except UnreachableError as error:
        raise ConfigError(
            f'{source}: {path} leaves the reach of the arm (arm.*): {error}') from None
    try:
        config.arm.check_limits(config.start_positions())
    except UnreachableError as error:
        raise ConfigError(
            f'{source}: motor_sim: the start pose (initial_positions / use_initial_positions '
            f'/ initial_offset = {sim["initial_offset"]}, {path}, arm.*) is not '
            f'allowed: {error}') from None
    if abs(traj['rate'] * config.ts - 1.0) > 1e-9:
        raise ConfigError(
            f'{source}: trajectory rate = {traj["rate"]!r} Hz must be 1 / ts = '
            f'{1.0 / config.ts:g} Hz: the reference stamps must be the simulation steps '
            '(lockstep) or the sample grid of the wall clock (realtime)')
    if config.mode == 'realtime':
        ahead = traj['lookahead_steps'] / traj['rate']
        if traj['publish_period'] >= ahead:
            raise ConfigError(
                f'{source}: trajectory publish_period = {traj["publish_period"]:g} s must be '
                f'shorter than lookahead_steps / rate = {ahead:g} s: references would arrive '
                'after their instant')
        from resonant_ctrl.scheduling import parse_cpus
        for node in GRAPH_NODES:
            try:
                parse_cpus(config.parameters[node]['cpus'])
            except ValueError as error:
                raise ConfigError(f'{source}: {node}: {error}') from None
    elif traj['lookahead_steps'] < sim['clock_every']:
        raise ConfigError(
            f'{source}: trajectory lookahead_steps = {traj["lookahead_steps"]} must be >= '
            f'motor_sim clock_every = {sim["clock_every"]}: the trajectory releases '
            'references only when /clock arrives, so the controller would wait for a '
            'setpoint that is never published')
    control = config.parameters['controller']
    try:
        command_indices(control['joint_names'], control['command_joints'])
    except ValueError as error:
        raise ConfigError(f'{source}: controller: {error}') from None
    try:
        ControllerBank(config.bank_settings())
    except ValueError as error:
        raise ConfigError(f'{source}: controller: no valid design for omega0 = '
                          f'{config.omega0:.6g} rad/s: {error}') from None
