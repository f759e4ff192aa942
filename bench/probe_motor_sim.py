"""
The real ``motor_sim`` node with a probe: when it published each state and got each command.

    probe_motor_sim.py --ros-args ...   (the node's own arguments; output: $BENCH_PROBE_OUT)

Runs :class:`resonant_ctrl.nodes.motor_sim.MotorSimNode` unchanged under ``run_node``, with
three timestamps (``time.perf_counter_ns``, CLOCK_MONOTONIC) stored in arrays allocated and
touched before the first step, so that the probe neither allocates on the hot path nor grows
the process's memory: realtime timer callback k, state k published (the call that publishes
it), and command k received (the first arrival; k from its stamp). At exit the arrays and the
node's own counters go to ``$BENCH_PROBE_OUT`` (``.npz``). Realtime mode only.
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


class ProbedMotorSim(MotorSimNode):
    """``MotorSimNode`` that timestamps its ticks, published states and received commands."""

    def __init__(self) -> None:
        """Build the node, then allocate (and touch) the probe arrays."""
        super().__init__()
        n = (self.total_steps or _UNLIMITED) + 2
        self.probe_n = n
        self.tick_ns = array('q', [-1]) * n
        self.publish_ns = array('q', [-1]) * n
        self.receive_ns = array('q', [-1]) * n
        self.probe_ticks = 0

    def _realtime_tick(self) -> None:
        now = time.perf_counter_ns()
        if self.probe_ticks < self.probe_n:
            self.tick_ns[self.probe_ticks] = now
        self.probe_ticks += 1
        super()._realtime_tick()

    def _publish_state(self, stamp_ns: int) -> None:
        now = time.perf_counter_ns()
        if self.step < self.probe_n:
            self.publish_ns[self.step] = now
        super()._publish_state(stamp_ns)

    def _on_command(self, msg: JointState) -> None:
        now = time.perf_counter_ns()
        k = (stamp_to_ns(msg.header.stamp) - self._origin_ns) // self.ts_ns
        if 0 <= k < self.probe_n and self.receive_ns[k] < 0:
            self.receive_ns[k] = now
        super()._on_command(msg)

    def save(self, path: str) -> None:
        """Write the records (cycles actually run) and the node's counters to ``path``."""
        n = min(self.probe_ticks, self.probe_n)
        drops = getattr(self, 'drops', None)
        dropped = drops.total() if drops is not None else getattr(self, 'dropped', None)
        meta = {'period_ns': self.ts_ns, 'steps': self.step, 'ticks': self.probe_ticks,
                'late': getattr(self, 'late', None), 'stale': getattr(self, 'stale', None),
                'dropped': dropped}
        np.savez(path, tick_ns=np.frombuffer(self.tick_ns, dtype=np.int64)[:n],
                 publish_ns=np.frombuffer(self.publish_ns, dtype=np.int64)[:n],
                 receive_ns=np.frombuffer(self.receive_ns, dtype=np.int64)[:n],
                 meta=np.array(json.dumps(meta)))


def main(args: list[str] | None = None) -> int:
    """Run the probed simulator; save the records to ``$BENCH_PROBE_OUT``."""
    made: list[ProbedMotorSim] = []

    def factory() -> ProbedMotorSim:
        made.append(ProbedMotorSim())
        return made[0]

    code = run_node(factory, args, exit_process=False)  # the records are saved after
    out = os.environ.get('BENCH_PROBE_OUT')
    if made and out:
        made[0].save(out)
    return code


if __name__ == '__main__':
    sys.exit(main())
