"""
Launch the tracking graph: trajectory, ik, controller, motor_sim and (with bag:=DIR) the logger.

    ros2 launch resonant_ctrl tracking.launch.py mode:=lockstep loops:=5 bag:=out/run1
    ros2 launch resonant_ctrl tracking.launch.py domain_id:=42
    ros2 launch resonant_ctrl tracking.launch.py namespace:=arm1 bag:=out/arm1
    ros2 launch resonant_ctrl tracking.launch.py compose:=true   # the four in one process
    ros2 launch resonant_ctrl tracking.launch.py live:=8765      # the live view (Foxglove)

The run's parameters are config/tracking.yaml (or config:=FILE) with the run's choices on top,
computed by the same code as ``resonant-ctrl run`` (resonant_ctrl.graph.plan). The launch
shuts down when the simulator has run ``loops`` loops (loops:=0 runs until Ctrl-C).

Namespaces: ``namespace:=arm1``, or this file included under ``PushROSNamespace('arm1')`` (the
two add up), runs the graph in ``/arm1``: its topics are ``/arm1/joint_states`` ..., and every
node remaps the absolute ``/clock`` and ``/diagnostics`` to ``/arm1/clock`` and
``/arm1/diagnostics``, so that graphs side by side in one ROS domain keep their own simulated
clock. The generated params file is keyed ``/**`` and ``/**/NODE`` and applies in any namespace.

As with ``resonant-ctrl run --domain-id``: the nodes run in ``domain_id`` (0..232; default the
environment's ``ROS_DOMAIN_ID``, else 0) and discover this host only
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` unless the environment says otherwise); see
docs/network.md.
"""

import os
from pathlib import Path
import tempfile

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import (DeclareLaunchArgument, EmitEvent, OpaqueFunction,
                            RegisterEventHandler, SetEnvironmentVariable)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import Node
from resonant_ctrl.graph.plan import (
    COMPOSED, graph_remaps, LOGGER, normalize_namespace, plan_graph)
from resonant_ctrl.graph.supervisor import LOGGER_STOP_TIMEOUT, STOP_TIMEOUT


def _domain_id(text):
    """Return the ``domain_id`` argument as an int in 0..232 (empty: 0, as ROS reads it)."""
    try:
        domain = int(text.strip() or '0')
    except ValueError:
        domain = -1
    if not 0 <= domain <= 232:
        raise ValueError(f'domain_id must be 0..232, got {text!r}')
    return domain


def _live_port(text):
    """Return the ``live`` argument as a port, or None (empty: no live view)."""
    if not text.strip():
        return None
    try:
        return int(text)
    except ValueError:
        raise ValueError(f'live must be a port 0..65535 (or empty), got {text!r}') from None


def _namespace(context):
    """Return the graph's namespace: a PushROSNamespace around this file, then ``namespace``."""
    pushed = context.launch_configurations.get('ros_namespace', '') or ''
    given = LaunchConfiguration('namespace').perform(context)
    return normalize_namespace(f'{pushed}/{given}')


def _graph(context, *args, **kwargs):
    config = LaunchConfiguration('config').perform(context)
    bag = LaunchConfiguration('bag').perform(context)
    namespace = _namespace(context)
    plan = plan_graph(Path(config), Path(tempfile.mkdtemp(prefix='resonant_ctrl_launch_')),
                      mode=LaunchConfiguration('mode').perform(context),
                      loops=int(LaunchConfiguration('loops').perform(context)),
                      bag=Path(bag) if bag else None,
                      domain_id=_domain_id(LaunchConfiguration('domain_id').perform(context)),
                      namespace=namespace,
                      compose=LaunchConfiguration('compose').perform(context).lower() in (
                          'true', '1', 'yes'),
                      live=_live_port(LaunchConfiguration('live').perform(context)),
                      live_params=LaunchConfiguration('live_params').perform(context).lower()
                      in ('true', '1', 'yes'))
    # The plan's environment decides the domain and the discovery range, as for run. The
    # namespace is given whole (absolute), so that a PushROSNamespace is not applied twice.
    # A composed process (compose:=true) is the container with its nodes as arguments; its
    # nodes keep their own names.
    nodes = {launch.name: Node(package='resonant_ctrl',
                               executable='container' if launch.members else launch.name,
                               arguments=list(launch.members),
                               **({} if launch.members else {'name': launch.name}),
                               namespace=plan.namespace, output='screen',
                               parameters=[str(plan.params_file)],
                               remappings=graph_remaps(plan.namespace),
                               # SIGINT, then as long as run waits before SIGTERM.
                               sigterm_timeout=str(LOGGER_STOP_TIMEOUT if launch.name == LOGGER
                                                   else STOP_TIMEOUT),
                               additional_env={
                                   key: launch.env[key] for key in (
                                       'ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE',
                                       'FASTDDS_DEFAULT_PROFILES_FILE',
                                       'FASTDDS_BUILTIN_TRANSPORTS') if key in launch.env})
             for launch in plan.nodes}
    simulator = nodes.get('motor_sim') or nodes[COMPOSED]
    stop = RegisterEventHandler(OnProcessExit(target_action=simulator,
                                              on_exit=[EmitEvent(event=Shutdown(
                                                  reason='simulation finished'))]))
    return list(nodes.values()) + [stop]


def generate_launch_description():
    """Declare the arguments and the graph."""
    share = get_package_share_directory('resonant_ctrl')
    return LaunchDescription([
        DeclareLaunchArgument('mode', default_value='lockstep',
                              description='lockstep or realtime'),
        DeclareLaunchArgument('loops', default_value='5',
                              description='trajectory loops to run; 0 = until Ctrl-C'),
        DeclareLaunchArgument('bag', default_value='',
                              description='record to this bag directory (empty: no logger)'),
        DeclareLaunchArgument('config',
                              default_value=os.path.join(share, 'config', 'tracking.yaml'),
                              description='ROS 2 params file'),
        DeclareLaunchArgument('compose', default_value='false',
                              description='true: trajectory, ik, controller and motor_sim in '
                                          'one process (the container), as run --compose'),
        DeclareLaunchArgument('live', default_value='',
                              description='serve the run live to Foxglove on this port (the '
                                          'live_view node, as run --live); empty: none'),
        DeclareLaunchArgument('live_params', default_value='false',
                              description="true: the live view's clients may set parameters "
                                          '(as run --live-params)'),
        DeclareLaunchArgument('namespace', default_value='',
                              description='ROS namespace of the graph, e.g. arm1 (added to a '
                                          'PushROSNamespace around this file); /clock and '
                                          '/diagnostics are remapped into it'),
        DeclareLaunchArgument('domain_id',
                              default_value=EnvironmentVariable('ROS_DOMAIN_ID',
                                                                default_value='0'),
                              description='ROS_DOMAIN_ID of the nodes, 0..232 (default: the '
                                          "environment's, else 0)"),
        SetEnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                               EnvironmentVariable('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                                   default_value='LOCALHOST')),
        OpaqueFunction(function=_graph),
    ])
