"""
Check a configuration before anything starts: params files, ``-p`` overrides, the whole run.

``resonant-ctrl run`` (and the launch file, through :func:`resonant_ctrl.graph.plan_graph`)
calls :func:`check_run_config` on the effective parameters: every node section and key must
be known, every value valid against its :class:`~resonant_ctrl.params.ParamSpec`, the
ellipse reachable along the whole path within the joint limits, the start pose within the
limits, the controllers designable, and, in lockstep, the sample times consistent. Each node
calls :func:`check_node_arguments` on its own command line before ``rclpy.init``. Every
problem raises :class:`ConfigError` with one message naming the file (or ``-p``), the node,
the key, the value and what is allowed. This module has no rclpy dependency.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any, Sequence

from resonant_ctrl.params import (
    arm_from, defaults, ellipse_from, JOINTS, NODE_PARAMETERS, ParamSpec, spec_table)
import yaml

#: Parameters every rclpy node has besides its own.
BUILTIN_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})
#: Params-file sections that apply to every node.
WILDCARD_SECTIONS = ('/**', '**')
#: ``--ros-args`` flags that take a value.
_VALUE_FLAGS = frozenset({'-p', '--param', '-r', '--remap', '--params-file', '-e', '--enclave',
                          '--log-level', '--log-config-file', '--log-file-name'})


class ConfigError(ValueError):
    """A configuration problem; the message names the source, the key, the value, the rule."""


# -- params files -----------------------------------------------------------------------------


def _check_lists(tree: Any, source: str, section: str, name: str = '') -> None:
    """Raise if a list mixes types: rcl refuses such a file (one type per sequence)."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            _check_lists(value, source, section, f'{name}.{key}' if name else str(key))
    elif isinstance(tree, list) and tree:
        kinds = {type(item).__name__ for item in tree}
        if len(kinds) > 1:
            hint = (' (write 0.0, not 0, in a list of numbers)'
                    if kinds == {'int', 'float'} else '')
            raise ConfigError(
                f'{source}: {section}: {name} = {tree!r} mixes '
                f'{" and ".join(sorted(kinds))} values; a ROS parameter list holds one '
                f'type{hint}')


def _yaml_problem(error: yaml.YAMLError) -> str:
    """Return a YAML error in one line: where, what, and in which construct."""
    mark = getattr(error, 'problem_mark', None)
    problem = getattr(error, 'problem', None)
    if mark is None or problem is None:
        return ' '.join(str(error).split())
    context = getattr(error, 'context', None)
    return (f'line {mark.line + 1}, column {mark.column + 1}: {problem}'
            + (f' ({context})' if context else ''))


