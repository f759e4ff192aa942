"""
A realtime run with the ROS tools' load beside it: whether the loop holds while people look.

    .venv/bin/python bench/introspection.py [--loops 4] [--repeat 3] [--tools hz,params,churn,echo]
        [--variant NAME ...] [--keep DIR]

Each run is ``resonant-ctrl run --mode realtime --loops N --bag DIR`` as a user types it. Once
the loop is closed (motor_sim's "the loop is closed") the probes of ``test/support/probes.py``
start, each a separate process at normal priority with the environment of a user's shell
(none of a variant's settings): ``hz`` deserialises every ``/joint_states`` (``ros2 topic
hz``), ``params`` is a new participant every 2 s calling get, list, describe and set on
``/controller`` (``ros2 param ...``), ``churn`` a participant joining and leaving every second,
``echo`` reads ``/diagnostics``. Per run: its exit code and its own check, the realtime Table 1
(loop >= 2 max tip error), the longest gap between two ``/motor_commands`` arriving at the
simulator, the stale events in the logs, each service call's answer time. ``--variant`` runs
the same with a lever changed (:data:`VARIANTS`), round-robin with the others.
Writes ``results/introspection.json``.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any

import benchlib
from benchlib import figure

from resonant_ctrl.status import before_finished, STALE_INPUT

ROOT = Path(__file__).resolve().parents[1]
PROBES = str(ROOT / 'test' / 'support' / 'probes.py')
RESONANT_CTRL = str(Path(sys.executable).parent / 'resonant-ctrl')
#: The paper's loop >= 2 figure [mm]: every loop >= 2 of every run must stay below it.
PAPER_LOOP2_MM = 0.013606
#: The longest admissible gap between two commands at the simulator [s].
GAP_TARGET_S = 0.005
#: Every service call must answer within this [s].
ANSWER_TARGET_S = 1.0

#: The live view's port in the ``live`` variant.
LIVE_PORT = 18765
#: The live view's CPU budget with one client [cores] (issue 20).
LIVE_CPU_TARGET = 0.15
_LIVE_CPU = re.compile(r'CPU while a client was subscribed: ([0-9.]+) cores over ([0-9.]+) s')

#: The environment of the tools' processes (``--tools-env``): what a user's shell would set.
TOOLS_ENV: dict[str, str] = {}

#: name: (what it changes, environment of the run, -p overrides of the run).
VARIANTS: dict[str, tuple[str, dict[str, str], list[str]]] = {
    'default': ('the defaults', {}, []),
    'shared-memory': ("rmw_fastrtps's own transports for the graph (shared memory and UDPv4), "
                      'as before resonant_ctrl/graph/transport.py', {
                          'FASTDDS_DEFAULT_PROFILES_FILE': str(ROOT / 'bench'
                                                               / 'fastdds_rmw_defaults.xml')},
                      []),
    'loop-threads': ('rt_threads loop in every node: FIFO for the loop thread and the user-data '
                     'receive threads only', {},
                     [a for node in ('trajectory', 'ik', 'controller', 'motor_sim')
                      for a in ('-p', f'{node}:rt_threads:=loop')]),
    'loop-threads-critical': ('rt_threads loop in controller and motor_sim; normal scheduling '
                              'for trajectory and ik', {},
                              [a for node in ('controller', 'motor_sim')
                               for a in ('-p', f'{node}:rt_threads:=loop')]
                              + [a for node in ('trajectory', 'ik')
                                 for a in ('-p', f'{node}:rt_priority:=0')]),
    'loop-others': ('rt_threads loop; the other threads SCHED_FIFO 10 below (rt_priority_others)',
                    {}, [a for node, prio in (('trajectory', 10), ('ik', 10), ('controller', 40),
                                              ('motor_sim', 40))
                         for a in ('-p', f'{node}:rt_threads:=loop',
                                   '-p', f'{node}:rt_priority_others:={prio}')]),
    'tiered': ('rt_threads loop in controller and motor_sim; trajectory and ik on normal '
               'scheduling at nice -10', {},
               [a for node in ('controller', 'motor_sim')
                for a in ('-p', f'{node}:rt_threads:=loop')]
               + [a for node in ('trajectory', 'ik')
                  for a in ('-p', f'{node}:rt_priority:=0', '-p', f'{node}:nice:=-10')]),
    'loop-nice': ('rt_threads loop in controller and motor_sim (their other threads nice -10); '
                  'trajectory and ik on normal scheduling at nice -10: FIFO only where a '
                  'cycle waits', {},
                  [a for node in ('controller', 'motor_sim')
                   for a in ('-p', f'{node}:rt_threads:=loop', '-p', f'{node}:nice:=-10')]
                  + [a for node in ('trajectory', 'ik')
                     for a in ('-p', f'{node}:rt_priority:=0', '-p', f'{node}:nice:=-10')]),
    'nice-20': ('normal scheduling at nice -20 in every node (rt_priority 0), no FIFO', {},
                [a for node in ('trajectory', 'ik', 'controller', 'motor_sim')
                 for a in ('-p', f'{node}:rt_priority:=0', '-p', f'{node}:nice:=-20')]),
    'no-fifo': ('normal scheduling in every node (rt_priority 0)', {},
                [a for node in ('trajectory', 'ik', 'controller', 'motor_sim')
                 for a in ('-p', f'{node}:rt_priority:=0')]),
    'recorder-normal': ("the recorder's middleware threads on normal scheduling "
                        '(middleware_priority 0), as before', {},
                        ['-p', 'mcap_logger:middleware_priority:=0']),
    'live': ('the live view (run --live) with a Foxglove client (the foxglove probe) '
             'subscribed to every channel it offers', {}, ['--live', str(LIVE_PORT)]),
}

_GAP = re.compile(r'max_command_gap=([0-9.]+) ms')
_LOST = re.compile(r'mcap_logger: closed .*; lost in transport (\d+)')
_LAG = re.compile(r'max_lag=([0-9.]+) ms')


def _probe(kind: str, out: Path, domain: int, log: Path, extra: list[str]) -> subprocess.Popen:
    env = benchlib.ros_env(domain, tool=True, **TOOLS_ENV)
    return subprocess.Popen([sys.executable, PROBES, kind, '--out', str(out), *extra],
                            stdout=open(log, 'w'), stderr=subprocess.STDOUT, env=env,
                            start_new_session=True)


def stop_probes(probes: dict[str, subprocess.Popen]) -> None:
    """Ask every probe to stop (SIGINT): each writes its figures and exits."""
    for process in probes.values():
        try:
            os.killpg(process.pid, signal.SIGINT)
        except ProcessLookupError:
            pass


def one_run(variant: str, loops: int, tools: list[str], domain: int, work: Path,
            index: int) -> dict[str, Any]:
    """Run one realtime graph with the probes beside it; return its figures."""
    _, extra_env, overrides = VARIANTS[variant]
    name = f'{variant}_{index}'
    bag = work / name
    env = benchlib.ros_env(domain, **extra_env)
    log_path = work / f'{name}.log'
    command = [RESONANT_CTRL, 'run', '--mode', 'realtime', '--loops', str(loops),
               '--bag', str(bag), '--domain-id', str(domain), *overrides]
    started = time.monotonic()
    run = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env,
                           text=True, start_new_session=True)
    lines: list[str] = []
    probes: dict[str, subprocess.Popen] = {}
    assert run.stdout is not None
    stopped = False
    log = open(log_path, 'w', encoding='utf-8')  # written as it comes: a stall can be watched
    for line in run.stdout:
        lines.append(line)
        log.write(line)
        log.flush()
        if not probes and 'the loop is closed' in line:
            for kind in tools + (['foxglove'] if variant == 'live' else []):
                args = {'params': ['--period', '2.0'], 'churn': ['--period', '1.0'],
                        'foxglove': ['--port', str(LIVE_PORT)]}.get(kind, [])
                probes[kind] = _probe(kind, work / f'{name}_{kind}.json', domain,
                                      work / f'{name}_{kind}.log', args)
        if not stopped and 'motor_sim' in line and '] finished:' in line:
            # The graph stops now: a call from here on would find no node to answer it.
            stop_probes(probes)
            stopped = True
    code = run.wait()
    wall = time.monotonic() - started
    log.close()
    if not stopped:
        stop_probes(probes)
    results: dict[str, Any] = {}
    for kind, process in probes.items():
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
        path = work / f'{name}_{kind}.json'
        results[kind] = json.loads(path.read_text()) if path.exists() else None
    text = ''.join(lines)
    report = bag.parent / f'{bag.name}_report' / 'report.json'
    loop_errors: list[float] = []
    if report.exists():
        table = json.loads(report.read_text())['table']
        loop_errors = [loop['max_error_mm'] for loop in table['loops']]
    gap = _GAP.search(text)
    lag = _LAG.search(text)
    lost = _LOST.search(text)
    params = results.get('params') or {}
    times = params.get('times_s') or {}
    answers = [t for kind, ts in times.items() if kind != 'wait' for t in ts]
    waits = times.get('wait', [])
    unanswered = sum((params.get('unanswered') or {}).values()) if params else None
    live_cpu = _LIVE_CPU.search(text)
    return {
        'variant': variant, 'index': index, 'exit_code': code, 'wall_s': wall,
        'passed_check': code == 0 and 'realtime tracking within its model' in text,
        'loop_max_mm': loop_errors,
        'loop2_max_mm': max(loop_errors[1:]) if len(loop_errors) > 1 else None,
        'max_command_gap_s': float(gap.group(1)) * 1e-3 if gap else None,
        'max_lag_s': float(lag.group(1)) * 1e-3 if lag else None,
        'stale_events': len(STALE_INPUT.findall(before_finished(text))),
        'service_calls': len(answers) + len(waits) + (unanswered or 0),
        'service_unanswered': unanswered,
        'service_answer_max_s': max(answers) if answers else None,
        'service_discovery_max_s': max(waits) if waits else None,
        'hz_received': (results.get('hz') or {}).get('received'),
        'churn_joins': (results.get('churn') or {}).get('joins'),
        'recorder_lost': int(lost.group(1)) if lost else None,
        'recorder_killed': 'mcap_logger was killed' in text,
        'probe_failures': params.get('failures', []),
        'live_cpu_cores': float(live_cpu.group(1)) if live_cpu else None,
        'live_received': (results.get('foxglove') or {}).get('received'),
        'run_tail': lines[-3:],
    }


def summarise(runs: list[dict[str, Any]], variant: str) -> list[dict[str, Any]]:
    """Return the figures of one variant's runs."""
    mine = [r for r in runs if r['variant'] == variant]
    passed = sum(r['passed_check'] and r['loop2_max_mm'] is not None
                 and r['loop2_max_mm'] <= PAPER_LOOP2_MM for r in mine)
    loop2 = [r['loop2_max_mm'] for r in mine if r['loop2_max_mm'] is not None]
    gaps = [r['max_command_gap_s'] for r in mine if r['max_command_gap_s'] is not None]
    answers = [r['service_answer_max_s'] for r in mine if r['service_answer_max_s'] is not None]
    waits = [r['service_discovery_max_s'] for r in mine
             if r.get('service_discovery_max_s') is not None]
    calls = sum(r['service_calls'] or 0 for r in mine)
    lost = [r['recorder_lost'] for r in mine if r.get('recorder_lost') is not None]
    unanswered = sum(r['service_unanswered'] or 0 for r in mine)
    prefix = f'{variant}: ' if variant != 'default' else ''
    live = []
    if variant == 'live':
        cores = [r['live_cpu_cores'] for r in mine if r.get('live_cpu_cores') is not None]
        received = [r['live_received'] for r in mine if r.get('live_received') is not None]
        live = [figure('live: CPU of the live view with one client, worst run',
                       max(cores) if cores else None, 'cores', target=LIVE_CPU_TARGET,
                       note='its process time while a client was subscribed'),
                figure('live: messages the client received, fewest in a run',
                       min(received) if received else None, 'messages',
                       note='every channel subscribed')]
    return live + [
        figure(f'{prefix}runs failing their check or a loop >= 2 above the paper',
               len(mine) - passed, 'runs', target=0, note=f'of {len(mine)} runs'),
        figure(f'{prefix}loop >= 2 max tip error, worst run', max(loop2) if loop2 else None,
               'mm', target=PAPER_LOOP2_MM),
        figure(f'{prefix}longest gap of /motor_commands, worst run',
               max(gaps) * 1e3 if gaps else None, 'ms', target=GAP_TARGET_S * 1e3),
        figure(f'{prefix}stale events in the logs', sum(r['stale_events'] for r in mine),
               'events', target=0),
        figure(f'{prefix}service calls unanswered', unanswered, 'calls', target=0,
               note=f'of {calls} calls'),
        figure(f'{prefix}slowest service answer', max(answers) if answers else None, 's',
               target=ANSWER_TARGET_S, note='get, list, describe, set, once found'),
        figure(f'{prefix}slowest discovery of the services', max(waits) if waits else None, 's',
               target=ANSWER_TARGET_S,
               note="a new participant finding /controller's services, as ros2 param does"),
        figure(f'{prefix}messages the recorder lost, worst run', max(lost) if lost else None,
               'messages', target=0,
               note=f'{sum(n > 0 for n in lost)} of {len(lost)} runs lost some; recorder '
                    f"killed at the stop in {sum(r.get('recorder_killed', False) for r in mine)}"),
    ]


