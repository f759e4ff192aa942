"""
The motor simulator node: three motors ``K/(s(Ts+1))`` behind their gears, and the arm they move.

Subscribes ``/motor_commands`` (sensor_msgs/JointState, ``effort`` = voltages); publishes
``/joint_states`` (joint position and velocity) every step and, in lockstep mode, ``/clock``.

``dynamics``: ``linear`` integrates the paper's three decoupled motors exactly; ``mujoco`` the
same motors driving the rigid arm (link masses, gravity, joint friction) in MuJoCo
(:class:`resonant_ctrl.sim.rigid_arm.RigidArmBank`), and then also publishes
``motor_sim/load_torque`` (sensor_msgs/JointState, ``effort`` = the arm's torque on each motor
shaft [N m], the mean over the sample that ends at the stamp) with every state, on the same QoS.

``lockstep``: the simulator owns time. It publishes state k stamped ``k ts`` and advances only
when the command stamped ``k ts`` has arrived, so a run is deterministic
(:class:`resonant_ctrl.loop.plant.LockstepPlant`, which the closed-loop simulation steps too).
It waits for its subscribers before step 0 and gives up, naming the topic and the step, after
``timeout``.

``realtime``: the simulated arm lives on the wall clock, on the grid of instants ``k ts`` of
the system clock that every realtime stamp uses (:class:`resonant_ctrl.loop.plant.
WallClockPlant`). A 1 kHz timer advances the motors to the latest grid instant that has passed
(a late or skipped tick loses no time: the samples in between are integrated, and only the
latest is published) and publishes the state stamped with the instant it describes. A command
is applied from the instant it arrives, as an amplifier applies it; until the next one the
voltage holds. Commands answering a state after the next instant are counted as late, and
periods without an answer as held, on ``/diagnostics``. The first sample waits for
``wait_for_subscribers`` subscribers of ``/joint_states`` (the recorder's among them), and
``duration`` counts from the first command (the start of the path). Like an amplifier with a
watchdog, the simulator applies zero volts when no valid command has arrived for
``command_timeout`` (the controller died or hangs), reports ERROR, and takes commands again as
soon as they return. The process runs on
real-time scheduling (``rt_priority``, ``lock_memory``, ``freeze_gc``, ``cpus``:
:mod:`resonant_ctrl.scheduling`).

A command with wrong names or lengths, non-finite or absurd (beyond ±1000 V) voltages, or a
stamp out of order or from the future (lockstep: not the current step) is dropped and counted
by reason on ``/diagnostics``.
"""

from __future__ import annotations

import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.publisher import Publisher
from resonant_ctrl.config import motor_bank, start_joint_positions
from resonant_ctrl.loop.plant import FINISHED, LockstepPlant, STEPPED, WallClockPlant
from resonant_ctrl.monitoring import (
    command_problem, command_voltages, DropCounter, Freshness, StampGate)
from resonant_ctrl.nodes.common import (
    diagnostics_array, DIAGNOSTICS_QOS, diagnostics_timer, JOINT_NAMES, request_stop, run_node,
    set_stamp, stamp_to_ns, STREAM_QOS, stream_qos, TakenSubscription, until_shutdown,
    wait_for_acknowledgements)
from resonant_ctrl.nodes.managed import ManagedNode
from resonant_ctrl.params import MOTOR_SIM
from resonant_ctrl.status import format_finished, format_progress
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

EXIT_TIMEOUT = 3
#: Realtime: how long after its grid instant a tick is due [ns].
_TICK_OFFSET_NS = 20_000


