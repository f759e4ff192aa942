"""
Every node parameter in one table: name, default, unit, range and description.

The nodes declare their parameters from these specs (with ``ParameterDescriptor`` ranges), the
on-set-parameters callbacks validate with :meth:`ParamSpec.validate`, ``config/*.yaml`` holds
the same defaults, and docs/parameters.md is generated from :func:`parameters_markdown`.
This module has no rclpy dependency.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Sequence

from resonant_ctrl.bag.qos import INPUT_QOS
from resonant_ctrl.controller.design import MAX_HARMONICS
from resonant_ctrl.controller.discrete import ANTI_WINDUP_MODES
from resonant_ctrl.controller.discretize import METHODS
from resonant_ctrl.controller.friction import DEFAULT_FRICTION_VELOCITY, FRICTION_SHAPES
from resonant_ctrl.motor import PAPER_GEAR_RATIOS, PAPER_K, PAPER_T
from resonant_ctrl.omega0 import OMEGA0_MAX

JOINTS = ('joint1', 'joint2', 'joint3')
MODES = ('lockstep', 'realtime')


@dataclass(frozen=True)
class ParamSpec:
    """
    One parameter: its default fixes the type (float, int, str, bool or list of float).

    Attributes
    ----------
    name
        Parameter name, dotted for groups (``joint1.lambda``).
    default
        Default value.
    description
        One line for users.
    unit
        Unit, or '' for none.
    low, high
        Inclusive numeric bounds (each element for a list), or None.
    choices
        Allowed strings, for string parameters.
    length
        Required length for a list parameter, or None.
    read_only
        Whether it may change only at start-up.
    exclusive_low
        Whether ``low`` itself is excluded (strictly greater than ``low``).

    """

    name: str
    default: Any
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = ()
    length: int | None = None
    read_only: bool = False
    exclusive_low: bool = False

    @property
    def kind(self) -> type:
        """Return the Python type of the parameter (``list`` for float arrays)."""
        return type(self.default)

    def allowed(self) -> str:
        """Return a short human description of the allowed values."""
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        kind = {float: 'a finite number', int: 'an integer', bool: 'true or false',
                str: 'a string', list: f'a list of {self.length or "any number of"} numbers',
                }[self.kind]
        bounds = []
        if self.low is not None:
            bounds.append(f'{">" if self.exclusive_low else ">="} {self.low:g}')
        if self.high is not None:
            bounds.append(f'<= {self.high:g}')
        return kind + (' ' + ' and '.join(bounds) if bounds else '') + (
            f' [{self.unit}]' if self.unit else '')

    def validate(self, value: Any) -> Any:
        """
        Return ``value`` converted to the parameter's type, or raise ``ValueError``.

        The message names the parameter, the value and what is allowed.
        """
        def fail() -> None:
            raise ValueError(f'{self.name} = {value!r} is invalid: must be {self.allowed()}')

        kind = self.kind
        if kind is bool:
            if not isinstance(value, bool):
                fail()
            return value
        if kind is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                fail()
            return value
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int):
                fail()
            self._check_bounds(value, fail)
            return value
        if kind is float:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                fail()
            number = float(value)
            if not math.isfinite(number):
                fail()
            self._check_bounds(number, fail)
            return number
        if not isinstance(value, (list, tuple)) or (self.length and len(value) != self.length):
            fail()
        numbers = []
        for item in value:
            if isinstance(item, bool) or not isinstance(item, (int, float)):
                fail()
            number = float(item)
            if not math.isfinite(number):
                fail()
            self._check_bounds(number, fail)
            numbers.append(number)
        return numbers

    def _check_bounds(self, number: float, fail: Any) -> None:
        if self.low is not None and (number < self.low or (self.exclusive_low
                                                           and number == self.low)):
            fail()
        if self.high is not None and number > self.high:
            fail()


@dataclass(frozen=True)
class StringListSpec(ParamSpec):
    """A parameter holding a list of strings (``ParamSpec`` lists hold numbers)."""

    def allowed(self) -> str:
        """Return a short human description of the allowed values."""
        return 'a list of strings'

    def validate(self, value: Any) -> Any:
        """Return ``value`` as a list of non-empty strings, or raise ``ValueError``."""
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(item, str) and item.strip() for item in value):
            raise ValueError(f'{self.name} = {value!r} is invalid: must be {self.allowed()} '
                             '(non-empty)')
        return [item.strip() for item in value]


@dataclass(frozen=True)
class JointNamesSpec(StringListSpec):
    """Three distinct joint names (a list of strings of ``length`` 3)."""

    def allowed(self) -> str:
        """Return a short human description of the allowed values."""
        return 'a list of 3 distinct joint names'

    def validate(self, value: Any) -> Any:
        """Return ``value`` as a list of three distinct names, or raise ``ValueError``."""
        names = super().validate(value)
        if len(names) != 3 or len(set(names)) != 3:
            raise ValueError(f'{self.name} = {value!r} is invalid: must be {self.allowed()}')
        return names


def _joint_plant_specs() -> list[ParamSpec]:
    specs = []
    for joint, ratio in zip(JOINTS, PAPER_GEAR_RATIOS):
        specs += [
            ParamSpec(f'{joint}.K', PAPER_K, f'{joint} motor gain K of K/(s(Ts+1))', 'rad/(V s)',
                      low=1e-6, high=1e6),
            ParamSpec(f'{joint}.T', PAPER_T, f'{joint} motor time constant T', 's',
                      low=0.0, high=10.0, exclusive_low=True),
            ParamSpec(f'{joint}.gear_ratio', ratio, f'{joint} gear ratio N = motor/joint angle',
                      low=0.0, high=1e5, exclusive_low=True),
        ]
    return specs


MODE = ParamSpec('mode', 'lockstep',
                 'lockstep: the simulator owns time and waits for each command; realtime: '
                 'the simulated arm lives on the wall clock, commands applied when they arrive',
                 choices=MODES, read_only=True)
FRAME = ParamSpec('frame_id', 'base_link', 'frame of the tip points', read_only=True)


def _future_tolerance(what: str) -> ParamSpec:
    return ParamSpec('future_tolerance', 0.1, f'a {what} stamped further than this ahead of '
                     'both the last accepted stamp and the node clock is dropped (from the '
                     'future); stamps older than the last accepted one are dropped (out of '
                     'order)', 's', low=0.0, high=3600.0, read_only=True)


def _diagnostics_period(what: str) -> ParamSpec:
    return ParamSpec('diagnostics_period', 1.0, f'period of the /diagnostics {what}', 's',
                     low=0.01, high=60.0, read_only=True)


ELLIPSE = [
    ParamSpec('ellipse.semi_major', 0.2, 'semi-major axis a (path.kind ellipse and '
              'plane_ellipse)', 'm', low=0.0, high=5.0, exclusive_low=True),
    ParamSpec('ellipse.semi_minor', 0.1, 'semi-minor axis b (<= a) (path.kind ellipse and '
              'plane_ellipse)', 'm', low=0.0, high=5.0, exclusive_low=True),
]

#: The ``path.kind`` values: the curve of the tip (:func:`trajectory_from`, docs/paths.md).
PATH_KINDS = ('ellipse', 'plane_ellipse', 'circle', 'lemniscate', 'rounded_rectangle',
              'lissajous')
#: The ``speed.law`` values.
SPEED_LAWS = ('constant', 'cosine')

PATH = [
    ParamSpec('path.kind', 'ellipse', 'the tip path: ellipse = the horizontal ellipse of '
              'ellipse.semi_major and semi_minor (the paper one); plane_ellipse = the same '
              'semi-axes in the plane of path.normal; circle, lemniscate (figure eight), '
              'rounded_rectangle (straight edges and quarter circles), lissajous (1:2 '
              'Lissajous curve) by path.<kind>.*; '
              'each centred at path.center, turned by path.yaw about path.normal '
              '(docs/paths.md)', choices=PATH_KINDS),
    ParamSpec('path.center', [0.0, 0.5, 0.2], 'centre (x, y, z) of the path in the base '
              'frame, every path.kind; path.kind ellipse lies in the plane z = center[2] '
              '(formerly ellipse.center)', 'm', low=-10.0, high=10.0, length=3),
    ParamSpec('path.yaw', 0.0, 'rotation of the path about its plane normal (path.kind '
              'ellipse: of the major axis about z), every path.kind (formerly ellipse.yaw)',
              'rad', low=-math.pi, high=math.pi),
    ParamSpec('path.speed', 0.2, 'tip speed along the path: speed.law constant: the '
              'speed; cosine: its mean level v0 (formerly ellipse.speed)', 'm/s', low=0.0,
              high=10.0, exclusive_low=True),
    ParamSpec('path.start_phase', 0.0, 'where the tip is at t = 0: path.kind ellipse and '
              'plane_ellipse: the parametric angle from the +a end of the major axis; the '
              'other kinds: the loop angle 2 pi s / perimeter from their start point (formerly '
              'ellipse.start_phase)', 'rad', low=-2 * math.pi, high=2 * math.pi),
    ParamSpec('path.normal', [0.0, 0.0, 1.0], 'normal of the plane of the path (any non-zero '
              'vector, normalised; the loop turns counter-clockwise about it), every path.kind '
              'but ellipse (horizontal)', low=-1.0, high=1.0, length=3),
    ParamSpec('path.circle.radius', 0.1, 'path.kind circle: radius', 'm', low=0.0, high=5.0,
              exclusive_low=True),
    ParamSpec('path.lemniscate.half_length', 0.2, 'path.kind lemniscate: half-length of the '
              'Bernoulli lemniscate along the local u axis (the lobes are half_length / '
              '(2 sqrt 2) high)', 'm', low=0.0, high=5.0, exclusive_low=True),
    ParamSpec('path.rounded_rectangle.length', 0.3, 'path.kind rounded_rectangle: overall '
              'extent along the local u axis', 'm', low=0.0, high=10.0, exclusive_low=True),
    ParamSpec('path.rounded_rectangle.width', 0.2, 'path.kind rounded_rectangle: overall '
              'extent along the local w axis', 'm', low=0.0, high=10.0, exclusive_low=True),
    ParamSpec('path.rounded_rectangle.corner_radius', 0.05, 'path.kind rounded_rectangle: '
              'radius of the corners, <= min(length, width) / 2 (the curvature jumps between '
              '0 and 1 / corner_radius)', 'm', low=0.0, high=5.0, exclusive_low=True),
    ParamSpec('path.lissajous.a', 0.2, 'path.kind lissajous: amplitude a of (a sin t, '
              'b sin(2t + phase)) along the local u axis', 'm', low=0.0, high=5.0,
              exclusive_low=True),
    ParamSpec('path.lissajous.b', 0.1, 'path.kind lissajous: amplitude b along the local w '
              'axis', 'm', low=0.0, high=5.0, exclusive_low=True),
    ParamSpec('path.lissajous.phase', 0.0, 'path.kind lissajous: phase of the second '
              'harmonic, |cos phase| >= 0.05 (0 = a figure eight)', 'rad', low=-math.pi,
              high=math.pi),
    ParamSpec('speed.law', 'constant', 'tip speed along the path: constant = path.speed; '
              'cosine = path.speed (1 + speed.amplitude cos(2 pi speed.harmonic s / '
              'perimeter)), period perimeter / (path.speed sqrt(1 - amplitude^2))',
              choices=SPEED_LAWS),
    ParamSpec('speed.amplitude', 0.3, 'speed.law cosine: relative swing a of the speed',
              low=-0.99, high=0.99),
    ParamSpec('speed.harmonic', 1, 'speed.law cosine: speed cycles k per loop', low=1,
              high=20),
]

#: Parameters renamed, old name -> new: a params file, a ``-p`` or a recorded run that uses an
#: old name is read as the new one, with a warning (:func:`resonant_ctrl.config.files.
#: rename_deprecated`); so does a node started by hand, whose command line is renamed before
#: rclpy reads it (:func:`resonant_ctrl.config.node_args.rename_deprecated_arguments`).
DEPRECATED_NAMES: dict[str, str] = {
    'ellipse.center': 'path.center', 'ellipse.yaw': 'path.yaw',
    'ellipse.speed': 'path.speed', 'ellipse.start_phase': 'path.start_phase'}

#: Each ``path.kind``: the fields of its path class and the parameter each is read from (the
#: class: :data:`resonant_ctrl.config.factories.PATH_CLASSES`). A new kind is an entry here,
#: its parameters' specs, and its class there.
PATH_KIND_FIELDS: dict[str, dict[str, str]] = {
    'ellipse': {'a': 'ellipse.semi_major', 'b': 'ellipse.semi_minor'},
    'plane_ellipse': {'a': 'ellipse.semi_major', 'b': 'ellipse.semi_minor'},
    'circle': {'radius': 'path.circle.radius'},
    'lemniscate': {'a': 'path.lemniscate.half_length'},
    'rounded_rectangle': {'length': 'path.rounded_rectangle.length',
                          'width': 'path.rounded_rectangle.width',
                          'corner_radius': 'path.rounded_rectangle.corner_radius'},
    'lissajous': {'a': 'path.lissajous.a', 'b': 'path.lissajous.b',
                  'phase': 'path.lissajous.phase'},
}

#: What each ``path.kind`` reads besides ``path.center``, ``path.yaw``, the speed
#: (``path.speed``, ``speed.*``) and ``path.start_phase``: its fields, and the plane's normal
#: (the paper's ellipse lies in the horizontal plane).
PATH_KIND_PARAMETERS: dict[str, tuple[str, ...]] = {
    kind: tuple(fields.values()) + (() if kind == 'ellipse' else ('path.normal',))
    for kind, fields in PATH_KIND_FIELDS.items()}

#: The tip path, shared by the trajectory, ik (its markers) and motor_sim (the start pose).
TIP_PATH = ELLIPSE + PATH

ARM = [
    ParamSpec('arm.base_height', 0.3, 'shoulder height d1 above the base frame', 'm',
              low=-5.0, high=5.0),
    ParamSpec('arm.upper_arm', 0.4, 'shoulder-to-elbow length l2', 'm', low=0.0, high=5.0,
              exclusive_low=True),
    ParamSpec('arm.forearm', 0.4, 'elbow-to-tip length l3', 'm', low=0.0, high=5.0,
              exclusive_low=True),
    ParamSpec('arm.lower_limits', [-2.9, -1.6, -2.6], 'lower joint limits q1..q3', 'rad',
              low=-10.0, high=10.0, length=3),
    ParamSpec('arm.upper_limits', [2.9, 1.6, 2.6], 'upper joint limits q1..q3', 'rad',
              low=-10.0, high=10.0, length=3),
    ParamSpec('arm.elbow', 'up', 'IK branch', choices=('up', 'down')),
]


#: The graph's loop nodes are managed (lifecycle) nodes: :mod:`resonant_ctrl.nodes.managed`.
AUTOSTART = ParamSpec(
    'autostart', True, 'configure and activate the node at start-up, as a standalone ros2 run '
    'expects; false: the node waits unconfigured for a lifecycle manager (resonant-ctrl run '
    'drives the transitions; ros2 lifecycle set NODE configure / activate)', read_only=True)


#: SCHED_FIFO priorities: the critical pair (controller, motor_sim) as ros2_control's
#: controller_manager; the reference chain (trajectory, ik) below it, above normal load.
CRITICAL_PRIORITY = 50
REFERENCE_PRIORITY = 20


def _realtime_scheduling(node: str, priority: int) -> list[ParamSpec]:
    return [
        ParamSpec('rt_priority', priority, f'realtime: SCHED_FIFO priority of every thread of '
                  f'the {node} process (controller and motor_sim {CRITICAL_PRIORITY}, as '
                  "ros2_control's controller_manager; trajectory and ik "
                  f'{REFERENCE_PRIORITY}, below them); 0 = normal scheduling. Without '
                  'CAP_SYS_NICE or an rtprio limit the OS refuses: one warning, normal '
                  'scheduling (docs/performance.md)', low=0, high=99, read_only=True),
        ParamSpec('rt_threads', 'all', 'realtime: the threads that get rt_priority: all = '
                  'every thread of the process; loop = the thread that runs the 1 kHz path '
                  '(its own loop thread in controller, motor_sim and ik, the executor in '
                  "trajectory) and the middleware's receive threads of user data (the rest "
                  'at rt_priority_others, or normal scheduling, as ros2_control keeps all but '
                  'its update thread); main = the loop thread alone',
                  choices=('all', 'loop', 'main'), read_only=True),
        ParamSpec('rt_priority_others', 0, 'realtime: SCHED_FIFO priority of the threads that '
                  'rt_threads leaves out (the executor with the parameter services, the '
                  "middleware's discovery and event threads), below rt_priority; 0 = normal "
                  'scheduling', low=0, high=99, read_only=True),
        ParamSpec('nice', 0, 'realtime: nice value of every thread of the process (for the '
                  'threads on normal scheduling: below 0 a larger CPU share against other '
                  'normal processes, such as the ROS tools); 0 = unchanged', low=-20, high=19,
                  read_only=True),
        ParamSpec('lock_memory', True, 'realtime: lock the process memory (mlockall): no page '
                  'faults in the loop', read_only=True),
        ParamSpec('freeze_gc', True, "realtime: freeze Python's garbage collector after "
                  'start-up and collect the young generations in the 1 Hz diagnostics timer '
                  'instead of inside the loop', read_only=True),
        ParamSpec('cpus', '', 'realtime: CPUs to pin the process to, comma-separated (e.g. '
                  '"1"); \'\' = any', read_only=True),
    ]


TRAJECTORY = [MODE, FRAME] + TIP_PATH + ARM + [
    ParamSpec('rate', 1000.0, 'the step of the reference stamps (the sample grid, which must '
              "match the simulator's ts)", 'Hz', low=1.0, high=10000.0, read_only=True),
    ParamSpec('duration', 0.0, 'publish no reference stamped at or after this time; 0 = '
              "no end (resonant-ctrl run sets it with the simulator's)", 's', low=0.0,
              high=1e6),
    ParamSpec('lookahead_steps', 50, 'publish each reference this many steps ahead of its '
              'instant (lockstep: of /clock; realtime: of the wall clock), so that the '
              'controller finds the setpoint of each state already there', low=0, high=10000,
              read_only=True),
    ParamSpec('publish_period', 0.01, 'realtime: wake up this often and publish every '
              'reference due by then (one message per reference, fewer wake-ups); must be '
              'shorter than the lookahead', 's', low=0.0, high=1.0, exclusive_low=True,
              read_only=True),
    ParamSpec('start', 'graph', 'realtime: when the path starts: graph = once the loop is '
              'there (wait_for_subscribers subscribers of /tip/reference, a publisher of '
              '/motor_commands and the first /joint_states message), then start_delay later; '
              'now = at once', choices=('graph', 'now'), read_only=True),
    ParamSpec('wait_for_subscribers', 1, 'realtime: number of /tip/reference subscribers the '
              'path waits for (ik; resonant-ctrl run adds the logger)', low=0, high=100,
              read_only=True),
    ParamSpec('start_delay', 0.5, 'realtime: wait this long after the graph is there before '
              'the path starts (the controller designs meanwhile)', 's', low=0.0, high=60.0,
              read_only=True),
    _diagnostics_period('counts (references published, /clock restarts and jumps)'),
] + _realtime_scheduling('trajectory', REFERENCE_PRIORITY) + [AUTOSTART]

#: The controller's ``command_output`` values.
COMMAND_OUTPUTS = ('joint_state', 'float64_multi_array', 'both')


#: The names of the joints in the joint states the nodes read (shared by ik and controller).
JOINT_NAMES_PARAM = JointNamesSpec(
    'joint_names', list(JOINTS), "the names of the arm's joints 1..3 in the /joint_states "
    "messages (a robot's joint_state_broadcaster: the robot's joint names; other joints in "
    'the message are ignored); the simulator publishes joint1..joint3', read_only=True)

IK = [MODE, FRAME] + ARM + TIP_PATH + [JOINT_NAMES_PARAM] + [
    ParamSpec('tip_actual_rate', 100.0, 'rate of /tip/actual (forward kinematics of the latest '
              'joint state, for display) and /tip/error (it minus the reference of its stamp); '
              '0 = none. The analysis computes the tip of every '
              'recorded state from /joint_states, so this does not change Table 1', 'Hz',
              low=0.0, high=1000.0, read_only=True),
    ParamSpec('tip_frame', 'tip', 'name of the tip link in /robot_description (the URDF of the '
              'arm, latched, published at start and when the arm changes)', read_only=True),
    ParamSpec('marker_period', 0.5, 'period of /markers (visualization_msgs/MarkerArray: the '
              'reference ellipse and the trail of the last loop of /tip/actual, for viewers); '
              '0 = none', 's', low=0.0, high=60.0, read_only=True),
    _future_tolerance('reference or joint state'),
    _diagnostics_period('counts (messages in and out, dropped by reason)'),
] + _realtime_scheduling('ik', REFERENCE_PRIORITY) + [AUTOSTART]

#: The identification experiments (:data:`resonant_ctrl.identification.EXPERIMENTS`; a test
#: ties the two).
EXPERIMENTS = ('none', 'chirp', 'prbs', 'steps')
EXPERIMENT = [
    ParamSpec('experiment.kind', 'none', 'identification experiment: this excitation (volts) is '
              "added to the controllers' outputs, before their saturation, while they keep "
              'tracking (resonant-ctrl run --experiment; docs/identification.md); none = a '
              'tracking run', choices=EXPERIMENTS, read_only=True),
    ParamSpec('experiment.amplitude', [1.0, 1.0, 1.0], 'excitation amplitude per joint; each '
              "must stay below the joint's voltage_limit", 'V', low=0.0, high=1000.0,
              length=3, read_only=True),
    ParamSpec('experiment.start', 1.0, 'the excitation starts this long after the first '
              'cycle (the loop settled on the path first)', 's', low=0.0, high=3600.0,
              read_only=True),
    ParamSpec('experiment.duration', 4.0, 'how long the excitation lasts', 's', low=0.1,
              high=3600.0, read_only=True),
]

CONTROLLER = [MODE] + _joint_plant_specs() + [
    ParamSpec(f'{joint}.lambda', 10.0 * PAPER_T, f'{joint} tuning time constant λ '
              '(closed-loop double pole at -1/λ)', 's', low=0.0, high=10.0, exclusive_low=True)
    for joint in JOINTS
] + [
    ParamSpec(f'{joint}.voltage_limit', 24.0, f'{joint} motor voltage limit', 'V', low=0.0,
              high=1000.0, exclusive_low=True)
    for joint in JOINTS
] + [
    ParamSpec(f'{joint}.friction_voltage', 0.0, f'{joint} Coulomb friction estimate as the '
              'motor voltage that balances it (tau_c T / (N K J_m)); the controller adds it '
              'with the smoothed sign of the setpoint velocity (friction feedforward, '
              'docs/design.md); 0 = off', 'V', low=0.0, high=1000.0)
    for joint in JOINTS
] + [
    ParamSpec(f'{joint}.friction_velocity', 0.0, f'{joint} smoothing velocity of the friction '
              'feedforward (its v_s, or v_th of a soft friction); 0 = the shared '
              'friction_velocity', 'rad/s', low=0.0, high=100.0)
    for joint in JOINTS
] + [
    spec for joint in JOINTS for spec in (
        ParamSpec(f'{joint}.design_K', 0.0, f'{joint} motor gain the controller is designed '
                  f'with, when its model differs from the shared {joint}.K (an identified '
                  f'motor: resonant-ctrl identify --write); 0 = {joint}.K', 'rad/(V s)',
                  low=0.0, high=1e6),
        ParamSpec(f'{joint}.design_T', 0.0, f'{joint} motor time constant the controller is '
                  f'designed with; 0 = {joint}.T', 's', low=0.0, high=10.0))
] + [
    ParamSpec('friction_velocity', DEFAULT_FRICTION_VELOCITY, 'smoothing velocity v_s of the '
              'friction feedforward: u_ff = friction_voltage tanh(qdot_setpoint / v_s)',
              'rad/s', low=0.0, high=100.0, exclusive_low=True),
    ParamSpec('friction_lead', 0.0, 'how far ahead the friction feedforward takes the sign of '
              'the setpoint velocity: of qdot_setpoint + friction_lead qddot_setpoint (a joint '
              'that stops against its friction changes the sign of the friction before its '
              'velocity: docs/design.md)', 's', low=0.0, high=1.0),
    ParamSpec('friction_shape', 'tanh', 'shape of the friction feedforward: tanh (u_ff = '
              'friction_voltage tanh(x)) or linear (friction_voltage sat(x), the force of a soft '
              'friction such as the frictionloss of MuJoCo; docs/design.md), x = (qdot_setpoint + '
              'friction_lead qddot_setpoint) / v_s', choices=FRICTION_SHAPES),
    ParamSpec('omega0', 0.0, 'resonant frequency; 0 = take it from /trajectory/omega0',
              'rad/s', low=0.0, high=OMEGA0_MAX),
    ParamSpec('ts', 1e-3, 'controller sample time', 's', low=1e-5, high=0.1, read_only=True),
    ParamSpec('method', 'tustin_prewarp', 'discretisation method', choices=METHODS),
    ParamSpec('harmonics', 1, 'number of resonant pairs, at k omega0 for k = 1..H: 1 = the '
              "paper's controller, 2 also rejects the second harmonic of the joint references, "
              '3..5 are realised as a cascade of second-order sections (docs/design.md)',
              low=1, high=MAX_HARMONICS),
    ParamSpec('anti_windup', 'back_calculation', 'anti-windup scheme',
              choices=ANTI_WINDUP_MODES),
    ParamSpec('diagnostics_period', 1.0, 'period of the /diagnostics statistics', 's',
              low=0.01, high=60.0, read_only=True),
    ParamSpec('stale_timeout', 0.2, 'realtime: an input (setpoints, joint states) whose last '
              'good message is older than this (wall clock) is stale: the controller commands '
              'the safe output, reports ERROR on /diagnostics, and resumes when fresh data '
              'return', 's', low=0.005, high=60.0, read_only=True),
    ParamSpec('stale_action', 'zero', 'realtime: the safe output while the setpoints are '
              'stale: zero = zero voltage (the controller states are reset), hold = keep '
              'regulating to the last good setpoint; stale joint states always give zero '
              'voltage', choices=('zero', 'hold'), read_only=True),
    _future_tolerance('setpoint or joint state'),
    JOINT_NAMES_PARAM,
    ParamSpec('input_qos', 'graph', 'QoS of the /joint_states subscription: graph = the '
              "graph's streams (lockstep reliable and transient local, realtime best effort "
              'and volatile); driver = best effort, volatile, keep last 10, which matches every '
              "volatile publisher (a robot driver's joint_state_broadcaster, ros2 topic pub); "
              'with driver the JointState commands are also offered reliable and volatile, as '
              'a default subscription requests', choices=INPUT_QOS, read_only=True),
    ParamSpec('command_output', 'joint_state', 'what the voltages are published as: '
              'joint_state = sensor_msgs/JointState on motor_commands (effort = volts, names = '
              'joint_names; the simulator reads it); float64_multi_array = '
              'std_msgs/Float64MultiArray on command_topic in the order of command_joints (a '
              'ros2_control forward_command_controller); both',
              choices=COMMAND_OUTPUTS, read_only=True),
    ParamSpec('command_topic', '/forward_voltage_controller/commands', 'topic of the '
              'Float64MultiArray commands (reliable, volatile, keep last 10)', read_only=True),
    JointNamesSpec('command_joints', list(JOINTS), 'the order of the Float64MultiArray '
                   "commands (the forward_command_controller's joints parameter): each one "
                   "of joint_names, or joint1..joint3 for the arm's joints 1..3",
                   read_only=True),
] + EXPERIMENT + _realtime_scheduling('controller', CRITICAL_PRIORITY) + [AUTOSTART]


def command_indices(joint_names: Sequence[str], command_joints: Sequence[str]) -> list[int]:
    """
    Return, for each entry of the Float64MultiArray command, the index of its joint.

    Parameters
    ----------
    joint_names
        The three names of the arm's joints 1..3 (``joint_names``).
    command_joints
        The order of the command (``command_joints``): names of ``joint_names`` or
        ``joint1..joint3``.

    Returns
    -------
    list[int]
        ``indices[i]`` is the joint (0..2) whose voltage is element ``i``.

    Raises
    ------
    ValueError
        If a name is neither, or a joint is named twice.

    """
    indices = []
    for name in command_joints:
        if name in joint_names:
            indices.append(list(joint_names).index(name))
        elif name in JOINTS:
            indices.append(JOINTS.index(name))
        else:
            raise ValueError(f'command_joints: {name!r} is not one of joint_names '
                             f'{list(joint_names)} nor of {list(JOINTS)}')
    if sorted(indices) != [0, 1, 2]:
        raise ValueError(f'command_joints {list(command_joints)} must name each joint once '
                         f'(joint_names {list(joint_names)})')
    return indices


#: motor_sim's ``dynamics`` values: the plant the simulator integrates.
DYNAMICS = ('linear', 'mujoco')

#: The rigid-body arm of ``dynamics: mujoco`` (:class:`resonant_ctrl.sim.rigid_body.
#: RigidArmParameters`; defaults and their sources in docs/design.md, "The arm as a rigid body").
RIGID = [
    ParamSpec('rigid.link_density', 2700.0, 'mujoco: density of the link tubes (aluminium '
              '6061); 0 = massless links', 'kg/m^3', low=0.0, high=30000.0, read_only=True),
    ParamSpec('rigid.link_radius', 0.025, 'mujoco: outer radius of the link tubes (and of the '
              'payload sphere)', 'm', low=0.0, high=1.0, exclusive_low=True, read_only=True),
    ParamSpec('rigid.link_wall', 0.003, 'mujoco: wall thickness of the link tubes, <= '
              'rigid.link_radius (equal: solid rods)', 'm', low=0.0, high=1.0,
              exclusive_low=True, read_only=True),
    ParamSpec('rigid.payload_mass', 0.5, 'mujoco: mass at the tip (the wrist and gripper '
              'beyond joint 3)', 'kg', low=0.0, high=1000.0, read_only=True),
    ParamSpec('rigid.gravity', 9.81, 'mujoco: gravitational acceleration, along -z of the base '
              'frame; 0 = none', 'm/s^2', low=0.0, high=100.0, read_only=True),
    ParamSpec('rigid.viscous_friction', [0.0, 0.0, 0.0], 'mujoco: viscous friction at '
              "joint1..3, on top of the motors' own damping (in T)", 'N m s/rad', low=0.0,
              high=1e4, length=3, read_only=True),
    ParamSpec('rigid.coulomb_friction', [0.74, 2.528, 0.56], 'mujoco: Coulomb friction at '
              'joint1..3 (default: 4 mN m at each motor shaft times N)', 'N m', low=0.0,
              high=1e4, length=3, read_only=True),
    ParamSpec('rigid.rotor_inertia', [1.34e-5, 1.34e-5, 1.34e-5], 'mujoco: rotor inertia '
              'J_m of motor 1..3 (maxon RE 40: 134 g cm^2); the motor is K/(s(Ts+1)) with '
              'damping J_m/T and torque K J_m/T per volt', 'kg m^2', low=0.0, high=1.0,
              exclusive_low=True, length=3, read_only=True),
    ParamSpec('rigid.substep', 2.5e-4, "mujoco: integration step of MuJoCo's RK4 integrator; "
              'must divide ts', 's', low=0.0, high=0.1, exclusive_low=True, read_only=True),
]

MOTOR_SIM = [MODE] + _joint_plant_specs() + TIP_PATH + ARM + [
    ParamSpec('ts', 1e-3, 'simulation step', 's', low=1e-5, high=0.1, read_only=True),
    ParamSpec('dynamics', 'linear', "the plant: linear = the paper's three decoupled motors "
              'K/(s(Ts+1)), exactly sampled; mujoco = the same motors driving the rigid arm in '
              'MuJoCo (link masses, gravity, joint friction: rigid.*), which also publishes '
              'the load torque on each motor on motor_sim/load_torque', choices=DYNAMICS,
              read_only=True),
] + RIGID + [
    ParamSpec('voltage_limit', 24.0, 'amplifier voltage limit (all joints)', 'V', low=0.0,
              high=1000.0, exclusive_low=True),
    ParamSpec('initial_positions', [0.0, 0.0, 0.0],
              'initial joint angles q1..q3; used only if use_initial_positions', 'rad',
              low=-10.0, high=10.0, length=3),
    ParamSpec('use_initial_positions', False, 'start from initial_positions instead of the '
              'joint angles of the reference start'),
    ParamSpec('initial_offset', [0.0, 0.0, 0.0], 'offset added to the initial joint angles',
              'rad', low=-10.0, high=10.0, length=3),
    ParamSpec('encoder_counts_per_rev', 0, 'encoder resolution of the measured motor angle; '
              '0 = not quantised', low=0, high=10 ** 9),
    ParamSpec('noise_std', 0.0, 'measurement noise on the motor angle (seeded)', 'rad',
              low=0.0, high=10.0),
    ParamSpec('seed', 0, 'seed of the measurement noise', low=0, high=2 ** 31 - 1),
    ParamSpec('duration', 0.0, 'stop after this much simulated time; 0 = run until stopped',
              's', low=0.0, high=1e6),
    ParamSpec('timeout', 10.0, 'lockstep: give up when a command has not arrived after this '
              'long (wall clock)', 's', low=0.01, high=3600.0),
    ParamSpec('first_command_timeout', 60.0, 'realtime: give up (exit code 3) when no command '
              'has arrived this long after the first sample: the loop never closed (the '
              'controller is not running, or its /joint_states subscription never matched the '
              "simulator's publisher) and the run would otherwise wait for ever", 's', low=0.01,
              high=3600.0),
    ParamSpec('clock_every', 10, 'lockstep: publish /clock every this many steps (the nodes '
              'on sim time then see it advance in these increments; the trajectory looks far '
              'enough ahead). 1 = every step, at a cost of one callback per node per step',
              low=1, high=1000, read_only=True),
    ParamSpec('wait_for_subscribers', 2, 'number of /joint_states subscribers to wait for '
              'before step 0 (lockstep) or the first sample (realtime)', low=0, high=100),
    ParamSpec('progress_period', 1.0, 'print a progress line every this much wall time; 0 = '
              'never', 's', low=0.0, high=3600.0),
    ParamSpec('command_timeout', 0.2, 'realtime: apply zero voltage when no valid command has '
              'arrived for this long (wall clock), like an amplifier watchdog, and report '
              'ERROR until commands return; 0 = hold the last command forever', 's', low=0.0,
              high=3600.0, read_only=True),
    _future_tolerance('command'),
    _diagnostics_period('counts (steps, late, stale and dropped commands)'),
] + _realtime_scheduling('motor_sim', CRITICAL_PRIORITY) + [AUTOSTART]


#: The topics of the tracking graph, what ``mcap_logger`` records by default: relative names
#: (in the graph's namespace) and the two absolute ones every node shares, which a
#: namespaced graph remaps into its namespace (:data:`GRAPH_ABSOLUTE_TOPICS`).
#: ``motor_sim/load_torque`` has a publisher only with ``dynamics: mujoco``.
GRAPH_TOPICS = ['tip/reference', 'tip/actual', 'tip/error', 'joint_setpoints', 'joint_states',
                'motor_commands', 'trajectory/omega0', 'robot_description', 'markers', '/clock',
                '/diagnostics', 'motor_sim/load_torque', 'controller/design']
#: The absolute topics of a graph (rclpy's time source reads ``/clock``); under a namespace
#: ``resonant-ctrl run`` and the launch file remap them into it (``/arm1/clock``), so that
#: two graphs in one ROS domain keep their own simulated clock and diagnostics.
GRAPH_ABSOLUTE_TOPICS = ('/clock', '/diagnostics')


def graph_topic(topic: str, namespace: str = '/') -> str:
    """
    Return the full name of a graph topic in ``namespace`` (``/`` for none).

    ``joint_states`` in ``/arm1`` is ``/arm1/joint_states``; the absolute
    :data:`GRAPH_ABSOLUTE_TOPICS` are remapped into the namespace; other absolute names stay.
    """
    prefix = '' if namespace.strip('/') == '' else '/' + namespace.strip('/')
    if not topic.startswith('/'):
        return f'{prefix}/{topic}'
    return f'{prefix}{topic}' if topic in GRAPH_ABSOLUTE_TOPICS else topic


MCAP_LOGGER = [
    ParamSpec('bag_path', '', 'bag directory to create (must not exist); required',
              read_only=True),
    StringListSpec('topics', list(GRAPH_TOPICS), 'topics to record; each is subscribed when '
                   'its first publisher appears; relative names are in the namespace of the '
                   'recorder (and remapped like any topic name)', read_only=True),
    ParamSpec('all', False, 'record every topic that has a publisher (hidden ones excepted), '
              'discovering new ones every discovery_period; topics is then ignored',
              read_only=True),
    ParamSpec('discovery_period', 0.5, 'how often the graph is searched for new topics and '
              'publishers', 's', low=0.01, high=60.0, read_only=True),
    ParamSpec('queue_depth', 10000, 'subscription history depth per topic (keep last): how '
              'far the recorder may lag before a reliable publisher overwrites', low=1,
              high=100000, read_only=True),
    ParamSpec('compression', 'zstd', 'MCAP chunk compression', choices=('zstd', 'lz4', 'none'),
              read_only=True),
    ParamSpec('chunk_size', 768 * 1024, 'close a chunk at this uncompressed size', 'bytes',
              low=1024, read_only=True),
    ParamSpec('flush_interval', 1.0, 'close the open chunk and flush at least this often: '
              'what a crash (SIGKILL) can lose at most; 0 = only by chunk_size', 's',
              low=0.0, high=3600.0, read_only=True),
    ParamSpec('fsync', False, 'fsync each chunk (survives power loss; costs a disk round '
              'trip per chunk)', read_only=True),
    ParamSpec('max_bag_size', 0, 'split to a new .mcap file at this size; 0 = never', 'bytes',
              low=0, read_only=True),
    ParamSpec('max_bag_duration', 0.0, 'split to a new .mcap file after this much log time; '
              '0 = never', 's', low=0.0, high=1e6, read_only=True),
    ParamSpec('run_config', '', 'YAML params file of the run: stored in the bag with the '
              'package version and the design figures of the controller (Ms, Mp, Mn per '
              'joint); empty = none', read_only=True),
    ParamSpec('diagnostics_period', 1.0, 'period of the /diagnostics counts', 's', low=0.01,
              high=60.0, read_only=True),
    ParamSpec('middleware_priority', 1, "SCHED_FIFO priority of the middleware's threads of "
              "the recorder (Fast DDS's receive, event and send threads; the recording "
              "thread and the rest stay on normal scheduling), below the graph's: they then "
              'keep up with the 1 kHz streams beside normal load such as the ROS tools, and '
              'a preempted one never holds the discovery lock that every received message '
              'needs (docs/performance.md); 0 = normal scheduling. Not in a lockstep run, '
              'where the graph itself runs on normal scheduling', low=0, high=99,
              read_only=True),
]

#: The nodes of the tracking graph proper (the recorder and the live view aside).
GRAPH_NODES = ('trajectory', 'ik', 'controller', 'motor_sim')
#: The live view's display topics that go out at their full rate by default: what a user plots.
LIVE_FULL_RATE_TOPICS = ['tip/error', 'motor_commands']

LIVE_VIEW = [FRAME] + ARM + [JOINT_NAMES_PARAM] + [
    ParamSpec('tip_frame', 'tip', 'name of the tip link in /tf_static (as ik names it in '
              '/robot_description)', read_only=True),
    ParamSpec('host', '127.0.0.1', 'address the Foxglove WebSocket server listens on '
              '(0.0.0.0: every interface)', read_only=True),
    ParamSpec('port', 8765, 'port of the Foxglove WebSocket server (ws://host:port); 0 = any '
              'free port (logged)', low=0, high=65535, read_only=True),
    ParamSpec('display_rate', 50.0, 'rate at which the 1 kHz streams and /tf go out: the '
              'latest message of each at every tick (wall clock)', 'Hz', low=1.0, high=1000.0,
              read_only=True),
    StringListSpec('full_rate_topics', list(LIVE_FULL_RATE_TOPICS), 'streams served with '
                   'every message (for plots) instead of at display_rate', read_only=True),
    StringListSpec('parameter_nodes', list(GRAPH_NODES), 'nodes whose parameters the '
                   "Parameters capability lists (in the view's namespace)", read_only=True),
    ParamSpec('allow_parameters', False, 'let clients set parameters (forwarded to the '
              "owning node's parameter service, with its validation); off: read only",
              read_only=True),
    ParamSpec('allow_remote_parameters', False, 'accept allow_parameters on a host reachable '
              'beyond the loopback interface (anyone who reaches the port can then retune '
              'the arm)', read_only=True),
    ParamSpec('parameter_timeout', 5.0, "how long a parameter request waits for a node's "
              'answer', 's', low=0.1, high=60.0, read_only=True),
    ParamSpec('diagnostics_period', 1.0, 'period of the /diagnostics counts (clients, '
              'messages sent per topic, parameters set and refused)', 's', low=0.01,
              high=60.0, read_only=True),
]

NODE_PARAMETERS: dict[str, list[ParamSpec]] = {
    'trajectory': TRAJECTORY,
    'ik': IK,
    'controller': CONTROLLER,
    'motor_sim': MOTOR_SIM,
    'mcap_logger': MCAP_LOGGER,
    'live_view': LIVE_VIEW,
}


#: The quantities several nodes need, declared once for the run (the ``/**`` section of a
#: params file): the mode, the sample time, the tip frame, the tip path (``path.*``, ``ellipse.*``,
#: ``path.*``, ``speed.*``), the arm and the motor models. Each node that needs one declares
#: it as its own parameter; a run configuration in which two nodes would get different values
#: is refused (:mod:`resonant_ctrl.config.run`).
SHARED_PARAMETERS: tuple[str, ...] = (
    ('mode', 'ts', 'frame_id', 'joint_names') + tuple(spec.name for spec in TIP_PATH + ARM)
    + tuple(spec.name for spec in _joint_plant_specs()))


def spec_table(specs: Sequence[ParamSpec]) -> dict[str, ParamSpec]:
    """Return the specs keyed by name."""
    return {spec.name: spec for spec in specs}


def defaults(specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Return the default value of every spec, keyed by name."""
    return {spec.name: spec.default for spec in specs}