def main(argv: list[str] | None = None) -> int:
    """Run the variants round-robin; print and write the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--loops', type=int, default=4)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--tools', default='hz,params,churn,echo')
    parser.add_argument('--variant', action='append', choices=sorted(VARIANTS))
    parser.add_argument('--keep', default=None, help='keep the bags and logs in this folder')
    parser.add_argument('--tools-env', action='append', default=[], metavar='NAME=VALUE',
                        help="set this in the tools' environment (e.g. "
                             'FASTDDS_BUILTIN_TRANSPORTS=UDPv4)')
    args = parser.parse_args(argv)
    TOOLS_ENV.update(item.split('=', 1) for item in args.tools_env)
    variants = args.variant or ['default']
    tools = [t for t in args.tools.split(',') if t]
    domain = benchlib.domain('introspection')
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix='introspection_'))
    work.mkdir(parents=True, exist_ok=True)
    runs = []
    for index in range(args.repeat):
        for variant in variants:
            result = one_run(variant, args.loops, tools, domain, work, index)
            runs.append(result)
            print(json.dumps({k: v for k, v in result.items() if k != 'run_tail'}),
                  flush=True)
    figures = [f for variant in variants for f in summarise(runs, variant)]
    benchlib.print_figures('Realtime with the ROS tools beside it', figures)
    details = {'runs': runs, 'tools': tools, 'loops': args.loops,
               'variants': {v: VARIANTS[v][0] for v in variants}}
    benchlib.write_results('introspection', figures, details=details)
    return 0


if __name__ == '__main__':
    sys.exit(main())