def load_params_file(path: str | Path) -> dict[str, Any]:
    """
    Read a ROS 2 params file.

    Raises
    ------
    ConfigError
        If the file is missing, not YAML, not a mapping of node names to ``ros__parameters``,
        or has a list that mixes types (which rcl refuses).

    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as error:
        raise ConfigError(f'cannot read params file {path}: {error.strerror or error}') from None
    except UnicodeDecodeError:
        raise ConfigError(f'params file {path} is not a text file') from None
    return parse_params(text, f'params file {path}')


def parse_params(text: str, source: str) -> dict[str, Any]:
    """
    Parse the text of a ROS 2 params file (:func:`load_params_file` without the reading).

    Parameters
    ----------
    text
        The YAML.
    source
        How messages name it, e.g. ``'params file config/tracking.yaml'``.

    Raises
    ------
    ConfigError
        As :func:`load_params_file`.

    """
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as error:
        raise ConfigError(f'{source} is not valid YAML: {_yaml_problem(error)}') from None
    if not isinstance(data, dict):
        raise ConfigError(f'{source} must map node names to ros__parameters')
    for node, section in data.items():
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ConfigError(f'{source}: entry {node!r} must contain a ros__parameters mapping')
        if not isinstance(section['ros__parameters'] or {}, dict):
            raise ConfigError(f'{source}: {node}: ros__parameters must be a mapping')
        _check_lists(section['ros__parameters'] or {}, source, str(node))
    return data


def flatten(tree: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    """Return a nested parameter mapping with dotted names (``joint1: {K: 1}`` -> ``joint1.K``)."""
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def node_sections(node: str) -> tuple[str, ...]:
    """Return the params-file sections that apply to ``node``, lowest precedence first."""
    return WILDCARD_SECTIONS + (node, f'/{node}')


def node_parameters(data: dict[str, Any], node: str) -> dict[str, Any]:
    """Return the flat parameters a node gets from a params file (``/**`` then its own)."""
    values: dict[str, Any] = {}
    for key in node_sections(node):
        section = data.get(key)
        if section:
            values.update(flatten(section.get('ros__parameters') or {}))
    return values


def _unknown(source: str, section: str, name: str, known: Sequence[str], node: str) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    hint = f'; did you mean {close[0]!r}?' if close else ''
    return (f'{source}: {section}: unknown parameter {name!r}{hint} (the parameters of '
            f'{node} are listed in docs/parameters.md)')


def check_value(spec: ParamSpec, value: Any, source: str, section: str) -> Any:
    """Return ``value`` validated by ``spec``, or raise :class:`ConfigError` naming the source."""
    try:
        return spec.validate(value)
    except ValueError as error:
        raise ConfigError(f'{source}: {section}: {error}') from None


def check_sections(data: dict[str, Any], source: str,
                   nodes: dict[str, list[ParamSpec]] | None = None) -> None:
    """
    Check that every section and key is known and every value valid.

    Parameters
    ----------
    data
        Parsed params file (node name -> ``ros__parameters``).
    source
        How to name the origin in messages (``params file config/x.yaml``, ``-p``).
    nodes
        Node name -> specs (default: every node of the package).

    Raises
    ------
    ConfigError
        For an unknown section or key, or an invalid value.

    """
    nodes = NODE_PARAMETERS if nodes is None else nodes
    tables = {node: spec_table(specs) for node, specs in nodes.items()}
    for section, content in data.items():
        flat = flatten((content or {}).get('ros__parameters') or {})
        if section in WILDCARD_SECTIONS:
            for name, value in flat.items():
                owners = [node for node, table in tables.items() if name in table]
                if not owners and name not in BUILTIN_PARAMETERS:
                    known = sorted(set().union(*tables.values()))
                    raise ConfigError(_unknown(source, section, name, known, 'each node'))
                for node in owners:
                    check_value(tables[node][name], value, source, f'{section} ({node})')
            continue
        node = str(section).lstrip('/')
        if node not in tables:
            close = difflib.get_close_matches(node, list(tables), n=1)
            hint = f'; did you mean {close[0]!r}?' if close else ''
            raise ConfigError(f'{source}: unknown node section {section!r}{hint} (the nodes: '
                              f'{", ".join(tables)}, or /** for all)')
        for name, value in flat.items():
            spec = tables[node].get(name)
            if spec is None:
                if name in BUILTIN_PARAMETERS or name.startswith('qos_overrides.'):
                    continue
                raise ConfigError(_unknown(source, section, name, list(tables[node]), node))
            check_value(spec, value, source, section)


def effective_values(data: dict[str, Any], node: str) -> dict[str, Any]:
    """Return every parameter of ``node``: the defaults with the file's valid values on top."""
    specs = NODE_PARAMETERS[node]
    table = spec_table(specs)
    values = defaults(specs)
    for name, value in node_parameters(data, node).items():
        if name in table:
            values[name] = table[name].validate(value)
    return values


def set_parameter(data: dict[str, Any], node: str, name: str, value: Any) -> None:
    """Set a dotted parameter in ``node``'s section, nested as in a hand-written file."""
    tree = data.setdefault(node, {})
    if tree.get('ros__parameters') is None:
        tree['ros__parameters'] = {}
    tree = tree['ros__parameters']
    *groups, leaf = name.split('.')
    for group in groups:
        if not isinstance(tree.get(group), dict):
            tree.pop(group, None)
            tree[group] = {}
        tree = tree[group]
    tree[leaf] = value


def parse_overrides(assignments: Sequence[str]) -> dict[str, dict[str, Any]]:
    """
    Return ``-p`` assignments as ``{node: {name: value}}`` (``/**`` without a node).

    Parameters
    ----------
    assignments
        ``NODE:NAME:=VALUE`` or ``NAME:=VALUE`` (every node); VALUE is YAML.

    Raises
    ------
    ValueError
        For an assignment without ``:=`` or a value that is not YAML.

    """
    overrides: dict[str, dict[str, Any]] = {}
    for assignment in assignments:
        target, sep, text = assignment.partition(':=')
        node, _, name = target.rpartition(':')
        if not sep or not name:
            raise ValueError(f'-p {assignment}: expected NODE:NAME:=VALUE or NAME:=VALUE')
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ValueError(f'-p {assignment}: the value is not valid YAML: {error}') from None
        overrides.setdefault(node.lstrip('/') or '/**', {})[name] = value
    return overrides


def apply_overrides(data: dict[str, Any], overrides: dict[str, dict[str, Any]] | None,
                    source: str = '-p') -> None:
    """
    Check ``-p`` overrides (:func:`parse_overrides`) and set them in a params file's data.

    ``source`` names them in the error messages.

    Raises
    ------
    ConfigError
        For an unknown node or parameter, or a value out of its spec (the message names it).

    """
    if not overrides:
        return
    check_sections({node: {'ros__parameters': dict(values)}
                    for node, values in overrides.items()}, source)
    for node, values in overrides.items():
        for name, value in values.items():
            set_parameter(data, node, name, value)


# -- the graph as a whole ---------------------------------------------------------------------


def motor_bank(values: dict[str, Any]) -> Any:
    """Return the :class:`~resonant_ctrl.sim.motor.MotorBank` of motor_sim parameter values."""
    from resonant_ctrl.sim.motor import MotorBank, MotorModel
    counts = values['encoder_counts_per_rev'] or None
    return MotorBank([
        MotorModel(gain=values[f'{j}.K'], time_constant=values[f'{j}.T'],
                   gear_ratio=values[f'{j}.gear_ratio'], ts=values['ts'],
                   voltage_limit=values['voltage_limit'], encoder_counts_per_rev=counts,
                   noise_std=values['noise_std'], seed=values['seed'] + index)
        for index, j in enumerate(JOINTS)])


def start_joint_positions(values: dict[str, Any]) -> list[float]:
    """
    Return the simulator's start joint angles: the reference's start (by IK) unless configured.

    ``values`` are the motor_sim parameters; ``initial_offset`` is added.

    Raises
    ------
    UnreachableError
        If the start of the ellipse is out of the arm's reach or limits.

    """
    if values['use_initial_positions']:
        start = list(values['initial_positions'])
    else:
        ellipse, arm = ellipse_from(values), arm_from(values)
        start = [float(q) for q in arm.inverse(ellipse.state(0.0).position,
                                               elbow=values['arm.elbow'])]
    return [q + offset for q, offset in zip(start, values['initial_offset'])]


def bank_settings(values: dict[str, Any], omega0: float) -> Any:
    """Return the :class:`~resonant_ctrl.controller.bank.BankSettings` of controller values."""
    from resonant_ctrl.controller.bank import BankSettings, JointTuning
    return BankSettings(
        joints=tuple(JointTuning(K=values[f'{j}.K'], T=values[f'{j}.T'],
                                 gear_ratio=values[f'{j}.gear_ratio'],
                                 lam=values[f'{j}.lambda'],
                                 voltage_limit=values[f'{j}.voltage_limit']) for j in JOINTS),
        omega0=omega0, ts=values['ts'], method=values['method'],
        anti_windup=values['anti_windup'], harmonics=values['harmonics'])


def check_path(ellipse: Any, arm: Any, elbow: str, step: float, duration: float = 0.0) -> None:
    """
    Run the IK along the reference as the ik node will, one sample per ``step``.

    One period is enough for an unlimited run (the path is periodic); a shorter ``duration``
    is sampled up to its end.

    Raises
    ------
    UnreachableError
        Naming the time, the point and the reach or the joint limit it violates.

    """
    from resonant_ctrl.kinematics.arm import UnreachableError
    end = min(ellipse.period, duration) if duration > 0 else ellipse.period
    count = int(math.ceil(end / step)) + 1
    previous = q = None
    for k in range(count):
        t = min(k * step, end)
        previous = ellipse.state(t, previous)
        try:
            q = arm.inverse(previous.position, elbow=elbow, q_prev=q)
        except UnreachableError as error:
            raise type(error)(f'at t = {t:.4f} s: {error}') from None


def check_run_config(data: dict[str, Any], source: str, mode: str = 'lockstep',
                     duration: float = 0.0) -> None:
    """
    Check the effective parameters of a whole run before any process starts.

    Parameters
    ----------
    data
        The effective params file (the user's file with the run's choices on top).
    source
        How to name it in messages.
    mode
        ``lockstep`` or ``realtime``.
    duration
        Planned simulated time [s] (0 = unlimited).

    Raises
    ------
    ConfigError
        For the first problem found.

    """
    from resonant_ctrl.kinematics.arm import JointLimitError, UnreachableError
    check_sections(data, source)
    traj, ik = effective_values(data, 'trajectory'), effective_values(data, 'ik')
    sim, ctrl = effective_values(data, 'motor_sim'), effective_values(data, 'controller')
    shapes = {}
    for node, values in (('trajectory', traj), ('ik', ik), ('motor_sim', sim)):
        try:
            if node != 'ik':
                shapes[node, 'ellipse'] = ellipse_from(values)
            if node != 'trajectory':
                shapes[node, 'arm'] = arm_from(values)
        except ValueError as error:
            raise ConfigError(f'{source}: {node}: {error}') from None
    ellipse, arm = shapes['trajectory', 'ellipse'], shapes['ik', 'arm']
    try:
        check_path(ellipse, arm, ik['arm.elbow'], 1.0 / traj['rate'], duration)
    except JointLimitError as error:
        raise ConfigError(
            f'{source}: the path violates the joint limits (ik arm.lower_limits / '
            f'arm.upper_limits) along the ellipse of trajectory (ellipse.*): {error}') from None
    except UnreachableError as error:
        raise ConfigError(
            f'{source}: the ellipse of trajectory (ellipse.*) leaves the reach of the arm '
            f'of ik (arm.*): {error}') from None
    try:
        start = start_joint_positions(sim)
        shapes['motor_sim', 'arm'].check_limits(start)
    except UnreachableError as error:
        raise ConfigError(
            f'{source}: motor_sim: the start pose (initial_positions / use_initial_positions '
            f'/ initial_offset = {sim["initial_offset"]}, ellipse.*, arm.*) is not '
            f'allowed: {error}') from None
    if abs(ctrl['ts'] - sim['ts']) > 1e-12:
        raise ConfigError(
            f'{source}: controller ts = {ctrl["ts"]!r} differs from motor_sim ts = '
            f'{sim["ts"]!r}: the controllers are designed for the sample time of the motors')
    if abs(traj['rate'] * sim['ts'] - 1.0) > 1e-9:
        raise ConfigError(
            f'{source}: trajectory rate = {traj["rate"]!r} Hz must be 1 / motor_sim ts = '
            f'{1.0 / sim["ts"]:g} Hz: the reference stamps must be the simulation steps '
            '(lockstep) or the sample grid of the wall clock (realtime)')
    if mode == 'realtime':
        ahead = traj['lookahead_steps'] / traj['rate']
        if traj['publish_period'] >= ahead:
            raise ConfigError(
                f'{source}: trajectory publish_period = {traj["publish_period"]:g} s must be '
                f'shorter than lookahead_steps / rate = {ahead:g} s: references would arrive '
                'after their instant')
        from resonant_ctrl.scheduling import parse_cpus
        for node, values in (('trajectory', traj), ('ik', ik), ('controller', ctrl),
                             ('motor_sim', sim)):
            try:
                parse_cpus(values['cpus'])
            except ValueError as error:
                raise ConfigError(f'{source}: {node}: {error}') from None
    if mode == 'lockstep':
        if traj['lookahead_steps'] < sim['clock_every']:
            raise ConfigError(
                f'{source}: trajectory lookahead_steps = {traj["lookahead_steps"]} must be >= '
                f'motor_sim clock_every = {sim["clock_every"]}: the trajectory releases '
                'references only when /clock arrives, so the controller would wait for a '
                'setpoint that is never published')
    from resonant_ctrl.controller.bank import ControllerBank
    omega0 = ctrl['omega0'] if ctrl['omega0'] > 0 else ellipse.omega0
    try:
        ControllerBank(bank_settings(ctrl, omega0))
    except ValueError as error:
        raise ConfigError(f'{source}: controller: no valid design for omega0 = {omega0:.6g} '
                          f'rad/s: {error}') from None


# -- a node's own command line ----------------------------------------------------------------


def parse_ros_arguments(argv: Sequence[str]) -> tuple[list[str], list[str], str | None]:
    """
    Return the params files, the ``-p`` assignments and the ``__node`` remap of a command line.

    Only the parts inside ``--ros-args ... [--]`` count, as for rcl.
    """
    files: list[str] = []
    params: list[str] = []
    name = None
    inside = False
    items = list(argv)
    index = 0
    while index < len(items):
        item = items[index]
        index += 1
        if item == '--ros-args':
            inside = True
            continue
        if item == '--':
            inside = False
            continue
        if not inside or item not in _VALUE_FLAGS or index >= len(items):
            continue
        value = items[index]
        index += 1
        if item == '--params-file':
            files.append(value)
        elif item in ('-p', '--param'):
            params.append(value)
        elif item in ('-r', '--remap'):
            left, _, right = value.partition(':=')
            if left.rsplit(':', 1)[-1] in ('__node', '__name'):
                name = right
    return files, params, name


def check_node_arguments(node: str, specs: Sequence[ParamSpec], argv: Sequence[str]) -> str:
    """
    Check a node's params files and ``-p`` overrides before rclpy reads them.

    The node's own section must hold only its parameters; every value it would get (own
    section, ``/**``, ``-p``) must be valid. Sections of other nodes are not checked here.

    Returns
    -------
    str
        The node name (after a ``__node:=`` remap).

    Raises
    ------
    ConfigError
        Naming the file or the ``-p`` argument, the key, the value and what is allowed.

    """
    files, params, remapped = parse_ros_arguments(argv)
    node = remapped or node
    table = spec_table(specs)
    for path in files:
        data = load_params_file(path)
        own = {key: data[key] for key in node_sections(node) if key in data}
        for section in own:
            if section not in WILDCARD_SECTIONS:
                check_sections({section: own[section]}, f'params file {path}',
                               {section.lstrip('/'): list(specs)})
                continue
            flat = flatten(own[section].get('ros__parameters') or {})
            for name, value in flat.items():
                if name in table:
                    check_value(table[name], value, f'params file {path}', section)
    for assignment in params:
        target, sep, text = assignment.partition(':=')
        if not sep:
            raise ConfigError(f'-p {assignment}: expected NAME:=VALUE or NODE:NAME:=VALUE')
        owner, _, name = target.rpartition(':')
        if owner and owner.lstrip('/') != node:
            continue
        try:
            value = yaml.safe_load(text)
        except yaml.YAMLError as error:
            raise ConfigError(f'-p {assignment}: the value is not valid YAML: '
                              f'{_yaml_problem(error)}') from None
        spec = table.get(name)
        if spec is None:
            if name in BUILTIN_PARAMETERS or name.startswith('qos_overrides.'):
                continue
            raise ConfigError(_unknown(f'-p {assignment}', node, name, list(table), node))
        check_value(spec, value, f'-p {assignment}', node)
    return node
