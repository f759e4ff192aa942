"""
The launch plan of a run: which nodes, with which effective parameters and environment.

The effective parameters are the user's params file with the run's choices applied on top
(mode, sim time, duration from the number of loops, the bag path), written as one standard
ROS 2 params file that every node reads and the logger stores in the bag.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import os
from pathlib import Path
import shutil
import socket
import sys
import tempfile
from typing import Any

from resonant_ctrl.config import ConfigError, load_params_file, node_parameters
from resonant_ctrl.config.files import overrides_document
from resonant_ctrl.config.run import check_run, Layer, RunConfig
from resonant_ctrl.graph.environment import node_environment
from resonant_ctrl.params import GRAPH_ABSOLUTE_TOPICS, GRAPH_NODES, MODES
import yaml

__all__ = ['check_bag_path', 'ConfigError', 'GraphPlan', 'graph_remaps', 'load_params_file',
           'NodeLaunch', 'node_parameters', 'normalize_namespace', 'plan_graph']

#: Start order (GRAPH_NODES): the simulator starts last and is stopped first; the logger
#: starts first and is stopped last.
LOGGER = 'mcap_logger'
#: The live view's node (``run --live``): a Foxglove WebSocket server beside the graph.
LIVE_VIEW = 'live_view'
#: The default port of the live view (Foxglove's).
LIVE_PORT = 8765
#: Nodes that follow the simulator's /clock in lockstep mode.
SIM_TIME_NODES = ('trajectory', 'ik', 'controller')
#: The nodes a run may leave to be started elsewhere (``skip``; another host, docs/network.md):
#: the simulator and the logger drive and end the run, so they always run here.
SKIPPABLE_NODES = ('trajectory', 'ik', 'controller')
#: The process of a composed graph (``run --compose``), and its log format: each line names
#: its node, for the supervisor (:data:`resonant_ctrl.nodes.container.LOG_FORMAT`).
COMPOSED = 'graph'
COMPOSED_LOG_FORMAT = '[{name}] [{severity}] {message}'
#: Least free space on the bag's file system for ``resonant-ctrl run`` to start recording.
MIN_FREE_BYTES = 2**20
#: What a run of the default graph records per second of simulated time (measured: 1.5 MiB
#: for one 4.844 s loop, zstd), for the free-space warning.
BAG_BYTES_PER_SECOND = 330_000


@dataclass(frozen=True)
class NodeLaunch:
    """One process: its name, command line and environment, and the nodes it runs."""

    name: str
    command: list[str]
    env: dict[str, str] = field(repr=False)
    #: The graph's nodes in a composed process (:mod:`resonant_ctrl.nodes.container`); empty
    #: for a process of one node, ``name``.
    members: tuple[str, ...] = ()

    @property
    def node_names(self) -> tuple[str, ...]:
        """Return the names of the nodes this process runs."""
        return self.members or (self.name,)


@dataclass(frozen=True)
class GraphPlan:
    """Everything a run starts."""

    nodes: list[NodeLaunch]
    params_file: Path
    #: The params file's data (what every node reads).
    parameters: dict[str, Any]
    #: The run, typed.
    config: RunConfig
    #: The graph's namespace (``/`` for none).
    namespace: str
    period: float
    loops: int
    duration: float
    mode: str
    bag: Path | None
    #: Free space on the bag's file system at planning time [bytes] (0 without a bag).
    bag_free: int = 0
    #: The loop nodes are started unconfigured and brought up through their lifecycle
    #: services (:mod:`resonant_ctrl.graph.lifecycle`); False: they start as they are.
    managed: bool = False

    def bag_warning(self) -> str:
        """Return a warning if the bag will likely not fit on its file system, else ''."""
        need = self.duration * BAG_BYTES_PER_SECOND
        if self.bag is None or not self.duration or self.bag_free >= need:
            return ''
        return (f'only {self.bag_free / 2**20:.1f} MiB free for the bag {self.bag}; a run of '
                f'{self.duration:.1f} s records about {need / 2**20:.1f} MiB: the disk will '
                'fill up and the recording stop early')


def normalize_namespace(namespace: str) -> str:
    """
    Return a ROS namespace in absolute form (``''`` -> ``/``, ``arm1`` -> ``/arm1``).

    Raises
    ------
    ValueError
        If a token is not a valid ROS name (letters, digits and underscores, not starting
        with a digit).

    """
    tokens = [token for token in namespace.strip().strip('/').split('/') if token]
    for token in tokens:
        if not (token.replace('_', 'a').isalnum() and token.isascii()
                and not token[0].isdigit()):
            raise ValueError(f'namespace {namespace!r} is invalid: each part must be letters, '
                             'digits and underscores, not starting with a digit (e.g. arm1)')
    return '/' + '/'.join(tokens)


def graph_remaps(namespace: str) -> list[tuple[str, str]]:
    """
    Return the remappings that keep a namespaced graph to itself.

    Every node reads the absolute ``/clock`` (rclpy's time source) and publishes the absolute
    ``/diagnostics``; under a namespace both move into it (``/arm1/clock``), so that two graphs
    side by side in one ROS domain keep their own simulated clocks and their own diagnostics.
    """
    if namespace == '/':
        return []
    return [(topic, f'{namespace}{topic}') for topic in GRAPH_ABSOLUTE_TOPICS]


def check_bag_path(bag: Path) -> int:
    """
    Check that the bag directory can be created, before any process starts.

    Returns
    -------
    int
        The free space on its file system [bytes].

    Raises
    ------
    ValueError
        If ``bag`` exists, or its nearest existing parent is not a writable directory or has
        less than :data:`MIN_FREE_BYTES` free.

    """
    bag = Path(bag)
    if bag.exists() or bag.is_symlink():
        raise ValueError(f'bag {bag} already exists (a bag directory must be new)')
    parent = bag.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f'cannot create the bag {bag}: {parent} is not a directory')
    try:
        probe = tempfile.mkdtemp(prefix='.resonant_ctrl_probe_', dir=parent)
        os.rmdir(probe)
    except OSError as error:
        raise ValueError(f'cannot create the bag {bag}: {parent} is not writable '
                         f'({error.strerror or error})') from None
    free = shutil.disk_usage(parent).free
    if free < MIN_FREE_BYTES:
        raise ValueError(f'cannot record the bag {bag}: only {free / 2**20:.2f} MiB free on the '
                         f'file system of {parent} (at least {MIN_FREE_BYTES / 2**20:g} MiB '
                         'needed)')
    return free


def check_live_port(host: str, port: int) -> None:
    """
    Refuse a live view port that is taken, before anything starts.

    Raises
    ------
    ValueError
        If ``port`` is not 0..65535 or cannot be bound on ``host``.

    """
    if not 0 <= port <= 65535:
        raise ValueError(f'--live: port must be 0..65535 (0: any free one), got {port}')
    if port == 0:
        return
    with socket.socket(socket.AF_INET6 if ':' in host else socket.AF_INET) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server does
        try:
            probe.bind((host, port))
        except OSError as error:
            raise ValueError(f'--live: cannot serve on {host}:{port}: {error.strerror or error} '
                             '(another live view or foxglove_bridge? choose another port: '
                             '--live PORT)') from None


def plan_graph(config: Path, work_dir: Path, mode: str = 'lockstep', loops: int = 5,
               bag: Path | None = None, domain_id: int | None = None,
               overrides: dict[str, dict[str, Any]] | None = None,
               namespace: str = '/', skip: tuple[str, ...] = (),
               compose: bool = False, live: int | None = None,
               live_params: bool = False) -> GraphPlan:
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
    namespace
        The graph's ROS namespace (``/`` for none; :func:`normalize_namespace`).
    skip
        Nodes of :data:`SKIPPABLE_NODES` not to start, because they run elsewhere (another
        host): the params file keeps their sections, the other nodes wait for them as usual.
    compose
        Run the graph's nodes (those not skipped) in one process, :data:`COMPOSED` (the
        recorder stays in its own).
    live
        Start the live view (:mod:`resonant_ctrl.nodes.live_view`) on this port (0: any free
        one); None: no live view.
    live_params
        Let the live view's clients set parameters (``allow_parameters``).

    Returns
    -------
    GraphPlan
        The processes to start.

    Raises
    ------
    ValueError
        (:class:`~resonant_ctrl.config.ConfigError` for the configuration) for an unreadable
        or invalid params file or override, an unreachable path, an unknown mode, a negative
        number of loops, an invalid namespace, a node that cannot be skipped, or a bag
        directory that cannot be created; nothing is started.

    """
    if mode not in MODES:
        raise ValueError(f'mode must be one of {", ".join(MODES)}; got {mode!r}')
    if loops < 0:
        raise ValueError(f'loops must be >= 0, got {loops}')
    namespace = normalize_namespace(namespace)
    unknown = [name for name in skip if name not in SKIPPABLE_NODES]
    if unknown:
        raise ValueError(f'cannot skip {", ".join(unknown)}: only {", ".join(SKIPPABLE_NODES)} '
                         'may run elsewhere')
    # The file is read once; the run's duration depends on the period (-p may change it).
    given = Layer(f'params file {config}', load_params_file(config))
    user = [given] + ([Layer('-p', overrides_document(overrides))] if overrides else [])
    shape = RunConfig.from_layers(user)
    free = check_bag_path(bag) if bag is not None else 0
    # A whole number of steps, so that the simulator and the trajectory agree on the last one.
    duration = shape.steps(loops) * shape.ts
    params_file = work_dir / 'params.yaml'
    subscribers = 2 + (1 if bag is not None else 0)
    choices: dict[str, dict[str, Any]] = {
        '/**': {'mode': mode},
        'motor_sim': {'use_sim_time': False, 'duration': duration,
                      'wait_for_subscribers': subscribers},
        'trajectory': {'duration': duration, 'wait_for_subscribers': subscribers - 1}}
    for node in SIM_TIME_NODES:
        choices.setdefault(node, {})['use_sim_time'] = mode == 'lockstep'
    names = list(GRAPH_NODES)
    if bag is not None:
        choices[LOGGER] = {'bag_path': str(bag), 'use_sim_time': False,
                           'run_config': str(params_file)}
        names.insert(0, LOGGER)
    if live is not None:
        choices[LIVE_VIEW] = {'port': live, 'allow_parameters': live_params,
                              'tip_frame': shape.values('ik')['tip_frame']}
        names.append(LIVE_VIEW)
    run = RunConfig.from_layers(
        [given, Layer("the run's settings", overrides_document(choices))] + user[1:])
    check_run(run, duration)
    if live is not None:
        check_live_port(run.values(LIVE_VIEW)['host'], live)
    work_dir.mkdir(parents=True, exist_ok=True)
    data = run.document(names)
    params_file.write_text(yaml.safe_dump(data, sort_keys=False))
    env = node_environment(domain_id)
    ros_args = ['--ros-args']
    if namespace != '/':
        ros_args += ['-r', f'__ns:={namespace}']
    for topic, target in graph_remaps(namespace):
        ros_args += ['-r', f'{topic}:={target}']
    started = [name for name in names if name not in skip]
    composed = [name for name in started if compose and name in GRAPH_NODES]
    nodes = [NodeLaunch(name, [sys.executable, '-m', f'resonant_ctrl.nodes.{name}', *ros_args,
                               '-r', f'__node:={name}', '--params-file', str(params_file)], env)
             for name in started if name not in composed]
    if composed:
        nodes.append(NodeLaunch(
            COMPOSED, [sys.executable, '-m', 'resonant_ctrl.nodes.container', *composed,
                       *ros_args, '--params-file', str(params_file)],
            {**env, 'RCUTILS_CONSOLE_OUTPUT_FORMAT': COMPOSED_LOG_FORMAT},
            members=tuple(composed)))
    return GraphPlan(nodes=nodes, params_file=params_file, parameters=data, config=run,
                     namespace=namespace, period=run.period, loops=loops, duration=duration,
                     mode=run.mode, bag=bag, bag_free=free, managed=True)
