"""
Launch the tracking graph: trajectory, ik, controller, motor_sim and (with bag:=DIR) the logger.

    ros2 launch resonant_ctrl tracking.launch.py mode:=lockstep loops:=5 bag:=out/run1
    ros2 launch resonant_ctrl tracking.launch.py domain_id:=42

The run's parameters are config/tracking.yaml (or config:=FILE) with the run's choices on top,
computed by the same code as ``resonant-ctrl run`` (resonant_ctrl.graph.plan). The launch
shuts down when the simulator has run ``loops`` loops (loops:=0 runs until Ctrl-C).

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
from resonant_ctrl.graph.plan import plan_graph


def _domain_id(text):
    """Return the ``domain_id`` argument as an int in 0..232 (empty: 0, as ROS reads it)."""
    try:
        domain = int(text.strip() or '0')
    except ValueError:
        domain = -1
    if not 0 <= domain <= 232:
        raise ValueError(f'domain_id must be 0..232, got {text!r}')
    return domain


def _graph(context, *args, **kwargs):
    config = LaunchConfiguration('config').perform(context)
    bag = LaunchConfiguration('bag').perform(context)
    plan = plan_graph(Path(config), Path(tempfile.mkdtemp(prefix='resonant_ctrl_launch_')),
                      mode=LaunchConfiguration('mode').perform(context),
                      loops=int(LaunchConfiguration('loops').perform(context)),
                      bag=Path(bag) if bag else None,
                      domain_id=_domain_id(LaunchConfiguration('domain_id').perform(context)))
    # The plan's environment decides the domain and the discovery range, as for run.
    nodes = {launch.name: Node(package='resonant_ctrl', executable=launch.name,
                               name=launch.name, output='screen',
                               parameters=[str(plan.params_file)],
                               additional_env={
                                   key: launch.env[key] for key in (
                                       'ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
             for launch in plan.nodes}
    stop = RegisterEventHandler(OnProcessExit(target_action=nodes['motor_sim'],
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
