"""
A node's process has no shared-memory transport; a tool beside it keeps rmw's defaults.

What ``resonant_ctrl.graph.transport`` is for: Fast DDS names the receive thread of each
transport (``dds.shm.<port>``, ``dds.udp.<port>``), so the threads of a started node say which
transports its participant has.
"""

from pathlib import Path
import time

from support.probes import SCRIPT as PROBES
from support.ros import CONFIG, domain_id, Process, processes, python

#: A generous deadline for a node to create its participant on a loaded machine [s].
START_DEADLINE = 90.0


def _transport_threads(pid: int) -> set[str]:
    """Return the kinds of DDS receive threads of process ``pid`` ({'shm', 'udp'} at most)."""
    kinds = set()
    for comm in Path(f'/proc/{pid}/task').glob('*/comm'):
        try:
            name = comm.read_text().strip()
        except OSError:
            continue  # the thread ended
        if name.startswith(('dds.shm.', 'dds.udp.')) and name != 'dds.shm.wdog':
            kinds.add(name.split('.')[1])
    return kinds


def _wait_for_udp(process: Process) -> set[str]:
    deadline = time.monotonic() + START_DEADLINE
    while time.monotonic() < deadline and process.popen.poll() is None:
        kinds = _transport_threads(process.popen.pid)
        if 'udp' in kinds:
            time.sleep(0.5)  # the transports are created together; take the whole set
            return _transport_threads(process.popen.pid)
        time.sleep(0.1)
    raise AssertionError(f'no DDS receive thread within {START_DEADLINE} s: '
                         f'{process.output()[-2000:]}')


def test_a_graph_node_receives_over_udp_only_and_a_tool_also_over_shared_memory(tmp_path):
    domain = domain_id()
    with processes() as started:
        # Started as ros2 run starts it, with a tool's environment: the node leaves the
        # shared memory out itself. Lockstep: it waits for /clock, idle.
        graph = Process(python('-m', 'resonant_ctrl.nodes.trajectory', '--ros-args',
                               '--params-file', str(CONFIG)), domain, tmp_path, 'graph',
                        tool=True)
        # A plain rclpy subscriber, as a user's ros2 topic echo: rmw's default transports.
        tool = Process(python(PROBES, 'echo', '--out', str(tmp_path / 'echo.json')), domain,
                       tmp_path, 'tool', tool=True)
        started += [graph, tool]
        assert _wait_for_udp(graph) == {'udp'}, graph.output()
        assert _wait_for_udp(tool) == {'udp', 'shm'}, tool.output()
