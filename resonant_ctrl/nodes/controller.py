"""
The controller node: three discrete resonant controllers at 1 kHz, one per joint.

Subscribes ``/joint_setpoints`` and ``/joint_states`` (sensor_msgs/JointState) and the latched
``/trajectory/omega0`` (std_msgs/Float64); publishes ``/motor_commands`` (JointState, ``effort``
= motor voltages [V], stamped with the stamp of the state it answers) and ``/diagnostics``.
For a robot (``config/real_arm.yaml``): ``joint_names`` maps the robot's joint names onto the
arm's joints 1..3 (other joints in the states are ignored), ``input_qos: driver`` subscribes the
states so that any volatile publisher matches (:func:`resonant_ctrl.bag.qos.input_profile`),
and ``command_output`` adds (or puts instead) a ``std_msgs/Float64MultiArray`` on
``command_topic`` in the order of ``command_joints``, what a ros2_control
forward_command_controller takes.

In lockstep mode a command is computed when the setpoint and the state with the same stamp
have both arrived; in realtime mode every state is answered at once, with the setpoint of its
own instant: the references are published ahead on the same sample grid (in bursts, taken from
an unspun subscription when a state arrives: no wake-up per setpoint), so the setpoint
stamped like the state is normally there, and otherwise the latest earlier one is extrapolated
with its velocity (:class:`resonant_ctrl.controller.setpoints.SetpointBuffer`; the counts are on
``/diagnostics``). A state from before the first setpoint is not answered (the path has not
started). Each setpoint's velocity goes with it to the controllers (their friction
feedforward, off by default: :mod:`resonant_ctrl.controller.friction`). In realtime the
process runs on real-time scheduling (``rt_priority``,
``lock_memory``, ``freeze_gc``, ``cpus``: :mod:`resonant_ctrl.scheduling`).

Bad input (NaN or infinite values, joint angles beyond ±1000 rad, wrong joint names or array
lengths, stamps out of order or more than ``future_tolerance`` ahead) is dropped and counted by
reason on ``/diagnostics``; the last good value stays. In realtime mode the wall-clock age of
each input is watched: setpoints older than ``stale_timeout`` make every answer the safe output
(``stale_action``: zero volts, or hold the last good setpoint); joint states older than that
make a wall timer publish zero volts once (the simulator holds the last command); either
reports ERROR (a WARN when the joint states' publisher has left the graph: the end of a
simulation) and control resumes by itself when fresh data return. A non-finite output is
never published: the controllers are reset and zero volts go out instead.

The pairing by stamp (lockstep) and the stale-input watch (realtime) are
:mod:`resonant_ctrl.loop.inputs`; this node converts the messages, publishes and logs.
"""

from __future__ import annotations

import json
import math
import threading
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from resonant_ctrl.bag import qos as qos_data
from resonant_ctrl.config import bank_settings
from resonant_ctrl.config.factories import excitation_from
from resonant_ctrl.controller.bank import ControllerBank
from resonant_ctrl.loop.control import Answer, Command, ControlCore, Design
from resonant_ctrl.loop.inputs import InputEvent, JOINT_STATES
from resonant_ctrl.monitoring import DropCounter, joint_positions, joint_problem, StampGate
from resonant_ctrl.nodes.common import (
    DESIGNS_QOS, diagnostics_array, DIAGNOSTICS_QOS, diagnostics_timer, JOINT_NAMES,
    LATCHED_QOS, rclpy_qos, run_node, set_stamp, stamp_to_ns, stream_qos, TakenSubscription)
from resonant_ctrl.nodes.managed import ManagedNode
from resonant_ctrl.omega0 import OMEGA0_MAX
from resonant_ctrl.params import command_indices, CONTROLLER, JOINTS
from resonant_ctrl.timing import LoopStatistics
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension, String
from std_srvs.srv import Trigger

__all__ = ['ControllerNode', 'main']


