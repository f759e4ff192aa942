"""
The motor simulator node: three motors ``K/(s(Ts+1))`` behind their gears, exactly sampled.

Subscribes ``/motor_commands`` (sensor_msgs/JointState, ``effort`` = voltages); publishes
``/joint_states`` (joint position and velocity) every step and, in lockstep mode, ``/clock``.

``lockstep``: the simulator owns time. It publishes state k stamped ``k ts`` and advances only
when the command stamped ``k ts`` has arrived, so a run is deterministic. It waits for its
subscribers before step 0 and gives up, naming the topic and the step, after ``timeout``.

``realtime``: a wall-clock timer steps at ``1/ts`` with the latest command held (zero-order
hold); commands that did not answer the previous state in time are counted as late.
"""

from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.node import Node
from resonant_ctrl.nodes.common import (
    all_finite, declare_parameters, DIAGNOSTICS_QOS, JOINT_NAMES, ParameterGuard, run_node,
    set_stamp, stamp_to_ns, STREAM_QOS)
from resonant_ctrl.params import arm_from, ellipse_from, JOINTS, MOTOR_SIM
from resonant_ctrl.sim.motor import MotorBank, MotorModel
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

EXIT_TIMEOUT = 3


def initial_joint_positions(values: dict[str, Any]) -> list[float]:
    """Return the start joint angles: the reference's start (by IK) unless configured."""
    if values['use_initial_positions']:
        start = list(values['initial_positions'])
    else:
        ellipse, arm = ellipse_from(values), arm_from(values)
        start = list(arm.inverse(ellipse.state(0.0).position, elbow=values['arm.elbow']))
    return [q + offset for q, offset in zip(start, values['initial_offset'])]


def motor_bank(values: dict[str, Any]) -> MotorBank:
    """Return the three motors described by the parameter values."""
    counts = values['encoder_counts_per_rev'] or None
    return MotorBank([
        MotorModel(gain=values[f'{j}.K'], time_constant=values[f'{j}.T'],
                   gear_ratio=values[f'{j}.gear_ratio'], ts=values['ts'],
                   voltage_limit=values['voltage_limit'], encoder_counts_per_rev=counts,
                   noise_std=values['noise_std'], seed=values['seed'] + index)
        for index, j in enumerate(JOINTS)])


