"""
A realtime run that people look at: the ROS tools' probes beside it, each a real process.

The run is ``resonant-ctrl run --mode realtime`` as a user starts it; from its start
``test/support/probes.py`` runs beside it at normal priority: a new participant every 2 s that
waits for the controller's services and calls ``get``, ``list``, ``describe`` and ``set``
(``ros2 param ...``, the set writing back the value read), and a ``/diagnostics`` echo (load
only: on a loaded machine it may not have discovered the graph before the end). The probes
stop when the simulator has finished. Every call must be answered, and the run must pass its
own checks (time base, tracking within its model) with no stale input, or, when a stall
happened (the open part of issue 18: docs/performance.md), fail and name it. Timing figures
(answer times, command gaps) belong to ``bench/introspection.py``.
"""

import json
import os
import re
import signal

from support.probes import SCRIPT as PROBES
from support.ros import domain_id, Process, processes, python, start_run, stop, wait_for_line
from support.verdict import check_realtime_verdict

#: A generous deadline for one call on a loaded 2-core machine [s] (not a timing target).
CALL_DEADLINE = 60.0


def test_services_answer_and_the_loop_holds_while_tools_look(tmp_path):
    domain = domain_id()
    bag = tmp_path / 'realtime'
    run = start_run('--mode', 'realtime', '--loops', 4, '--bag', bag, domain=domain)
    lines = wait_for_line(run, '[run] realtime', timeout=180.0)
    with processes() as started:
        params = Process(python(PROBES, 'params', '--node', '/controller', '--period', '2.0',
                                '--timeout', str(CALL_DEADLINE), '--out',
                                str(tmp_path / 'params.json')), domain, tmp_path, 'params',
                         tool=True)
        echo = Process(python(PROBES, 'echo', '--out', str(tmp_path / 'echo.json')), domain,
                       tmp_path, 'echo', tool=True)
        started += [params, echo]
        lines += wait_for_line(run, '] finished:', timeout=240.0)
        for probe in (params, echo):
            os.killpg(probe.popen.pid, signal.SIGINT)
        assert params.wait(CALL_DEADLINE + 30) == 0, params.output()
        echo.wait(60)
        code = run.wait(timeout=300)
        lines += run.stdout.readlines()
    output = ''.join(lines)
    report = tmp_path / 'realtime_report' / 'report.json'
    loops = ([loop['max_error_mm'] for loop in json.loads(report.read_text())['table']['loops']]
             if report.exists() else [])
    # On a loaded machine a realtime run can still fail (before the graph left Fast DDS's
    # shared memory, every tool joining stalled it for 0.33 s: docs/performance.md); such a
    # run must fail and say why, never pass with a wrong result.
    tracked = check_realtime_verdict(code, output, loops, 0.05)
    # The recorder, on normal scheduling beside the tools, received every message: its sockets
    # and its FIFO middleware threads hold what the tools keep it from for a while.
    if tracked:
        assert re.search(r'mcap_logger: closed .*; lost in transport 0,', output), output[-3000:]
    calls = json.loads((tmp_path / 'params.json').read_text())
    assert calls['failures'] == [], calls['failures']
    for kind in ('wait', 'get', 'list', 'describe', 'set'):
        assert calls['calls'][kind] >= 1 and calls['unanswered'][kind] == 0, calls
    stop(run)