class ControllerNode(ManagedNode):
    """Three resonant controllers answering each joint state with motor voltages."""

    def __init__(self) -> None:
        """Declare the parameters; configure designs the controllers and wires the topics."""
        super().__init__('controller', CONTROLLER)
        # The robustness figures of every design need scipy.optimize: import it now, so that
        # the first design (when omega0 arrives, maybe while the loop runs) does not pause the
        # node for the 0.4 s of the import.
        import scipy.optimize  # noqa: F401

    def configure(self) -> None:
        """Build the core, design the controllers (if ω0 is known) and wire the topics."""
        self.design_publisher = self.create_publisher(String, '~/design', DESIGNS_QOS)
        self.core = ControlCore.from_values(self.values, bank_settings,
                                            excitation=excitation_from(self.values))
        self.stats = LoopStatistics(self.values['ts'])
        #: Held by the loop around each cycle's statistics and by the diagnostics timer.
        self.stats_lock = threading.Lock()
        self.drops = DropCounter(('setpoints', 'states', 'omega0'))
        tolerance = int(round(self.values['future_tolerance'] * 1e9))
        self.setpoint_gate = StampGate(tolerance, self._now_ns)
        self.state_gate = StampGate(tolerance, self._now_ns)
        mode, input_qos = self.values['mode'], self.values['input_qos']
        #: The names of joints 1..3 in the joint states (the robot's), and of the commands.
        self.state_names = list(self.values['joint_names'])
        self.other_joints = self.state_names != JOINT_NAMES or input_qos == 'driver'
        output = self.values['command_output']
        self.command = JointState()
        self.command.name = list(self.state_names)
        self.command.effort = [0.0, 0.0, 0.0]
        self.publisher = None
        if output in ('joint_state', 'both'):
            self.publisher = self.create_publisher(
                JointState, 'motor_commands',
                rclpy_qos(qos_data.command_profile(mode, input_qos)))
        # ros2_control: a forward_command_controller's commands, in its joints' order.
        self.array_order = command_indices(self.state_names, self.values['command_joints'])
        self.array_command = Float64MultiArray()
        self.array_command.layout.dim = [MultiArrayDimension(
            label='joints', size=3, stride=3)]
        self.array_command.data = [0.0, 0.0, 0.0]
        self.array_publisher = None
        if output in ('float64_multi_array', 'both'):
            self.array_publisher = self.create_publisher(
                Float64MultiArray, self.values['command_topic'],
                rclpy_qos(qos_data.DRIVER_OUTPUT))
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                 DIAGNOSTICS_QOS)
        self.check_change(self.values)  # the initial design, if ω0 is known
        qos = stream_qos(self.values['mode'])
        self.setpoint_reader: TakenSubscription | None = None
        self.state_reader: TakenSubscription | None = None
        state_qos = rclpy_qos(qos_data.input_profile(mode, input_qos))
        if self.lockstep:
            self.create_subscription(JointState, 'joint_setpoints',
                                     self.gated(self._on_setpoint), qos)
            self.create_subscription(JointState, 'joint_states', self.gated(self._on_state),
                                     state_qos)
        else:
            # The setpoints arrive ahead, in bursts: taken when a state needs them, they cost
            # the critical process no wake-up and no callback of their own. The states wake
            # the loop thread (LoopThread), which the executor never delays.
            self.setpoint_reader = self.reader(JointState, 'joint_setpoints', qos,
                                               'setpoint_reader')
            self.state_reader = self.reader(JointState, 'joint_states', state_qos,
                                            'state_reader')
        self.create_subscription(Float64, 'trajectory/omega0',
                                 self._on_omega0, LATCHED_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        diagnostics_timer(self, self.values['diagnostics_period'], self._publish_diagnostics)
        self.watch_period = min(self.values['stale_timeout'] / 4.0, 0.05)
        self.next_watch = 0.0
        if not self.lockstep:
            self.loop_cycle = self._realtime_cycle

    def activated(self) -> None:
        """Watch the inputs from now on."""
        self.next_watch = time.monotonic() + self.watch_period

    def deactivated(self) -> None:
        """Publish zero volts once and reset the controllers: activation starts from rest."""
        command = self.core.halt()
        if command is not None:
            self._publish(command)
        self._designed(self.core.reset())
        self.get_logger().info('inactive: zero volts published, the controller states reset; '
                               'activate resumes control')

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # -- design ---------------------------------------------------------------------------

    def check_change(self, values: dict[str, Any]) -> None:
        """Re-design for changed parameter values (ω0 the reference's, if it counts)."""
        # Raises ValueError with the reason, which rejects the change and keeps the old design.
        # The design runs here (the executor's thread); the realtime loop runs on meanwhile and
        # takes the new controllers at a cycle boundary.
        self._designed(self.core.configure(values))

    def _designed(self, design: Design | None) -> None:
        """Publish and log a change of the controllers, then answer the cycles it released."""
        if design is None:
            return
        self._publish_design(design)
        if not design.reset:
            bank = self.core.bank
            assert isinstance(bank, ControllerBank)
            figures = ', '.join(f'{name}: Ms={r.Ms.value:.3f} Mp={r.Mp.value:.3f}'
                                for name, r in zip(JOINTS, bank.robustness()))
            s = design.settings
            self.get_logger().info(
                f'{design.describe()}: omega0={s.omega0:.6g} rad/s, lambda='
                f'{[j.lam for j in s.joints]}, harmonics={s.harmonics}, method={s.method}, '
                f'ts={s.ts}; {figures}')
        for command in design.commands:
            self._publish(command)

    def _publish_design(self, design: Design) -> None:
        """
        Publish the design in force on ``~/design`` (JSON, :mod:`resonant_ctrl.analysis.designs`).

        ``after_stamp_ns`` is the stamp of the last state the previous design answered (None
        before the first cycle), ``omega0`` and ``values`` what :func:`bank_settings` designed
        from: the closed-loop model of the run re-designs with the same call at the same cycle.
        ``reset``: the same design, its states zeroed by ``~/reset`` after that stamp.
        """
        document = {'what': design.describe(), 'after_stamp_ns': design.after_stamp_ns,
                    'omega0': design.settings.omega0, 'values': design.values}
        if design.reset:
            document['reset'] = True
        self.design_publisher.publish(String(data=json.dumps(document, sort_keys=True)))

    def _on_omega0(self, msg: Float64) -> None:
        if not (math.isfinite(msg.data) and 0.0 < msg.data <= OMEGA0_MAX):
            self._drop('omega0', 'nonfinite' if not math.isfinite(msg.data) else 'range',
                       f'omega0 = {msg.data!r} (must be > 0 and <= {OMEGA0_MAX:g} rad/s)')
            return
        try:  # designs only if the reference's ω0 is the one that counts (resolve_omega0)
            self._designed(self.core.reference_omega0(msg.data))
        except ValueError as error:
            self._drop('omega0', 'design', f'cannot design for omega0 = {msg.data}: {error}')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        design = self.core.reset()
        if design is None:
            response.success, response.message = False, 'no design yet (omega0 unknown)'
            return response
        self._designed(design)
        response.success, response.message = True, 'controller states reset'
        return response

    def _drop(self, input_name: str, reason: str, what: str = '') -> None:
        self.drops.add(input_name, reason)
        self.get_logger().warning(
            f'dropped {input_name} message ({reason}){": " + what if what else ""}; '
            f'{self.drops.total(input_name)} so far', throttle_duration_sec=1.0)

    # -- the 1 kHz path -------------------------------------------------------------------

    def _accepted(self, input_name: str, msg: JointState, gate: StampGate,
                  names: list[str] = JOINT_NAMES,
                  others: bool = False) -> tuple[tuple[float, float, float], int] | None:
        """Return a message's joint positions and stamp, or drop and count it."""
        values = joint_positions(msg.name, msg.position, names, others=others)
        if values is None:
            self._drop(input_name, joint_problem(msg.name, msg.position, names,
                                                 others=others) or 'range')
            return None
        stamp = stamp_to_ns(msg.header.stamp)
        problem = gate.check(stamp)
        if problem:
            self._drop(input_name, problem, f'stamp {stamp} ns')
            return None
        return values, stamp

    def _on_setpoint(self, msg: JointState) -> None:
        accepted = self._accepted('setpoints', msg, self.setpoint_gate)
        if accepted is not None:
            start = time.perf_counter_ns()
            self._answer(self.core.on_setpoint(accepted[1], accepted[0], msg.velocity), start)

    def _take_setpoints(self) -> None:
        reader = self.setpoint_reader
        assert reader is not None
        message = reader.take()
        while message is not None:
            self._on_setpoint(message)
            message = reader.take()

    def _on_state(self, msg: JointState) -> None:
        if self.setpoint_reader is not None:
            self._take_setpoints()
        accepted = self._accepted('states', msg, self.state_gate, self.state_names,
                                  self.other_joints)
        if accepted is not None:
            start = time.perf_counter_ns()
            self._answer(self.core.on_state(accepted[1], accepted[0]), start)

    def _realtime_cycle(self) -> None:
        """Answer every state that has arrived and watch the inputs (the loop thread)."""
        reader = self.state_reader
        assert reader is not None
        reader.wait(max(0.0, self.next_watch - time.monotonic()))
        msg = reader.take()
        while msg is not None:
            self._on_state(msg)
            msg = reader.take()
        if time.monotonic() >= self.next_watch:
            self.next_watch = time.monotonic() + self.watch_period
            self._take_setpoints()
            self._answer(self.core.watchdog())

    def _answer(self, answer: Answer, start: int | None = None) -> None:
        """Publish an answer's command and report its events; time a cycle from ``start``."""
        command = answer.command
        if command is not None:
            self._publish(command)
            if start is not None and not command.safe:
                end = time.perf_counter_ns()
                with self.stats_lock:
                    self.stats.record(command.stamp_ns, start, end)
        for event in answer.events:
            self._on_input_event(event)

    def _publish(self, command: Command) -> None:
        """Publish a command on every output (and log a non-finite output it replaced)."""
        if command.nonfinite is not None:
            self.get_logger().error(
                f'non-finite controller output {list(command.nonfinite)}: controller states '
                'reset, zero volts published', throttle_duration_sec=1.0)
        voltages = command.voltages
        if self.publisher is not None:
            message = self.command
            set_stamp(message.header.stamp, command.stamp_ns)
            message.effort = voltages
            self.publisher.publish(message)
        if self.array_publisher is not None:
            order = self.array_order
            self.array_command.data = [voltages[order[0]], voltages[order[1]],
                                       voltages[order[2]]]
            self.array_publisher.publish(self.array_command)

    def _on_input_event(self, event: InputEvent) -> None:
        """Log an input that went stale or recovered, and publish the diagnostics."""
        text = event.describe()
        if not event.stale:
            self.get_logger().info(text)
        elif event.what == JOINT_STATES and not self.count_publishers(
                self.resolve_topic_name('joint_states')):
            # Their source left the graph (a simulator that has run its steps, under
            # ros2 launch): the end of the input. A publisher that is there but silent
            # (or killed: DDS keeps it for its lease) is the fault that deserves the ERROR.
            self.get_logger().warning(f'{text} (no publisher left)')
        else:
            self.get_logger().error(text)
        self._publish_diagnostics()

    # -- diagnostics ----------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        with self.stats_lock:
            summary = self.stats.summary_and_reset()
        level, message, values = self.core.status(summary)
        values.update(self.drops.values())
        values['rejected_parameter_changes'] = self.guard.rejected
        values.update(self.scheduling.values())
        self.diagnostics.publish(diagnostics_array(self, 'control loop', level, message,
                                                   values))


def main(args: list[str] | None = None) -> int:
    """Run the controller node."""
    return run_node(ControllerNode, args, 'controller', CONTROLLER)


if __name__ == '__main__':
    raise SystemExit(main())