def parameters_markdown() -> str:
    """Return the Markdown tables of every node's parameters (docs/parameters.md)."""
    lines = ['# Parameters', '',
             'Generated by `resonant-ctrl params --markdown` from `resonant_ctrl/params.py`; '
             'the defaults are those of `config/tracking.yaml`.', '',
             '**Shared quantities** (marked *shared* below) are declared once for the run, '
             'under `/**` in a params file or as `-p NAME:=VALUE`: every node that needs one '
             'gets the same value, and `resonant-ctrl run` refuses a file or a `-p` that would '
             'give two nodes different values (the message names both places): '
             + ', '.join(f'`{name}`' for name in SHARED_PARAMETERS) + '.', '',
             'Node sections apply to the graph in any namespace (`resonant-ctrl run '
             "--namespace arm1`); the recorder's relative topics are in its namespace.", '']
    for node, specs in NODE_PARAMETERS.items():
        lines += [f'## `{node}`', '', '| name | default | allowed | description |',
                  '|---|---|---|---|']
        for spec in specs:
            flag = ' (read-only at run time)' if spec.read_only else ''
            if spec.name in SHARED_PARAMETERS:
                flag += ' *shared*'
            lines.append(f'| `{spec.name}` | `{spec.default!r}` | {spec.allowed()} | '
                         f'{spec.description}{flag} |')
        lines.append('')
    return '\n'.join(lines)
