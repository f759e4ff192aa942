"""
The controller node: three discrete resonant controllers at 1 kHz, one per joint.

Subscribes ``/joint_setpoints`` and ``/joint_states`` (sensor_msgs/JointState) and the latched
``/trajectory/omega0`` (std_msgs/Float64); publishes ``/motor_commands`` (JointState, ``effort``
= motor voltages [V], stamped with the stamp of the state it answers) and ``/diagnostics``.

In lockstep mode a command is computed when the setpoint and the state with the same stamp
have both arrived; in realtime mode every state is answered at once, with the setpoint of its
own instant: the references are published ahead on the same sample grid (in bursts, taken from
an unspun subscription when a state arrives: no wake-up per setpoint), so the setpoint
stamped like the state is normally there, and otherwise the latest earlier one is extrapolated
with its velocity (:class:`resonant_ctrl.controller.setpoints.SetpointBuffer`; the counts are on
``/diagnostics``). A state from before the first setpoint is not answered (the path has not
started). In realtime the process runs on real-time scheduling (``rt_priority``,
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
"""

from __future__ import annotations

import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from resonant_ctrl.config import bank_settings
from resonant_ctrl.controller.bank import ControllerBank
from resonant_ctrl.controller.setpoints import SetpointBuffer
from resonant_ctrl.monitoring import (
    DropCounter, Freshness, joint_positions, joint_problem, StampGate)
from resonant_ctrl.nodes.common import (
    declare_parameters, diagnostics_array, DIAGNOSTICS_QOS, diagnostics_timer,
    enter_realtime_scheduling, JOINT_NAMES, LATCHED_QOS, ParameterGuard, run_node, stamp_to_ns,
    stream_qos, TakenSubscription, until_shutdown)
from resonant_ctrl.params import CONTROLLER, JOINTS
from resonant_ctrl.timing import LoopStatistics
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

__all__ = ['bank_settings', 'ControllerNode', 'main']

#: How many unmatched lockstep setpoints or states are kept (a few hundred ms at 1 kHz).
_PENDING_LIMIT = 2000
_ZERO = [0.0, 0.0, 0.0]


