"""
The controller node: three discrete resonant controllers at 1 kHz, one per joint.

Subscribes ``/joint_setpoints`` and ``/joint_states`` (sensor_msgs/JointState) and the latched
``/trajectory/omega0`` (std_msgs/Float64); publishes ``/motor_commands`` (JointState, ``effort``
= motor voltages [V], stamped with the stamp of the state it answers) and ``/diagnostics``.

In lockstep mode a command is computed when the setpoint and the state with the same stamp
have both arrived; in realtime mode every state is answered at once with the latest setpoint.
"""

from __future__ import annotations

import math
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from resonant_ctrl.controller.bank import BankSettings, ControllerBank, JointTuning
from resonant_ctrl.nodes.common import (
    all_finite, declare_parameters, DIAGNOSTICS_QOS, JOINT_NAMES, LATCHED_QOS, ParameterGuard,
    run_node, stamp_to_ns, STREAM_QOS)
from resonant_ctrl.params import CONTROLLER, JOINTS
from resonant_ctrl.timing import LoopStatistics
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

#: How many unmatched lockstep setpoints or states are kept (a few hundred ms at 1 kHz).
_PENDING_LIMIT = 2000


def bank_settings(values: dict[str, Any], omega0: float) -> BankSettings:
    """Return the bank settings described by the node's parameter values."""
    return BankSettings(
        joints=tuple(JointTuning(K=values[f'{j}.K'], T=values[f'{j}.T'],
                                 gear_ratio=values[f'{j}.gear_ratio'],
                                 lam=values[f'{j}.lambda'],
                                 voltage_limit=values[f'{j}.voltage_limit']) for j in JOINTS),
        omega0=omega0, ts=values['ts'], method=values['method'],
        anti_windup=values['anti_windup'])


class ControllerNode(Node):
    """Three resonant controllers answering each joint state with motor voltages."""

    def __init__(self) -> None:
        """Declare parameters, design the controllers and wire the topics."""
        super().__init__('controller')
        self.values = declare_parameters(self, CONTROLLER)
        self.lockstep = self.values['mode'] == 'lockstep'
        self.topic_omega0 = math.nan
        self.bank: ControllerBank | None = None
        if self.values['omega0'] > 0.0:
            self.bank = ControllerBank(bank_settings(self.values, self.values['omega0']))
            self._log_design('initial design')
        self.guard = ParameterGuard(self, CONTROLLER, self.values, self._check_parameters)
        self.stats = LoopStatistics(self.values['ts'])
        self.dropped = {'setpoints': 0, 'states': 0}
        self.pending_setpoints: dict[int, tuple[float, float, float]] = {}
        self.pending_states: dict[int, tuple[float, float, float]] = {}
        self.latest_setpoint: tuple[float, float, float] | None = None
        self.unanswered: list[tuple[Any, tuple, tuple]] = []
        self.command = JointState()
        self.command.name = list(JOINT_NAMES)
        self.command.effort = [0.0, 0.0, 0.0]
        self.publisher = self.create_publisher(JointState, 'motor_commands', STREAM_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                 DIAGNOSTICS_QOS)
        self.create_subscription(JointState, 'joint_setpoints', self._on_setpoint, STREAM_QOS)
        self.create_subscription(JointState, 'joint_states', self._on_state, STREAM_QOS)
        self.create_subscription(Float64, 'trajectory/omega0', self._on_omega0, LATCHED_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_timer(self.values['diagnostics_period'], self._publish_diagnostics)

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
        self._log_design('re-designed')
        if first:
            waiting, self.unanswered = self.unanswered, []
            for cycle in waiting:
                self._answer(*cycle)

    def _log_design(self, what: str) -> None:
        assert self.bank is not None
        figures = ', '.join(f'{name}: Ms={r.Ms.value:.3f} Mp={r.Mp.value:.3f}'
                            for name, r in zip(JOINTS, self.bank.robustness()))
        s = self.bank.settings
        self.get_logger().info(
            f'{what}: omega0={s.omega0:.6g} rad/s, lambda='
            f'{[j.lam for j in s.joints]}, method={s.method}, ts={s.ts}; {figures}')

    def _on_omega0(self, msg: Float64) -> None:
        if not (math.isfinite(msg.data) and msg.data > 0.0):
            self.dropped['setpoints'] += 1
            return
        self.topic_omega0 = msg.data
        if self.values['omega0'] == 0.0:
            try:
                self._check_parameters(self.values)
            except ValueError as error:
                self.get_logger().error(f'cannot design for omega0 = {msg.data}: {error}')

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        if self.bank is None:
            response.success, response.message = False, 'no design yet (omega0 unknown)'
            return response
        self.bank.reset()
        response.success, response.message = True, 'controller states reset'
        return response

    # -- the 1 kHz path -------------------------------------------------------------------

    @staticmethod
    def _positions(msg: JointState) -> tuple[float, float, float] | None:
        names, positions = msg.name, msg.position
        if len(positions) != 3:
            return None
        if list(names) != JOINT_NAMES:
            try:
                order = [list(names).index(name) for name in JOINT_NAMES]
            except ValueError:
                return None
            positions = [positions[i] for i in order]
        values = (positions[0], positions[1], positions[2])
        return values if all_finite(values) else None

    def _on_setpoint(self, msg: JointState) -> None:
        setpoint = self._positions(msg)
        if setpoint is None:
            self.dropped['setpoints'] += 1
            return
        if not self.lockstep:
            self.latest_setpoint = setpoint
            return
        stamp = stamp_to_ns(msg.header.stamp)
        state = self.pending_states.pop(stamp, None)
        if state is None:
            self._remember(self.pending_setpoints, stamp, setpoint)
        else:
            self._answer(msg.header.stamp, setpoint, state)

    def _on_state(self, msg: JointState) -> None:
        state = self._positions(msg)
        if state is None:
            self.dropped['states'] += 1
            return
        if not self.lockstep:
            if self.latest_setpoint is not None:
                self._answer(msg.header.stamp, self.latest_setpoint, state)
            return
        stamp = stamp_to_ns(msg.header.stamp)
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
        command = self.command
        command.header.stamp = stamp
        command.effort = voltages
        self.publisher.publish(command)
        self.stats.record(stamp_to_ns(stamp), start, time.perf_counter_ns())

    # -- diagnostics ----------------------------------------------------------------------

    def _publish_diagnostics(self) -> None:
        summary = self.stats.summary_and_reset()
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: control loop'
        status.hardware_id = 'resonant_ctrl'
        if self.bank is None:
            status.level, status.message = DiagnosticStatus.WARN, 'waiting for omega0'
        elif summary['cycles'] == 0:
            status.level, status.message = DiagnosticStatus.WARN, 'no cycles in this period'
        elif summary['missed'] > 0 or summary['late'] > 0:
            status.level, status.message = DiagnosticStatus.WARN, 'late or missed cycles'
        else:
            status.level, status.message = DiagnosticStatus.OK, 'running'
        values = dict(summary)
        values['dropped_setpoints'] = self.dropped['setpoints']
        values['dropped_states'] = self.dropped['states']
        values['rejected_parameter_changes'] = self.guard.rejected
        if self.bank is not None:
            values['omega0'] = self.bank.settings.omega0
            values['saturated_joints'] = sum(c.saturated for c in self.bank.controllers)
        status.values = [KeyValue(key=k, value=f'{v:.6g}' if isinstance(v, float) else str(v))
                         for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diagnostics.publish(array)


def main(args: list[str] | None = None) -> int:
    """Run the controller node."""
    return run_node(ControllerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