class MotorSimNode(Node):
    """Closes the loop: applies motor voltages and publishes the joint states."""

    def __init__(self) -> None:
        """Declare parameters, build the motors and wire the topics."""
        super().__init__('motor_sim')
        self.values = declare_parameters(self, MOTOR_SIM)
        self.guard = ParameterGuard(self, MOTOR_SIM, self.values)
        self.exit_code = 0
        self.lockstep = self.values['mode'] == 'lockstep'
        self.ts_ns = int(round(self.values['ts'] * 1e9))
        self.motors = motor_bank(self.values)
        self.motors.reset_joints(initial_joint_positions(self.values))
        duration = self.values['duration']
        self.total_steps = int(round(duration / self.values['ts'])) if duration > 0 else 0
        self.step = 0
        self.voltages = [0.0, 0.0, 0.0]
        self.answered = True
        self.late = 0
        self.stale = 0
        self.dropped = 0
        self.state = JointState()
        self.state.name = list(JOINT_NAMES)
        self.clock_msg = Clock()
        self.state_publisher = self.create_publisher(JointState, 'joint_states', STREAM_QOS)
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                 DIAGNOSTICS_QOS)
        self.create_subscription(JointState, 'motor_commands', self._on_command, STREAM_QOS)
        self.wall_start = time.monotonic()
        self.last_progress = self.wall_start
        if self.lockstep:
            self.clock_publisher = self.create_publisher(Clock, '/clock', STREAM_QOS)
            self.started = False
            self.waiting_since = time.monotonic()
            self.create_timer(0.02, self._lockstep_watchdog)
        else:
            self.create_timer(self.values['ts'], self._realtime_tick)
            self.create_timer(1.0, self._publish_diagnostics)
        self.get_logger().info(
            f'{self.values["mode"]} simulation, ts={self.values["ts"]} s, '
            f'{self.total_steps or "unlimited"} steps, start q={self.motors_positions()}')

    def motors_positions(self) -> list[float]:
        """Return the measured joint angles [rad]."""
        return [m.measured_joint_position for m in self.motors.motors]

    # -- publishing -----------------------------------------------------------------------

    def _publish_state(self, stamp_ns: int) -> None:
        state = self.state
        set_stamp(state.header.stamp, stamp_ns)
        motors = self.motors.motors
        state.position = [m.measured_joint_position for m in motors]
        state.velocity = [m.joint_velocity for m in motors]
        if self.lockstep and self.step % self.values['clock_every'] == 0:
            self.clock_msg.clock = state.header.stamp
            self.clock_publisher.publish(self.clock_msg)
        self.state_publisher.publish(state)

    def _progress(self) -> None:
        now = time.monotonic()
        period = self.values['progress_period']
        if period > 0 and now - self.last_progress >= period:
            self.last_progress = now
            sim = self.step * self.values['ts']
            self.get_logger().info(
                f'progress step={self.step} sim_time={sim:.3f} '
                f'rtf={sim / max(now - self.wall_start, 1e-9):.3f}')

    # -- lockstep -------------------------------------------------------------------------

    def _ready(self) -> bool:
        return (self.state_publisher.get_subscription_count()
                >= self.values['wait_for_subscribers']
                and self.count_publishers(self.resolve_topic_name('motor_commands')) > 0)

    def _lockstep_watchdog(self) -> None:
        now = time.monotonic()
        if not self.started:
            if self._ready():
                self.started = True
                self.wall_start = self.last_progress = self.waiting_since = now
                self.get_logger().info('graph ready: publishing step 0')
                self._publish_state(0)
            elif now - self.waiting_since > self.values['timeout']:
                self._fail(f'waiting for {self.values["wait_for_subscribers"]} subscriber(s) '
                           f'of {self.state_publisher.topic_name} and a publisher of '
                           f'{self.resolve_topic_name("motor_commands")} before step 0')
            return
        if now - self.waiting_since > self.values['timeout']:
            self._fail(f'no {self.resolve_topic_name("motor_commands")} message answering '
                       f'step {self.step} (t = {self.step * self.values["ts"]:.3f} s) after '
                       f'{self.values["timeout"]:g} s')

    def _fail(self, what: str) -> None:
        self.get_logger().error(f'lockstep timeout: {what}')
        self.exit_code = EXIT_TIMEOUT
        rclpy.try_shutdown()

    def _on_command(self, msg: JointState) -> None:
        effort = msg.effort
        if len(effort) != 3 or not all_finite(effort) or (
                list(msg.name) != JOINT_NAMES and len(msg.name) != 0):
            self.dropped += 1
            return
        stamp = stamp_to_ns(msg.header.stamp)
        if not self.lockstep:
            self.voltages = [effort[0], effort[1], effort[2]]
            if stamp == self.step * self.ts_ns + self.realtime_origin_ns():
                self.answered = True
            return
        if stamp != self.step * self.ts_ns or not self.started:
            self.stale += 1
            return
        self.motors.step(effort)
        self.step += 1
        if self.total_steps and self.step >= self.total_steps:
            self._finish()
            return
        self.waiting_since = time.monotonic()
        self._publish_state(self.step * self.ts_ns)
        self._progress()

    def _finish(self) -> None:
        wall = time.monotonic() - self.wall_start
        sim = self.step * self.values['ts']
        self.get_logger().info(
            f'finished: {self.step} steps, sim_time={sim:.3f} s, wall={wall:.3f} s, '
            f'rtf={sim / max(wall, 1e-9):.3f}, stale_commands={self.stale}, '
            f'dropped_commands={self.dropped}')
        rclpy.try_shutdown()

    # -- realtime -------------------------------------------------------------------------

    def realtime_origin_ns(self) -> int:
        """Return the wall-clock origin of realtime stamps [ns] (0 in lockstep)."""
        return self._origin_ns

    _origin_ns = 0

    def _realtime_tick(self) -> None:
        if self.step == 0 and self._origin_ns == 0:
            self._origin_ns = self.get_clock().now().nanoseconds
        else:
            if not self.answered:
                self.late += 1
            self.motors.step(self.voltages)
            self.step += 1
            if self.total_steps and self.step >= self.total_steps:
                self._finish()
                return
        self.answered = False
        self._publish_state(self._origin_ns + self.step * self.ts_ns)
        self._progress()

    def _publish_diagnostics(self) -> None:
        status = DiagnosticStatus()
        status.name = f'{self.get_name()}: simulation'
        status.hardware_id = 'resonant_ctrl'
        status.level = DiagnosticStatus.OK if self.late == 0 else DiagnosticStatus.WARN
        status.message = 'running' if self.late == 0 else 'late commands'
        values = {'steps': self.step, 'late_commands': self.late, 'stale_commands': self.stale,
                  'dropped_commands': self.dropped}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        array.status = [status]
        self.diagnostics.publish(array)


def main(args: list[str] | None = None) -> int:
    """Run the motor simulator node."""
    return run_node(MotorSimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