class ControllerNode(Node):
    """Three resonant controllers answering each joint state with motor voltages."""

    def __init__(self) -> None:
        """Declare parameters, design the controllers and wire the topics."""
        super().__init__('controller')
        self.values = declare_parameters(self, CONTROLLER)
        self.lockstep = self.values['mode'] == 'lockstep'
        # The robustness figures of every design need scipy.optimize: import it now, so that
        # the first design (when omega0 arrives, maybe while the loop runs) does not pause the
        # node for the 0.4 s of the import.
        import scipy.optimize  # noqa: F401
        self.topic_omega0 = math.nan
        self.bank: ControllerBank | None = None
        if self.values['omega0'] > 0.0:
            self.bank = ControllerBank(bank_settings(self.values, self.values['omega0']))
            self._log_design('initial design')
        self.guard = ParameterGuard(self, CONTROLLER, self.values, self._check_parameters)
        self.stats = LoopStatistics(self.values['ts'])
        self.drops = DropCounter(('setpoints', 'states', 'omega0'))
        tolerance = int(round(self.values['future_tolerance'] * 1e9))
        self.setpoint_gate = StampGate(tolerance, self._now_ns)
        self.state_gate = StampGate(tolerance, self._now_ns)
        self.pending_setpoints: dict[int, tuple[float, float, float]] = {}
        self.pending_states: dict[int, tuple[float, float, float]] = {}
        self.latest_setpoint: tuple[float, float, float] | None = None
        self.setpoints = SetpointBuffer(horizon_ns=int(self.values['stale_timeout'] * 1e9))
        self.unanswered: list[tuple[Any, tuple, tuple]] = []
        self.last_stamp: Any = None
        self.nonfinite_outputs = 0
        self.safe_cycles = 0
        self.stale_events = 0
        self.zero_on_stale = self.values['stale_action'] == 'zero'
        self.setpoint_age = Freshness(self.values['stale_timeout'], time.monotonic)
        self.state_age = Freshness(self.values['stale_timeout'], time.monotonic)
        self.command = JointState()
        self.command.name = list(JOINT_NAMES)
        self.command.effort = [0.0, 0.0, 0.0]
        self.publisher = self.create_publisher(JointState, 'motor_commands',
                                               stream_qos(self.values['mode']))
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                 DIAGNOSTICS_QOS)
        qos = stream_qos(self.values['mode'])
        self.setpoint_reader: TakenSubscription | None = None
        if self.lockstep:
            self.create_subscription(JointState, 'joint_setpoints',
                                     self._on_setpoint, qos)
        else:
            # The setpoints arrive ahead, in bursts: taken when a state needs them, they cost
            # the critical process no wake-up and no callback of their own.
            self.setpoint_reader = TakenSubscription(self, JointState, 'joint_setpoints', qos,
                                                     'setpoint_reader')
        self.create_subscription(JointState, 'joint_states', self._on_state, qos)
        self.create_subscription(Float64, 'trajectory/omega0',
                                 self._on_omega0, LATCHED_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        diagnostics_timer(self, self.values['diagnostics_period'], self._publish_diagnostics)
        if not self.lockstep:
            self.create_timer(min(self.values['stale_timeout'] / 4.0, 0.05),
                              until_shutdown(self, self._watchdog))
        self.scheduling = enter_realtime_scheduling(self, self.values)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # -- design ---------------------------------------------------------------------------

    def _omega0(self, values: dict[str, Any]) -> float:
        return values['omega0'] if values['omega0'] > 0.0 else self.topic_omega0

    def _check_parameters(self, values: dict[str, Any]) -> None:
        omega0 = self._omega0(values)
        if not math.isfinite(omega0):
            return  # nothing to design yet: the values alone were valid
        settings = bank_settings(values, omega0)
        if self.bank is not None and settings == self.bank.settings:
            return
        # Raises ValueError with the reason, which rejects the change and keeps the old design.
        first = self.bank is None
        self.bank = (self.bank.retuned(settings) if self.bank is not None
                     else ControllerBank(settings))
        after = ('' if self.last_stamp is None
                 else f' after the cycle stamped {stamp_to_ns(self.last_stamp)} ns')
        self._log_design(f're-designed{after}')
        self._resume_watch()
        if first:
            waiting, self.unanswered = self.unanswered, []
            for cycle in waiting:
                self._answer(*cycle)

    def _resume_watch(self) -> None:
        """
        Restart the input ages after a design: the node was busy, not the inputs.

        A design with its robustness figures takes 10-50 ms, the first one 0.4 s (it imports
        scipy.optimize); what arrived meanwhile is queued, and without this the watchdog would
        take the node's own pause for stale setpoints and command zero volts.
        """
        if self.lockstep or not hasattr(self, 'setpoint_age'):
            return
        now = time.monotonic()
        for age in (self.setpoint_age, self.state_age):
            if age.last is not None and not age.stale:
                age.last = now

    def _log_design(self, what: str) -> None:
        assert self.bank is not None
        figures = ', '.join(f'{name}: Ms={r.Ms.value:.3f} Mp={r.Mp.value:.3f}'
                            for name, r in zip(JOINTS, self.bank.robustness()))
        s = self.bank.settings
        self.get_logger().info(
            f'{what}: omega0={s.omega0:.6g} rad/s, lambda='
            f'{[j.lam for j in s.joints]}, harmonics={s.harmonics}, method={s.method}, '
            f'ts={s.ts}; {figures}')

    def _on_omega0(self, msg: Float64) -> None:
        if not (math.isfinite(msg.data) and 0.0 < msg.data <= 1000.0):
            self._drop('omega0', 'nonfinite' if not math.isfinite(msg.data) else 'range',
                       f'omega0 = {msg.data!r} (must be > 0 and <= 1000 rad/s)')
            return
        if self.values['omega0'] == 0.0:
            previous, self.topic_omega0 = self.topic_omega0, msg.data
            try:
                self._check_parameters(self.values)
            except ValueError as error:
                self.topic_omega0 = previous
                self._drop('omega0', 'design', f'cannot design for omega0 = {msg.data}: {error}')
        else:
            self.topic_omega0 = msg.data

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if self.bank is None:
            response.success, response.message = False, 'no design yet (omega0 unknown)'
            return response
        self.bank.reset()
        response.success, response.message = True, 'controller states reset'
        return response

    def _drop(self, input_name: str, reason: str, what: str = '') -> None:
        self.drops.add(input_name, reason)
        self.get_logger().warning(
            f'dropped {input_name} message ({reason}){": " + what if what else ""}; '
            f'{self.drops.total(input_name)} so far', throttle_duration_sec=1.0)

    # -- the 1 kHz path -------------------------------------------------------------------

    @staticmethod
    def _positions(msg: JointState) -> tuple[float, float, float] | None:
        return joint_positions(msg.name, msg.position)

    def _reject(self, input_name: str, msg: JointState) -> None:
        self._drop(input_name, joint_problem(msg.name, msg.position) or 'range')

    def _accepted(self, input_name: str, msg: JointState,
                  gate: StampGate) -> tuple[tuple[float, float, float], int] | None:
        """Return a message's joint positions and stamp, or drop and count it."""
        values = joint_positions(msg.name, msg.position)
        if values is None:
            self._reject(input_name, msg)
            return None
        stamp = stamp_to_ns(msg.header.stamp)
        problem = gate.check(stamp)
        if problem:
            self._drop(input_name, problem, f'stamp {stamp} ns')
            return None
        return values, stamp

    def _on_setpoint(self, msg: JointState) -> None:
        accepted = self._accepted('setpoints', msg, self.setpoint_gate)
        if accepted is None:
            return
        setpoint, stamp = accepted
        if not self.lockstep:
            self.latest_setpoint = setpoint
            self.setpoints.add(stamp, setpoint, msg.velocity)
            if self.setpoint_age.seen(time.monotonic()):
                self._recovered('setpoints')
            return
        state = self.pending_states.pop(stamp, None)
        if state is None:
            self._remember(self.pending_setpoints, stamp, setpoint)
        else:
            self._answer(msg.header.stamp, setpoint, state)

    def _take_setpoints(self) -> None:
        reader = self.setpoint_reader
        assert reader is not None
        message = reader.take()
        while message is not None:
            self._on_setpoint(message)
            message = reader.take()

    def _on_state(self, msg: JointState) -> None:
        if not self.lockstep:
            self._take_setpoints()
        accepted = self._accepted('states', msg, self.state_gate)
        if accepted is None:
            return
        state, stamp = accepted
        if not self.lockstep:
            now = time.monotonic()
            if self.state_age.seen(now):
                self._recovered('joint states')
            if self.latest_setpoint is not None:
                if self.setpoint_age.expired(now):
                    self._went_stale('setpoints', self.setpoint_age)
                if self.setpoint_age.stale:
                    self._answer_stale(msg.header.stamp, state)
                else:
                    setpoint = self.setpoints.at(stamp)
                    if setpoint is not None:
                        self._answer(msg.header.stamp, setpoint, state)
            return
        setpoint = self.pending_setpoints.pop(stamp, None)
        if setpoint is None:
            self._remember(self.pending_states, stamp, state)
        else:
            self._answer(msg.header.stamp, setpoint, state)

    @staticmethod
    def _remember(pending: dict, stamp: int, value: tuple[float, float, float]) -> None:
        if len(pending) >= _PENDING_LIMIT:
            pending.pop(next(iter(pending)))
        pending[stamp] = value

    def _answer(self, stamp: Any, setpoint: tuple[float, float, float],
                state: tuple[float, float, float]) -> None:
        bank = self.bank
        if bank is None:
            # No ω0 yet: in lockstep the simulator waits for this answer, so keep the cycle
            # until the first design; in realtime the simulator holds zero volts meanwhile.
            if self.lockstep:
                self.unanswered.append((stamp, setpoint, state))
            return
        start = time.perf_counter_ns()
        voltages = bank.update(setpoint, state)
        if not math.isfinite(voltages[0] + voltages[1] + voltages[2]):
            voltages = self._nonfinite_output(voltages)
        command = self.command
        command.header.stamp = stamp
        command.effort = voltages
        self.publisher.publish(command)
        self.last_stamp = stamp
        self.stats.record(stamp_to_ns(stamp), start, time.perf_counter_ns())

    def _nonfinite_output(self, voltages: list[float]) -> list[float]:
        self.nonfinite_outputs += 1
        assert self.bank is not None
        self.bank.reset()
        self.get_logger().error(f'non-finite controller output {list(voltages)}: controller '
                                'states reset, zero volts published', throttle_duration_sec=1.0)
        return _ZERO

    # -- realtime: stale inputs -----------------------------------------------------------

    def _answer_stale(self, stamp: Any, state: tuple[float, float, float]) -> None:
        """Answer a state while the setpoints are stale: zero volts, or hold the last one."""
        self.safe_cycles += 1
        if not self.zero_on_stale:
            assert self.latest_setpoint is not None
            self._answer(stamp, self.latest_setpoint, state)
            return
        self._publish_zero(stamp)

    def _publish_zero(self, stamp: Any) -> None:
        command = self.command
        command.header.stamp = stamp
        command.effort = _ZERO
        self.publisher.publish(command)
        self.last_stamp = stamp

    def _watchdog(self) -> None:
        self._take_setpoints()
        now = time.monotonic()
        if self.setpoint_age.expired(now):
            self._went_stale('setpoints', self.setpoint_age)
        if self.state_age.expired(now):
            # No state to answer: command zero once (the simulator holds the last command),
            # stamped as the answer to the last state so that it is not out of order.
            if self.last_stamp is not None:
                self._publish_zero(self.last_stamp)
            self._went_stale('joint states', self.state_age)

    def _went_stale(self, what: str, age: Freshness) -> None:
        self.stale_events += 1
        if self.bank is not None and (what == 'joint states' or self.zero_on_stale):
            self.bank.reset()  # the states no longer match the plant: restart from zero
        action = ('zero volts' if what == 'joint states' or self.zero_on_stale
                  else 'holding the last setpoint')
        text = (f'{what} stale: no good message for {age.age(time.monotonic()):.3f} s (timeout '
                f'{age.timeout:g} s): {action}')
        if what == 'joint states' and not self.count_publishers(
                self.resolve_topic_name('joint_states')):
            # Their source left the graph (a simulator that has run its steps, under
            # ros2 launch): the end of the input. A publisher that is there but silent (or
            # killed: DDS keeps it for its lease) is the fault that deserves the ERROR.
            self.get_logger().warning(f'{text} (no publisher left)')
        else:
            self.get_logger().error(text)
        self._publish_diagnostics()

    def _recovered(self, what: str) -> None:
        self.get_logger().info(f'{what} fresh again: control resumes')
        self._publish_diagnostics()

    # -- diagnostics ----------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        summary = self.stats.summary_and_reset()
        stale = [name for name, age in (('setpoints', self.setpoint_age),
                                        ('joint states', self.state_age)) if age.stale]
        if stale:
            level, message = DiagnosticStatus.ERROR, (
                f'{" and ".join(stale)} stale: safe output ('
                f'{"zero volts" if self.zero_on_stale or "joint states" in stale else "hold"})')
        elif self.bank is None:
            level, message = DiagnosticStatus.WARN, 'waiting for omega0'
        elif summary['cycles'] == 0:
            level, message = DiagnosticStatus.WARN, 'no cycles in this period'
        elif summary['missed'] > 0 or summary['late'] > 0:
            level, message = DiagnosticStatus.WARN, 'late or missed cycles'
        else:
            level, message = DiagnosticStatus.OK, 'running'
        values: dict[str, Any] = dict(summary)
        values.update(self.drops.values())
        values['rejected_parameter_changes'] = self.guard.rejected
        values['nonfinite_outputs'] = self.nonfinite_outputs
        if not self.lockstep:
            values['setpoint_age_s'] = self.setpoint_age.age()
            values['state_age_s'] = self.state_age.age()
            values['stale_events'] = self.stale_events
            values['safe_cycles'] = self.safe_cycles
            values['setpoints_exact'] = self.setpoints.exact
            values['setpoints_extrapolated'] = self.setpoints.extrapolated
            values['states_before_first_setpoint'] = self.setpoints.missing
        values.update(self.scheduling.values())
        if self.bank is not None:
            values['omega0'] = self.bank.settings.omega0
            values['saturated_joints'] = sum(c.saturated for c in self.bank.controllers)
        self.diagnostics.publish(diagnostics_array(self, 'control loop', level, message,
                                                   values))

    def destroy_node(self) -> None:
        """Destroy the setpoint reader, then this node."""
        if self.setpoint_reader is not None:
            self.setpoint_reader.destroy()
            self.setpoint_reader = None
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the controller node."""
    return run_node(ControllerNode, args, 'controller', CONTROLLER)


if __name__ == '__main__':
    raise SystemExit(main())
