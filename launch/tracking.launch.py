"""
Launch the tracking graph: trajectory, ik, controller, motor_sim and (with bag:=DIR) the logger.

    ros2 launch resonant_ctrl tracking.launch.py mode:=lockstep loops:=5 bag:=out/run1
    ros2 launch resonant_ctrl tracking.launch.py domain_id:=42
    ros2 launch resonant_ctrl tracking.launch.py namespace:=arm1 bag:=out/arm1
    ros2 launch resonant_ctrl tracking.launch.py compose:=true   # the four in one process
    ros2 launch resonant_ctrl tracking.launch.py live:=8765      # the live view (Foxglove)
    ros2 launch resonant_ctrl tracking.launch.py autostart:=true # the nodes start themselves

Lifecycle: trajectory, ik, controller and motor_sim are ``launch_ros`` ``LifecycleNode``
actions started with ``autostart:=false`` (unconfigured). This file configures each, then
activates each, by emitting ``ChangeState`` events, every step once the one before it has
ended (``OnStateTransition`` on the node's ``~/transition_event``), in the order of
``resonant-ctrl run`` (resonant_ctrl.graph.lifecycle.bring_up_steps): controller, ik,
trajectory, then motor_sim, the source of the states and of ``/clock``, last. A failed
transition (a configuration the node refuses) shuts the launch down. The launch process's own
ROS node, which sends the transitions and follows the events, joins the graph's domain and
transport (the file sets them in its environment). ``ros2 lifecycle get /controller`` shows
the states; ``ros2 lifecycle set`` works beside the launch. The recorder and the live view are
plain nodes.

``autostart:=true`` starts plain ``Node`` actions that configure and activate themselves, as
this file did before. ``compose:=true`` always does: the container is one process with four
nodes, and a ``LifecycleNode`` action is one node (it renames its process's node to its
``name`` and follows one ``transition_event``); the container brings its nodes up in the
graph's order (motor_sim last) before it spins.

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
from launch.actions import (DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction,
                            RegisterEventHandler, SetEnvironmentVariable,
                            UnregisterEventHandler)
from launch.event_handlers import OnProcessExit
from launch.events import matches_action, Shutdown
from launch.substitutions import EnvironmentVariable, LaunchConfiguration
from launch_ros.actions import LifecycleNode, Node
from launch_ros.event_handlers import OnStateTransition
from launch_ros.events.lifecycle import ChangeState
from lifecycle_msgs.msg import Transition
from resonant_ctrl.graph.lifecycle import (
    ACTIVATION_ORDER, bring_up_steps, TRANSITION_STATES, write_unconfigured_start)
from resonant_ctrl.graph.plan import (
    COMPOSED, graph_remaps, LOGGER, normalize_namespace, plan_graph)
from resonant_ctrl.graph.supervisor import LOGGER_STOP_TIMEOUT, STOP_TIMEOUT

#: The environment of the nodes that this file passes on (the plan's: domain, transport).
NODE_ENV = ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'FASTDDS_DEFAULT_PROFILES_FILE',
            'FASTDDS_BUILTIN_TRANSPORTS')
#: The lifecycle_msgs transition ids of the bring-up's transitions.
TRANSITION_IDS = {'configure': Transition.TRANSITION_CONFIGURE,
                  'activate': Transition.TRANSITION_ACTIVATE}


def _flag(text):
    """Return a boolean launch argument (``true``, ``1``, ``yes``: True)."""
    return text.strip().lower() in ('true', '1', 'yes')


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
                      compose=_flag(LaunchConfiguration('compose').perform(context)),
                      live=_live_port(LaunchConfiguration('live').perform(context)),
                      live_params=_flag(LaunchConfiguration('live_params').perform(context)))
    # The plan's environment decides the domain and the discovery range, as for run. The
    # namespace is given whole (absolute), so that a PushROSNamespace is not applied twice.
    # A composed process (compose:=true) is the container with its nodes as arguments; its
    # nodes keep their own names, and start themselves (autostart: see the module docstring).
    managed = not _flag(LaunchConfiguration('autostart').perform(context))
    unconfigured = ([str(write_unconfigured_start(plan.params_file))]
                    if managed and any(n.name in ACTIVATION_ORDER for n in plan.nodes) else [])
    nodes = {}
    for launch in plan.nodes:
        lifecycle = managed and launch.name in ACTIVATION_ORDER
        action = LifecycleNode if lifecycle else Node
        nodes[launch.name] = action(package='resonant_ctrl',
                                    executable='container' if launch.members else launch.name,
                                    arguments=list(launch.members),
                                    **({} if launch.members else {'name': launch.name}),
                                    namespace=plan.namespace, output='screen',
                                    parameters=[str(plan.params_file)] + (
                                        unconfigured if lifecycle else []),
                                    remappings=graph_remaps(plan.namespace),
                                    # SIGINT, then as long as run waits before SIGTERM.
                                    sigterm_timeout=str(LOGGER_STOP_TIMEOUT
                                                        if launch.name == LOGGER
                                                        else STOP_TIMEOUT),
                                    additional_env={key: launch.env[key] for key in NODE_ENV
                                                    if key in launch.env})
    simulator = nodes.get('motor_sim') or nodes[COMPOSED]
    stop = RegisterEventHandler(OnProcessExit(target_action=simulator,
                                              on_exit=[EmitEvent(event=Shutdown(
                                                  reason='simulation finished'))]))
    lifecycle_nodes = {name: action for name, action in nodes.items()
                       if isinstance(action, LifecycleNode)}
    if not lifecycle_nodes:
        return list(nodes.values()) + [stop]
    # launch_ros's own node (the ChangeState client, the transition_event subscriber) is
    # created in this process when the first LifecycleNode starts: in the graph's domain and
    # transport, set here before it.
    env = next(launch.env for launch in plan.nodes if launch.name in lifecycle_nodes)
    own = [SetEnvironmentVariable(key, env[key]) for key in NODE_ENV if key in env]
    # The handlers first, then the nodes (whose actions take the ChangeState events), then
    # the first event, as launch_ros's lifecycle examples do.
    handlers, first = _bring_up(lifecycle_nodes)
    return own + handlers + list(nodes.values()) + [stop, first]


def _change_state(node, transition):
    """Return the event that asks the LifecycleNode action ``node`` for ``transition``."""
    return EmitEvent(event=ChangeState(lifecycle_node_matcher=matches_action(node),
                                       transition_id=TRANSITION_IDS[transition]))


def _bring_up(nodes):
    """
    Return the handlers that configure, then activate, the LifecycleNode actions ``nodes``.

    And the event that starts it, to emit after the nodes. As ``resonant-ctrl run`` does
    (bring_up_steps: motor_sim last), each step once the one before it has ended: each
    ``ChangeState`` after the first is emitted by an ``OnStateTransition`` on the end of the
    step before. A step that ends in its failure state (or in errorprocessing) shuts the
    launch down. Every handler is handled once, and a step's failure handlers are removed
    when it succeeds, so that a transition from outside (``ros2 lifecycle set``) starts
    nothing.
    """
    steps = bring_up_steps(list(nodes))
    actions = []
    for index, (name, transition) in enumerate(steps):
        start, goal, failed = TRANSITION_STATES[transition]
        stop = [LogInfo(msg=f'lifecycle: {name} {transition} failed: stopping the launch'),
                EmitEvent(event=Shutdown(reason=f'{name}: {transition} failed'))]
        failures = [OnStateTransition(target_lifecycle_node=nodes[name], start_state=start,
                                      goal_state=end, handle_once=True, entities=stop)
                    for end in (failed, 'errorprocessing')]
        if index + 1 < len(steps):
            then = [_change_state(nodes[steps[index + 1][0]], steps[index + 1][1])]
        else:
            then = [LogInfo(msg=f'lifecycle: {", ".join(n for n, _ in steps[len(nodes):])} '
                                'active')]
        success = OnStateTransition(
            target_lifecycle_node=nodes[name], start_state=start, goal_state=goal,
            handle_once=True,
            entities=[UnregisterEventHandler(handler) for handler in failures] + then)
        actions += [RegisterEventHandler(handler) for handler in failures + [success]]
    return actions, _change_state(nodes[steps[0][0]], steps[0][1])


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
        DeclareLaunchArgument('autostart', default_value='false',
                              description='true: the loop nodes configure and activate '
                                          'themselves (plain nodes); false: this file drives '
                                          'their lifecycle (configure, then activate, '
                                          'motor_sim last)'),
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
