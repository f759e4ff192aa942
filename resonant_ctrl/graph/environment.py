"""
The environment of a ROS 2 process this package starts: the one place that builds it.

``resonant-ctrl run`` (:mod:`resonant_ctrl.graph.plan`), the tests (``test/support/ros.py``) and
the benchmarks (``bench/benchlib.py``) start their node processes with it.
"""

from __future__ import annotations

import os
from pathlib import Path
import sys
from typing import Mapping

from resonant_ctrl.graph.transport import graph_transport

__all__ = ['node_environment']


def node_environment(domain_id: int | None, *, isolated: bool = False,
                     base: Mapping[str, str] | None = None, graph: bool = True,
                     **extra: str) -> dict[str, str]:
    """
    Return the environment of a node process.

    Parameters
    ----------
    domain_id
        The ``ROS_DOMAIN_ID``; ``None`` keeps the one of ``base`` (if any).
    isolated
        Discover this host only whatever ``base`` says (``ROS_AUTOMATIC_DISCOVERY_RANGE`` forced
        to ``LOCALHOST``, no ``ROS_STATIC_PEERS``): what tests and benchmarks need, which must
        never meet another run's nodes. Otherwise discovery stays on this host unless ``base``
        chose otherwise.
    base
        The environment to start from (default: this process's ``os.environ``).
    graph
        A process of the graph: UDPv4 only, no shared-memory transport
        (:mod:`resonant_ctrl.graph.transport` says why). False for a tool beside the graph
        (the tests' and benchmarks' probes), which keeps rmw_fastrtps's defaults as a user's
        ``ros2`` command does.
    **extra
        Variables set last, over everything else.

    Returns
    -------
    dict
        The environment: ``AMENT_PREFIX_PATH`` starts with this interpreter's prefix when
        ROS 2 is installed there from PyPI wheels; unbuffered Python output; uncoloured ROS logs
        with the format ``[severity] message`` unless ``base`` sets one.

    """
    env = dict(os.environ if base is None else base)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    if isolated:
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        env.pop('ROS_STATIC_PEERS', None)
    else:
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    prefix = sys.prefix
    if Path(prefix, 'share', 'rclpy').is_dir():  # ROS 2 from PyPI wheels in this environment
        paths = [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
        if prefix not in paths:
            env['AMENT_PREFIX_PATH'] = os.pathsep.join([prefix] + paths)
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    env.setdefault('RCUTILS_CONSOLE_OUTPUT_FORMAT', '[{severity}] {message}')
    env.update(extra)
    if graph:  # after extra: the discovery range and transport it may set decide
        env.update(graph_transport(env))
    return env