class MotorSimNode(ManagedNode):
    """Closes the loop: applies motor voltages and publishes the joint states."""

    def __init__(self) -> None:
        """Declare the parameters; configure builds the motors and wires the topics."""
        super().__init__('motor_sim', MOTOR_SIM)
        self.exit_code = 0

    def configure(self) -> None:
        """Build the motors (at their start angles) and the plant, and wire the topics."""
        self.ts_ns = int(round(self.values['ts'] * 1e9))
        self.motors = motor_bank(self.values)
        self.motors.reset_joints(start_joint_positions(self.values))
        duration = self.values['duration']
        self.total_steps = int(round(duration / self.values['ts'])) if duration > 0 else 0
        self.step = 0
        self.voltages = [0.0, 0.0, 0.0]
        self.reported_late = 0
        self.drops = DropCounter(('commands',))
        self.gate = StampGate(int(round(self.values['future_tolerance'] * 1e9)),
                              lambda: self.get_clock().now().nanoseconds)
        timeout = self.values['command_timeout']
        self.command_age = Freshness(timeout, time.monotonic) if timeout > 0 else None
        self.command_timeouts = 0
        self.state = JointState()
        self.state.name = list(JOINT_NAMES)
        self.clock_msg = Clock()
        self.state_publisher = self.create_publisher(JointState, 'joint_states',
                                                     stream_qos(self.values['mode']))
        self.load_publisher: Publisher | None = None
        if self.values['dynamics'] == 'mujoco':
            self.load = JointState()
            self.load.name = list(JOINT_NAMES)
            self.load_publisher = self.create_publisher(JointState, 'motor_sim/load_torque',
                                                        stream_qos(self.values['mode']))
        self.diagnostics = self.create_publisher(DiagnosticArray, '/diagnostics',
                                                 DIAGNOSTICS_QOS)
        self.plant: WallClockPlant | None = None
        #: Lockstep: the stepping protocol.
        self.stepper: LockstepPlant | None = None
        self.first_command_ns: int | None = None
        self.wall_start = time.monotonic()
        self.last_progress = self.wall_start
        self.command_reader: TakenSubscription | None = None
        if self.lockstep:
            self.stepper = LockstepPlant(self.motors, self.ts_ns, self.total_steps)
            self.create_subscription(JointState, 'motor_commands',
                                     self.gated(self._on_command),
                                     stream_qos(self.values['mode']))
            self.clock_publisher = self.create_publisher(Clock, '/clock', STREAM_QOS)
            self.started = False
            self.waiting_since = time.monotonic()
            self.create_timer(0.02, until_shutdown(self, self._lockstep_watchdog))
        else:
            # The loop thread takes the commands at each tick with their arrival times: the
            # amplifier's semantics (each applied from its arrival) without a wake-up of its own.
            self.command_reader = self.reader(
                JointState, 'motor_commands', stream_qos(self.values['mode']), 'command_reader')
            self.next_tick_ns = 0
        diagnostics_timer(self, self.values['diagnostics_period'], self._publish_diagnostics)
        self.get_logger().info(
            f'{self.values["mode"]} simulation ({self.values["dynamics"]} dynamics), '
            f'ts={self.values["ts"]} s, '
            f'{self.total_steps or "unlimited"} steps, start q={self.motors_positions()}')
        if not self.lockstep:
            self.loop_cycle = self._realtime_cycle

    def activated(self) -> None:
        """Lockstep: the wait for the graph before step 0 starts now."""
        if self.lockstep:
            self.waiting_since = time.monotonic()

    def deactivated(self) -> None:
        """Apply zero volts, as an amplifier that is switched off."""
        self.voltages = [0.0, 0.0, 0.0]
        if self.plant is not None:
            self.plant.hold(self.voltages, time.time_ns())

    @property
    def stale_commands(self) -> int:
        """Return the lockstep commands dropped for not answering the current step."""
        return self.stepper.stale if self.stepper is not None else 0

    def motors_positions(self) -> list[float]:
        """Return the measured joint angles [rad]."""
        return list(self.motors.measured_joint_positions)

    # -- publishing -----------------------------------------------------------------------

    def _publish_state(self, stamp_ns: int) -> None:
        state = self.state
        set_stamp(state.header.stamp, stamp_ns)
        motors = self.motors
        state.position = list(motors.measured_joint_positions)
        state.velocity = list(motors.joint_velocities)
        if self.lockstep and self.step % self.values['clock_every'] == 0:
            self.clock_msg.clock = state.header.stamp
            self.clock_publisher.publish(self.clock_msg)
        if self.load_publisher is not None:
            self.load.header.stamp = state.header.stamp
            self.load.effort = list(motors.load_torques)
            self.load_publisher.publish(self.load)
        self.state_publisher.publish(state)

    def _progress(self) -> None:
        now = time.monotonic()
        period = self.values['progress_period']
        if period > 0 and now - self.last_progress >= period:
            self.last_progress = now
            sim = self._sim_time()
            extra = ''
            if self.plant is not None:
                extra = (f'lag_max={self.plant.counts.max_lag_ns * 1e-6:.3f}ms '
                         f'late={self.plant.counts.late_commands}')
            self.get_logger().info(format_progress(
                self.step, sim, sim / max(now - self.wall_start, 1e-9), extra))

    def _sim_time(self) -> float:
        """Return the simulated time since the start [s] (realtime: since the first sample)."""
        if self.plant is not None:
            return self.plant.sim_time
        return self.step * self.values['ts']

    # -- lockstep -------------------------------------------------------------------------

    def _ready(self) -> bool:
        return (self.state_publisher.get_subscription_count()
                >= self.values['wait_for_subscribers']
                and self.count_publishers(self.resolve_topic_name('motor_commands')) > 0)

    def _lockstep_watchdog(self) -> None:
        if not self.active:
            return
        now = time.monotonic()
        if not self.started:
            if self._ready():
                assert self.stepper is not None
                self.started = True
                self.wall_start = self.last_progress = self.waiting_since = now
                self.get_logger().info('graph ready: publishing step 0')
                self._publish_state(self.stepper.start())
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
        request_stop(self, EXIT_TIMEOUT)

    def _drop(self, reason: str, what: str = '') -> None:
        self.drops.add('commands', reason)
        self.get_logger().warning(
            f'dropped motor command ({reason}){": " + what if what else ""}; '
            f'{self.drops.total()} so far', throttle_duration_sec=1.0)

    def _on_command(self, msg: JointState, arrival: int = 0) -> None:
        effort = command_voltages(msg.name, msg.effort)
        if effort is None:
            self._drop(command_problem(msg.name, msg.effort))
            return
        stamp = stamp_to_ns(msg.header.stamp)
        if not self.lockstep:
            problem = self.gate.check(stamp)
            if problem:
                self._drop(problem, f'stamp {stamp} ns')
                return
            plant = self.plant
            if plant is None:
                self._drop('future', 'before the first sample')
                return
            self.voltages = [effort[0], effort[1], effort[2]]
            plant.command(self.voltages, arrival, stamp)
            if self.first_command_ns is None:
                self.first_command_ns = stamp
                self.get_logger().info(f'first command (answering the state stamped {stamp} '
                                       'ns): the loop is closed')
            if self.command_age is not None and self.command_age.seen(time.monotonic()):
                self.get_logger().info('motor commands are back: applying them')
                self._publish_diagnostics()
            return
        assert self.stepper is not None
        outcome, next_stamp = self.stepper.command(stamp, effort)
        self.step = self.stepper.step
        if outcome == FINISHED:
            self._finish()
        elif outcome == STEPPED:
            self.waiting_since = time.monotonic()
            self._publish_state(next_stamp)
            self._progress()
        else:
            self.drops.add('commands', outcome)

    def _finish(self) -> None:
        wall = time.monotonic() - self.wall_start
        sim = self._sim_time()
        extra = ''
        if self.plant is not None:
            counts = self.plant.counts
            extra = (f', late_commands={counts.late_commands}, held_periods='
                     f'{counts.held_periods}, skipped_samples={counts.skipped}, '
                     f'max_lag={counts.max_lag_ns * 1e-6:.3f} ms, '
                     f'max_command_gap={counts.max_command_gap_ns * 1e-6:.3f} ms')
        self.get_logger().info(format_finished(
            self.step, sim, f'wall={wall:.3f} s, rtf={sim / max(wall, 1e-9):.3f}, '
            f'stale_commands={self.stale_commands}, dropped_commands={self.drops.total()}{extra}'))
        if self.lockstep:
            self._wait_for_acknowledgements()
        elif self.loop is not None:
            self.loop.stop()  # from the loop thread itself: it ends after this cycle
        request_stop(self)

    def _wait_for_acknowledgements(self) -> None:
        """
        Lockstep: exit only once every reliable subscriber has every state and clock tick.

        A reliable publisher re-sends what a subscriber missed (its receive queue full on a
        loaded machine: the recorder) only while it exists, and only at its next heartbeat
        (3 s with Fast DDS's defaults): exiting at once takes the last states with it.
        Waits ``timeout`` at most.
        """
        publishers = [self.state_publisher, self.clock_publisher]
        if self.load_publisher is not None:
            publishers.append(self.load_publisher)
        late = wait_for_acknowledgements(publishers, self.values['timeout'])
        if late is not None:
            self.get_logger().warning(
                f'not every subscriber of {late.topic_name} acknowledged its last messages '
                f'within timeout = {self.values["timeout"]:g} s: they may lack them')

    # -- realtime -------------------------------------------------------------------------

    def _realtime_cycle(self) -> None:
        """One period of the loop thread: sleep to the tick, take the commands, step, publish."""
        ts_ns = self.ts_ns
        now = time.time_ns()
        if self.next_tick_ns == 0:
            # Just after a grid instant, so that each tick publishes its state right after the
            # instant it describes.
            self.next_tick_ns = (now // ts_ns + 1) * ts_ns + _TICK_OFFSET_NS
        if self.next_tick_ns > now:
            time.sleep((self.next_tick_ns - now) * 1e-9)
        # The next tick: the next grid instant (a late tick skips the ones it missed).
        self.next_tick_ns = max(self.next_tick_ns + ts_ns,
                                (time.time_ns() // ts_ns + 1) * ts_ns + _TICK_OFFSET_NS)
        reader = self.command_reader
        assert reader is not None
        taken = reader.take_received()
        while taken is not None:
            self._on_command(taken[0], taken[1])
            taken = reader.take_received()
        if self.command_age is not None:
            self._command_watchdog()
        self._realtime_tick()

    def _realtime_tick(self) -> None:
        now = time.time_ns()
        plant = self.plant
        if plant is None:
            if self.state_publisher.get_subscription_count() < self.values[
                    'wait_for_subscribers']:
                self.get_logger().info(
                    f'waiting for {self.values["wait_for_subscribers"]} subscriber(s) of '
                    f'{self.state_publisher.topic_name} before the first sample',
                    throttle_duration_sec=5.0)
                return
            self.plant = plant = WallClockPlant(self.motors, now)
            self.wall_start = self.last_progress = time.monotonic()
        elif not plant.advance(now):
            return  # no grid instant has passed since the last tick
        if self.first_command_ns is not None:
            self.step = (plant.now_ns - self.first_command_ns) // self.ts_ns
            if self.total_steps and self.step >= self.total_steps:
                self._finish()
                return
        elif time.monotonic() - self.wall_start > self.values['first_command_timeout']:
            self.get_logger().error(
                f'no {self.resolve_topic_name("motor_commands")} message '
                f'{self.values["first_command_timeout"]:g} s after the first sample '
                '(first_command_timeout): the loop never closed; is the controller running, '
                f'and subscribed to {self.state_publisher.topic_name}?')
            request_stop(self, EXIT_TIMEOUT)
            return
        self._publish_state(plant.now_ns)
        plant.published()
        self._progress()

    def _command_watchdog(self) -> None:
        age = self.command_age
        assert age is not None
        if age.expired(time.monotonic()):
            self.command_timeouts += 1
            self.voltages = [0.0, 0.0, 0.0]
            if self.plant is not None:
                self.plant.hold(self.voltages, time.time_ns())
            self.get_logger().error(
                f'no valid {self.resolve_topic_name("motor_commands")} for '
                f'{age.age():.3f} s (command_timeout {age.timeout:g} s): zero volts applied')
            self._publish_diagnostics()

    def _publish_diagnostics(self) -> None:
        plant = self.plant
        counts = plant.counts if plant is not None else None
        late = counts.late_commands if counts is not None else 0
        if self.command_age is not None and self.command_age.stale:
            level, message = DiagnosticStatus.ERROR, 'no motor commands: zero volts applied'
        elif late > self.reported_late:
            level, message = DiagnosticStatus.WARN, 'late commands'
        else:
            level, message = DiagnosticStatus.OK, 'running'
        self.reported_late = late
        values: dict[str, Any] = {
            'steps': self.step, 'late_commands': late,
            'stale_commands': self.stale_commands}
        if plant is not None and counts is not None:
            wall = time.monotonic() - self.wall_start
            values.update({
                'held_periods': counts.held_periods, 'skipped_samples': counts.skipped,
                'max_lag_s': counts.max_lag_ns * 1e-9,
                'max_command_gap_s': counts.max_command_gap_ns * 1e-9,
                'sim_wall_ratio': plant.sim_time / wall if wall > 0 else 1.0})
        values.update(self.scheduling.values())
        values.update(self.drops.values())
        values['voltages'] = ' '.join(f'{v:.6g}' for v in self.voltages)
        if self.command_age is not None:
            values['command_age_s'] = self.command_age.age()
            values['command_timeouts'] = self.command_timeouts
        self.diagnostics.publish(diagnostics_array(self, 'simulation', level, message, values))


def main(args: list[str] | None = None) -> int:
    """Run the motor simulator node."""
    return run_node(MotorSimNode, args, 'motor_sim', MOTOR_SIM)


if __name__ == '__main__':
    raise SystemExit(main())
