"""
The launch file's lifecycle wiring, with ``launch`` and ``launch_ros`` stood in for.

launch and launch_ros have no wheels, so CI cannot run ``ros2 launch``. Here the launch file
is executed against small stand-ins of the classes it uses, which record their arguments, and
a few lines play launch's part: handlers are registered and unregistered, ``handle_once`` ones
handle one event, an ``EmitEvent(ChangeState)`` reaches the ``LifecycleNode`` actions its
matcher selects, and each node answers a transition with the two transition events
(``unconfigured -> configuring``, ``configuring -> inactive``) that rclpy publishes, matched as
launch_ros's ``OnStateTransition`` matches them (target, start and goal state). This checks
what the file asks for (which nodes are lifecycle nodes, with which parameters, which event
starts which transition) under that model of launch; that launch_ros does what the model says
was tried by hand with ``ros2 launch`` (docs/ros2.md#managed-nodes-ros2-lifecycle), not here.
"""

import sys
import types

from lifecycle_msgs.msg import Transition
import pytest
from support import ROOT
import yaml

LAUNCH_FILE = ROOT / 'launch' / 'tracking.launch.py'
#: The transition events rclpy publishes for a transition: (start, goal) on success.
EVENTS = {Transition.TRANSITION_CONFIGURE: [('unconfigured', 'configuring'),
                                            ('configuring', 'inactive')],
          Transition.TRANSITION_ACTIVATE: [('inactive', 'activating'),
                                           ('activating', 'active')]}
FAILED = {Transition.TRANSITION_CONFIGURE: [('unconfigured', 'configuring'),
                                            ('configuring', 'unconfigured')],
          Transition.TRANSITION_ACTIVATE: [('inactive', 'activating'),
                                           ('activating', 'errorprocessing'),
                                           ('errorprocessing', 'unconfigured')]}
LABELS = {Transition.TRANSITION_CONFIGURE: 'configure',
          Transition.TRANSITION_ACTIVATE: 'activate'}


class Recorded:

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class Node(Recorded):

    @property
    def name(self):
        return self.kwargs.get('name', self.kwargs['executable'])


class LifecycleNode(Node):
    pass


class OnStateTransition(Recorded):

    def matches(self, event):
        node, start, goal = event
        return (self.kwargs['target_lifecycle_node'] is node
                and self.kwargs['start_state'] == start and self.kwargs['goal_state'] == goal)


class LaunchConfiguration(Recorded):

    def perform(self, context):
        return context.launch_configurations[self.args[0]]


