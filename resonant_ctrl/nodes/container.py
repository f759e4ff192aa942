r"""
The composed layout: several of the graph's nodes in one process, as a component container.

    ros2 run resonant_ctrl container trajectory ik controller motor_sim --ros-args \
        --params-file config/tracking.yaml

Each node is the same class as in its own process, with its own name, parameters (its section
of the params file) and lifecycle; they share one rclpy context, one participant and one
executor. The 1 kHz paths of the realtime nodes keep their own loop threads
(:class:`~resonant_ctrl.nodes.common.LoopThread`), so a tool's service call on the executor
does not delay them. ``resonant-ctrl run --compose`` starts the graph this way
(:func:`resonant_ctrl.graph.plan.plan_graph`), with each log line prefixed with its node's
name (``[controller] [INFO] ...``, :data:`resonant_ctrl.graph.plan.COMPOSED_LOG_FORMAT`),
which the supervisor reads.

When a lockstep simulator has run its steps, the process waits until every reliable subscriber
(the recorder) has acknowledged what the nodes of the process published, as the simulator alone
does in its own process, since their publishers leave with it.
"""

from __future__ import annotations

import importlib
import sys
from typing import Any, Sequence

from resonant_ctrl.nodes.common import NodeEntry, run_nodes, wait_for_acknowledgements
from resonant_ctrl.params import GRAPH_NODES, NODE_PARAMETERS

#: Each node's module and class.
NODE_CLASSES = {'trajectory': 'TrajectoryNode', 'ik': 'IkNode', 'controller': 'ControllerNode',
                'motor_sim': 'MotorSimNode'}
#: How long the nodes' publishers wait for the acknowledgements at the end, in all [s].
ACK_TIMEOUT = 30.0


def node_entries(names: Sequence[str]) -> list[NodeEntry]:
    """
    Return the run_nodes entries of ``names`` (in that order).

    Raises
    ------
    ValueError
        If a name is not one of the graph's nodes.

    """
    unknown = [name for name in names if name not in NODE_CLASSES]
    if unknown or not names:
        raise ValueError(f'cannot compose {", ".join(unknown) or "no node"}: the nodes are '
                         f'{", ".join(GRAPH_NODES)}')
    entries: list[NodeEntry] = []
    for name in names:
        module = importlib.import_module(f'resonant_ctrl.nodes.{name}')
        entries.append((getattr(module, NODE_CLASSES[name]), name, NODE_PARAMETERS[name]))
    return entries


def wait_for_the_recorder(nodes: Sequence[Any]) -> None:
    """
    Lockstep, run_nodes' last step: the recorder acknowledged what every node published.

    As the simulator alone does in its own process, since their publishers leave with it; only
    after a clean end (no exit code), and not in realtime, whose processes do not wait either.
    """
    if any(getattr(node, 'exit_code', 0) for node in nodes):
        return
    publishers = [p for node in nodes if getattr(node, 'lockstep', False)
                  for p in node.publishers]
    wait_for_acknowledgements(publishers, ACK_TIMEOUT)


def main(args: list[str] | None = None) -> int:
    """Run the nodes named before ``--ros-args`` in this process."""
    argv = list(args if args is not None else sys.argv)
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    names = argv[1:split]
    try:
        entries = node_entries(names)
    except ValueError as error:
        print(f'[ERROR] container: {error}', file=sys.stderr)
        return 2
    return run_nodes(entries, [argv[0]] + argv[split:], before_destroy=wait_for_the_recorder)


if __name__ == '__main__':
    raise SystemExit(main())
