"""
The launch plan of a run: which nodes, with which effective parameters and environment.

The effective parameters are the user's params file with the run's choices applied on top
(mode, sim time, duration from the number of loops, the bag path), written as one standard
ROS 2 params file that every node reads and the logger stores in the bag.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
import os
from pathlib import Path
import sys
from typing import Any

from resonant_ctrl.params import ELLIPSE, ellipse_from, MODES, spec_table
import yaml

#: Start order; the simulator starts last and is stopped first, the logger is stopped last.
GRAPH_NODES = ('trajectory', 'ik', 'controller', 'motor_sim')
LOGGER = 'mcap_logger'
#: Nodes that follow the simulator's /clock in lockstep mode.
SIM_TIME_NODES = ('trajectory', 'ik', 'controller')


@dataclass(frozen=True)
class NodeLaunch:
    """One node process: its name, command line and environment."""

    name: str
    command: list[str]
    env: dict[str, str] = field(repr=False)


@dataclass(frozen=True)
class GraphPlan:
    """Everything a run starts."""

    nodes: list[NodeLaunch]
    params_file: Path
    parameters: dict[str, Any]
    period: float
    loops: int
    duration: float
    mode: str
    bag: Path | None


def load_params_file(path: Path) -> dict[str, Any]:
    """
    Read a ROS 2 params file.

    Raises
    ------
    ValueError
        If the file is missing, not YAML, or not a mapping of node names to ``ros__parameters``.

    """
    try:
        text = Path(path).read_text()
    except OSError as error:
        raise ValueError(f'cannot read params file {path}: {error.strerror}') from None
    try:
        data = yaml.safe_load(text) or {}
    except yaml.YAMLError as error:
        raise ValueError(f'params file {path} is not valid YAML: {error}') from None
    if not isinstance(data, dict):
        raise ValueError(f'params file {path} must map node names to ros__parameters')
    for node, section in data.items():
        if not isinstance(section, dict) or 'ros__parameters' not in section:
            raise ValueError(
                f'params file {path}: entry {node!r} must contain a ros__parameters mapping')
    return data


def _flatten(tree: dict[str, Any], prefix: str = '') -> dict[str, Any]:
    flat = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def node_parameters(data: dict[str, Any], node: str) -> dict[str, Any]:
    """Return the flat parameters a node gets from a params file (``/**`` then its own)."""
    values: dict[str, Any] = {}
    for key in ('/**', node, f'/{node}'):
        section = data.get(key)
        if section:
            values.update(_flatten(section.get('ros__parameters') or {}))
    return values


def _set(data: dict[str, Any], node: str, name: str, value: Any) -> None:
    data.setdefault(node, {}).setdefault('ros__parameters', {})
    data[node]['ros__parameters'][name] = value


def trajectory_period(data: dict[str, Any]) -> float:
    """Return the period [s] of the ellipse the params file describes."""
    values = {spec.name: spec.default for spec in ELLIPSE}
    specs = spec_table(ELLIPSE)
    for name, value in node_parameters(data, 'trajectory').items():
        if name in specs:
            values[name] = specs[name].validate(value)
    return ellipse_from(values).period


def node_environment(domain_id: int | None) -> dict[str, str]:
    """Return the environment of the node processes."""
    env = dict(os.environ)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    # Discovery stays on this host unless the user chose otherwise.
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    prefix = sys.prefix
    if Path(prefix, 'share', 'rclpy').is_dir():  # ROS 2 from PyPI wheels in this environment
        paths = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
        if prefix not in paths:
            env['AMENT_PREFIX_PATH'] = os.pathsep.join([prefix] + paths)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    env.setdefault('RCUTILS_CONSOLE_OUTPUT_FORMAT', '[{severity}] {message}')
    return env


def plan_graph(config: Path, work_dir: Path, mode: str = 'lockstep', loops: int = 5,
               bag: Path | None = None, domain_id: int | None = None,
               overrides: dict[str, dict[str, Any]] | None = None) -> GraphPlan:
    """
    Build the launch plan of a run.

    Parameters
    ----------
    config
        The user's params file.
    work_dir
        Where the effective params file is written.
    mode
        ``lockstep`` or ``realtime``.
    loops
        Number of trajectory loops to run (0 = until stopped).
    bag
        Bag directory to record to, or None for no recording.
    domain_id
        ROS_DOMAIN_ID of the node processes (None: inherit).
    overrides
        Extra parameters per node name (``'/**'`` for all), applied last.

    Returns
    -------
    GraphPlan
        The processes to start.

    Raises
    ------
    ValueError
        For an unreadable params file, an unknown mode or a negative number of loops.

    """
    if mode not in MODES:
        raise ValueError(f'mode must be one of {", ".join(MODES)}; got {mode!r}')
    if loops < 0:
        raise ValueError(f'loops must be >= 0, got {loops}')
    data = copy.deepcopy(load_params_file(config))
    period = trajectory_period(data)
    ts = float(node_parameters(data, 'motor_sim').get('ts', 1e-3))
    # A whole number of steps, so that the simulator and the trajectory agree on the last one.
    duration = round(loops * period / ts) * ts
    clock_every = int(node_parameters(data, 'motor_sim').get('clock_every', 10))
    lookahead = int(node_parameters(data, 'trajectory').get('lookahead_steps', 50))
    if mode == 'lockstep' and lookahead < clock_every:
        raise ValueError(
            f'trajectory lookahead_steps = {lookahead} must be >= motor_sim clock_every = '
            f'{clock_every}: the trajectory releases references only when /clock arrives, so '
            'the controller would wait for a setpoint that is never published')
    _set(data, '/**', 'mode', mode)
    for node in SIM_TIME_NODES:
        _set(data, node, 'use_sim_time', mode == 'lockstep')
    _set(data, 'motor_sim', 'use_sim_time', False)
    _set(data, 'motor_sim', 'duration', duration)
    _set(data, 'trajectory', 'duration', duration)
    subscribers = 2 + (1 if bag is not None else 0)
    _set(data, 'motor_sim', 'wait_for_subscribers', subscribers)
    names = list(GRAPH_NODES)
    if bag is not None:
        _set(data, LOGGER, 'bag_path', str(bag))
        _set(data, LOGGER, 'use_sim_time', False)
        names.insert(0, LOGGER)
    for node, values in (overrides or {}).items():
        for name, value in values.items():
            _set(data, node, name, value)
    work_dir.mkdir(parents=True, exist_ok=True)
    params_file = work_dir / 'params.yaml'
    if bag is not None:
        _set(data, LOGGER, 'run_config', str(params_file))
    params_file.write_text(yaml.safe_dump(data, sort_keys=False))
    env = node_environment(domain_id)
    nodes = [NodeLaunch(name, [sys.executable, '-m', f'resonant_ctrl.nodes.{name}',
                               '--ros-args', '-r', f'__node:={name}',
                               '--params-file', str(params_file)], env)
             for name in names]
    return GraphPlan(nodes=nodes, params_file=params_file, parameters=data, period=period,
                     loops=loops, duration=duration, mode=mode, bag=bag)