def _stand_ins():
    """Return the modules the launch file imports from launch, launch_ros and ament_index."""
    names = {
        'launch': ['LaunchDescription'],
        'launch.actions': ['DeclareLaunchArgument', 'EmitEvent', 'LogInfo', 'OpaqueFunction',
                           'RegisterEventHandler', 'SetEnvironmentVariable',
                           'UnregisterEventHandler'],
        'launch.event_handlers': ['OnProcessExit'],
        'launch.events': ['Shutdown'],
        'launch.substitutions': ['EnvironmentVariable'],
        'launch_ros': [], 'launch_ros.actions': [], 'launch_ros.event_handlers': [],
        'launch_ros.events': [], 'launch_ros.events.lifecycle': ['ChangeState'],
        'ament_index_python': [], 'ament_index_python.packages': []}
    modules = {}
    for module, classes in names.items():
        modules[module] = types.ModuleType(module)
        for name in classes:
            setattr(modules[module], name, type(name, (Recorded,), {}))
    modules['launch.events'].matches_action = lambda action: lambda node: node is action
    modules['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    modules['launch_ros.actions'].Node = Node
    modules['launch_ros.actions'].LifecycleNode = LifecycleNode
    modules['launch_ros.event_handlers'].OnStateTransition = OnStateTransition
    modules['ament_index_python.packages'].get_package_share_directory = lambda _: str(ROOT)
    return modules


class Launch:
    """The launch file's graph for some arguments, and launch's event handling, played."""

    def __init__(self, monkeypatch, tmp_path, **arguments):
        for name, module in _stand_ins().items():
            monkeypatch.setitem(sys.modules, name, module)
        scope = {'__file__': str(LAUNCH_FILE), '__name__': 'tracking_launch'}
        exec(compile(LAUNCH_FILE.read_text(), str(LAUNCH_FILE), 'exec'), scope)
        entities = scope['generate_launch_description']().args[0]
        declared = {e.args[0]: e.kwargs['default_value'] for e in entities
                    if type(e).__name__ == 'DeclareLaunchArgument'}
        assert set(arguments) <= set(declared)
        configurations = {name: value for name, value in declared.items()
                          if isinstance(value, str)}
        configurations.update({'domain_id': '0', 'bag': str(tmp_path / 'bag'), **arguments})
        context = types.SimpleNamespace(launch_configurations=configurations)
        graph = next(e for e in entities if type(e).__name__ == 'OpaqueFunction')
        self.actions = graph.kwargs['function'](context)
        self.nodes = {a.name: a for a in self.actions if isinstance(a, Node)}
        self.handlers = []
        self.requests = []  # (node, transition label), in the order asked
        self.logs = []
        self.shutdown = None
        self.fail = None  # (node, transition label) that fails

    def run(self):
        """Visit the actions in order, as launch does, with each event handled at once."""
        for action in self.actions:
            self._visit(action)

    def _visit(self, action):
        kind = type(action).__name__
        if kind == 'RegisterEventHandler':
            self.handlers.append(action.args[0])
        elif kind == 'UnregisterEventHandler':
            self.handlers.remove(action.args[0])  # launch raises for an unknown handler too
        elif kind == 'LogInfo':
            self.logs.append(action.kwargs['msg'])
        elif kind == 'EmitEvent':
            event = action.kwargs['event']
            if type(event).__name__ == 'Shutdown':
                self.shutdown = event.kwargs['reason']
            elif type(event).__name__ == 'ChangeState':
                self._change_state(event)

    def _change_state(self, event):
        targets = [n for n in self.nodes.values()
                   if isinstance(n, LifecycleNode) and event.kwargs['lifecycle_node_matcher'](n)]
        assert len(targets) == 1
        node, transition = targets[0], event.kwargs['transition_id']
        self.requests.append((node.name, LABELS[transition]))
        failed = self.fail == (node.name, LABELS[transition])
        for start, goal in (FAILED if failed else EVENTS)[transition]:
            matching = [h for h in self.handlers
                        if isinstance(h, OnStateTransition) and h.matches((node, start, goal))]
            for handler in matching:
                if handler.kwargs.get('handle_once'):
                    self.handlers.remove(handler)
                for entity in handler.kwargs['entities']:
                    self._visit(entity)


BRING_UP = [(name, transition) for transition in ('configure', 'activate')
            for name in ('controller', 'ik', 'trajectory', 'motor_sim')]


def test_launch_file_brings_the_loop_nodes_up_as_run_does(monkeypatch, tmp_path):
    launch = Launch(monkeypatch, tmp_path, domain_id='77', namespace='arm1', loops='1')
    kinds = {name: type(node).__name__ for name, node in launch.nodes.items()}
    assert kinds == {'trajectory': 'LifecycleNode', 'ik': 'LifecycleNode',
                     'controller': 'LifecycleNode', 'motor_sim': 'LifecycleNode',
                     'mcap_logger': 'Node'}
    for name, node in launch.nodes.items():
        assert node.kwargs['namespace'] == '/arm1'
        assert node.kwargs['additional_env']['ROS_DOMAIN_ID'] == '77'
        params = node.kwargs['parameters']
        if name == 'mcap_logger':
            assert len(params) == 1
            continue
        plan_file, unconfigured = params  # the plan's file, then autostart: false over it
        assert yaml.safe_load(open(unconfigured))[f'/**/{name}'] == {
            'ros__parameters': {'autostart': False}}
        assert yaml.safe_load(open(plan_file))[f'/**/{name}']['ros__parameters']['autostart']
    # launch_ros's own node joins the graph's domain: set before the first LifecycleNode.
    first = next(i for i, a in enumerate(launch.actions) if isinstance(a, LifecycleNode))
    set_env = {a.args[0]: a.args[1] for a in launch.actions[:first]
               if type(a).__name__ == 'SetEnvironmentVariable'}
    assert set_env['ROS_DOMAIN_ID'] == '77'
    launch.run()
    assert launch.requests == BRING_UP
    assert launch.logs == ['lifecycle: controller, ik, trajectory, motor_sim active']
    assert launch.shutdown is None
    # Nothing of the bring-up is left: a transition from outside starts no step again.
    assert [type(h).__name__ for h in launch.handlers] == ['OnProcessExit']


@pytest.mark.parametrize('fail', [('ik', 'configure'), ('motor_sim', 'activate')])
def test_launch_file_stops_when_a_transition_fails(monkeypatch, tmp_path, fail):
    launch = Launch(monkeypatch, tmp_path, loops='1')
    launch.fail = fail
    launch.run()
    assert launch.requests == BRING_UP[:BRING_UP.index(fail) + 1]
    assert launch.shutdown == f'{fail[0]}: {fail[1]} failed'
    assert not launch.logs[-1].endswith(' active')


@pytest.mark.parametrize('arguments', [{'compose': 'true'}, {'autostart': 'true'}])
def test_launch_file_can_let_the_nodes_start_themselves(monkeypatch, tmp_path, arguments):
    # compose:=true: the container's four nodes cannot be one LifecycleNode action; they
    # autostart. autostart:=true: plain nodes for all, as the file was before.
    launch = Launch(monkeypatch, tmp_path, loops='1', **arguments)
    assert not any(isinstance(n, LifecycleNode) for n in launch.nodes.values())
    assert all(len(n.kwargs['parameters']) == 1 for n in launch.nodes.values())
    if 'compose' in arguments:
        container = launch.nodes['container']
        assert container.kwargs['arguments'] == ['trajectory', 'ik', 'controller', 'motor_sim']
        assert 'name' not in container.kwargs
    launch.run()
    assert launch.requests == [] and launch.handlers[-1:] and launch.shutdown is None
