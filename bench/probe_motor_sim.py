"""
The real ``motor_sim`` node with a probe: when it published each state and got each command.

    probe_motor_sim.py --ros-args ...   (the node's own arguments; output: $BENCH_PROBE_OUT)

Runs :class:`resonant_ctrl.nodes.motor_sim.MotorSimNode` unchanged under ``run_node``, with
three timestamps (``time.perf_counter_ns``, CLOCK_MONOTONIC, as the CPU sampler's) stored in
arrays allocated and touched before the first step, so that the probe neither allocates on the
hot path nor grows the process's memory, indexed by the grid sample k (from the state's stamp):
the timer callback that published state k, state k published (the call that publishes it), and
command k received (the first arrival; k from its stamp). A sample the simulator skipped (its
tick came more than a period late) has no publish time, and its grid instant as tick. When the
node is destroyed (``run_node`` then ends the process with ``os._exit``), the arrays and the
node's own counters go to ``$BENCH_PROBE_OUT`` (``.npz``: ``tick_ns``, ``publish_ns``,
``receive_ns`` and ``meta``, read by ``benchlib.load_probe``). Realtime mode only.
"""

from __future__ import annotations

from array import array
import json
import os
import sys
import time

import numpy as np
from resonant_ctrl.nodes.common import run_node, stamp_to_ns
from resonant_ctrl.nodes.motor_sim import MotorSimNode
from sensor_msgs.msg import JointState

#: Cycles recorded when the run has no planned duration (then the probe stops recording).
_UNLIMITED = 3_600_000
#: Grid samples allowed before the path starts (the graph's start-up) [samples of 1 ms].
_START_UP = 120_000


class ProbedMotorSim(MotorSimNode):
    """``MotorSimNode`` that timestamps its ticks, published states and received commands."""

    def __init__(self, out: str | None = None) -> None:
        """Declare the node; configure allocates the probe arrays; save them to ``out``."""
        super().__init__()
        self.probe_out = out

    def configure(self) -> None:
        """Build the node, then allocate (and touch) the probe arrays."""
        super().configure()
        # Sample k of the wall-clock grid from the simulator's first one: the states before
        # the path starts (the graph's start-up) come first.
        n = (self.total_steps + _START_UP if self.total_steps else _UNLIMITED) + 2
        self.probe_n = n
        self.tick_ns = array('q', [-1]) * n
        self.publish_ns = array('q', [-1]) * n
        self.receive_ns = array('q', [-1]) * n
        self.probe_ticks = 0
        self.probe_tick = 0
        self.probe_last = -1

    def _index(self, stamp_ns: int) -> int:
        plant = self.plant
        return -1 if plant is None else (stamp_ns - plant.first_ns) // self.ts_ns

    def _realtime_tick(self) -> None:
        self.probe_tick = time.perf_counter_ns()
        self.probe_ticks += 1
        super()._realtime_tick()

    def _publish_state(self, stamp_ns: int) -> None:
        now = time.perf_counter_ns()
        k = self._index(stamp_ns)
        if 0 <= k < self.probe_n:
            self.tick_ns[k] = self.probe_tick
            self.publish_ns[k] = now
            self.probe_last = k
        super()._publish_state(stamp_ns)

    def _on_command(self, msg: JointState, arrival: int = 0) -> None:
        # Realtime: taken at the tick with its arrival time (system clock) in ``arrival``.
        now = time.perf_counter_ns()
        if arrival:
            now -= time.time_ns() - arrival
        k = self._index(stamp_to_ns(msg.header.stamp))
        if 0 <= k < self.probe_n and self.receive_ns[k] < 0:
            self.receive_ns[k] = now
        super()._on_command(msg, arrival)

    def save(self, path: str) -> None:
        """Write the records (grid samples up to the last published) and the counters."""
        n = self.probe_last + 1
        ticks = np.frombuffer(self.tick_ns, dtype=np.int64)[:n].copy()
        if n and self.plant is not None:
            # A sample the simulator skipped (a tick more than a period late) had no tick: its
            # deadline is its grid instant, where its tick was due.
            missing = ticks < 0
            monotonic_first = self.plant.first_ns - (time.time_ns() - time.perf_counter_ns())
            grid = monotonic_first + np.arange(n, dtype=np.int64) * self.ts_ns
            ticks[missing] = grid[missing]
        counts = self.plant.counts if self.plant is not None else None
        meta = {'period_ns': self.ts_ns, 'steps': self.step, 'ticks': self.probe_ticks,
                'late': counts.late_commands if counts else None,
                'held': counts.held_periods if counts else None,
                'skipped': counts.skipped if counts else None,
                'stale': self.stale_commands, 'dropped': self.drops.total()}
        np.savez(path, tick_ns=ticks,
                 publish_ns=np.frombuffer(self.publish_ns, dtype=np.int64)[:n],
                 receive_ns=np.frombuffer(self.receive_ns, dtype=np.int64)[:n],
                 meta=np.array(json.dumps(meta)))

    def destroy_node(self) -> None:
        """Save the records to ``probe_out`` (if given), then destroy the node."""
        try:
            if self.probe_out:
                self.save(self.probe_out)
        finally:
            super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """Run the probed simulator; save the records to ``$BENCH_PROBE_OUT``."""
    out = os.environ.get('BENCH_PROBE_OUT') or None
    # The records are saved in destroy_node: run_node ends the process after that.
    return run_node(lambda: ProbedMotorSim(out), args)


if __name__ == '__main__':
    sys.exit(main())
