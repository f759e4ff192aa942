"""
What each benchmark writes: the one list of keys that ``make bench-smoke`` checks.

Every benchmark writes into the results folder (``bench/results``, or ``$BENCH_RESULTS``:
``benchlib.RESULTS``). :data:`OUTPUTS` has one :class:`Output` per benchmark, under the name it
writes its results as (``executor`` for ``executor_idle.py``, ``realtime`` and ``soak`` for
``realtime_loop.py``, as in ``run_all.py`` and the steps of ``bench/smoke.py``):

``<name>.json``
    a list of figures (``benchlib.figure``), each with every field of
    ``benchlib.FIGURE_FIELDS``; :attr:`Output.figures` lists the names that must be there, as
    patterns where ``*`` stands for any text (the names that carry a count or a choice of the
    command line);
``details/<name>.json``
    the context (``benchlib.CONTEXT_KEYS`` first); :attr:`Output.details` lists paths in it,
    ``/`` between the levels (:func:`missing_paths`): a level ``*`` stands for every element of
    a list or every value of an object, a level such as ``lockstep_*`` for every key that fits
    it, and there must be at least one;
other files
    :attr:`Output.files`, glob patterns under the results folder that must each match a
    non-empty file.

When a benchmark gains or loses a figure or a key, change its entry here (and nowhere else):
``bench/smoke.py`` checks every run against it with :func:`check`.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
import re
from typing import Any

from benchlib import CONTEXT_KEYS, FIGURE_FIELDS


@dataclasses.dataclass(frozen=True)
class Output:
    """The figures, detail keys and files one benchmark writes."""

    figures: tuple[str, ...] = ()
    details: tuple[str, ...] = ()
    files: tuple[str, ...] = ()


#: The nodes whose CPU the graph benchmarks always report (the graph has more: see
#: ``realtime_loop.NODES``).
_GRAPH_CPU = ('CPU motor_sim', 'CPU controller', 'CPU whole graph',
              'CPU used by other processes meanwhile (noise)',
              'CPU stolen by the hypervisor meanwhile (noise)')
_EXECUTOR_CASES = ('idle node, EventsExecutor.spin()',
                   'idle node, EventsExecutor spin_once loop (run_node)',
                   '1 kHz timer, EventsExecutor.spin()',
                   '1 kHz timer, EventsExecutor spin_once loop (run_node)',
                   '1 kHz timer, SingleThreadedExecutor spin_once loop')
_FLOOR_VARIANTS = ('timer-thread', 'best-effort', 'single-threaded')
_PERCENTILES = ('p50', 'p99', 'p99.9', 'max', 'mean', 'count')

OUTPUTS: dict[str, Output] = {
    # -- the figures of make bench --------------------------------------------------------
    'controller_step': Output(
        figures=('ControllerBank.update, three joints', 'DiscreteController.step, one joint',
                 *(f'controller node {mode}: whole cycle {p}, {reader}'
                   for mode in ('realtime', 'lockstep') for p in ('p50', 'p99')
                   for reader in ('no reader', 'one reader in another process')),
                 'controller node realtime: _on_state -> _answer p99, one reader',
                 'for scale: JointState CDR -> Python (deserialize_message)'),
        details=('library_us/step', 'library_us/bank', 'library_us/biquad',
                 'library_us/biquads', 'library_us/numpy',
                 *(f'node_{mode}/{key}' for mode in ('realtime', 'lockstep')
                   for key in ('answered', 'dropped_inputs', 'deserialize_us',
                               'stats/alone_cycle/p50', 'stats/alone_cycle/p99',
                               'stats/alone_floor/p99', 'stats/reader_cycle/p99',
                               'stats/reader_floor/p99')),
                 'node_realtime/stats/alone_state/p99', 'node_realtime/stats/reader_state/p99')),
    'mujoco_step': Output(
        figures=('RigidArmBank.step, one 1 ms period (RK4, * sub-steps of * ms)',
                 'for scale: MotorBank.step (linear, exact ZOH)'),
        details=('steps', 'repeat', 'linear_us',
                 *(f'{case}/{key}' for case in ('default', 'fine')
                   for key in ('substep_s', 'substeps', 'integrator', 'bank_us', 'mj_step_us')))),
    'paths': Output(
        figures=('state of *, speed.law constant', 'state of *, speed.law cosine'),
        details=('floor_us', 'cases/*/us_per_state')),
    'namespaces': Output(
        figures=('lockstep *: Table 1 equal to a single run',
                 'lockstep *: real-time factor beside the other',
                 'realtime * Hz *: run passed (time base kept)',
                 'realtime * Hz *: commands within one period',
                 'realtime * Hz *: simulated / wall time'),
        details=('single_run_loop_max_mm', 'loadavg_end', 'lockstep/*/code',
                 'lockstep/*/loop_max_mm', 'realtime/*/*/code', 'realtime/*/*/on_time',
                 'realtime/*/*/sim_wall_ratio', 'realtime/*/*/loop_max_mm')),
    'executor': Output(
        figures=(*(f'CPU, {case}' for case in _EXECUTOR_CASES),
                 *(f'timer callbacks per second, {case}' for case in _EXECUTOR_CASES
                   if case.startswith('1 kHz'))),
        details=('seconds', 'cases/*/cpu_cores', 'cases/*/tick_rate')),
    'realtime': Output(
        figures=('cycles on time (command k before step k+1)',
                 'cycles on time, whole run incl. start-up',
                 'state->command latency p50', 'state->command latency p99',
                 'state->command latency p99 vs floor', 'state->command latency p99.9',
                 'state->command latency max',
                 'simulator timer jitter p99 (|dt - 1 ms| of ticks)',
                 'simulator timer jitter max', 'simulated time / wall time (probe)',
                 'realtime Table 1: loop >= 2 max tip error',
                 'realtime Table 1: loop >= 2 max tip error vs lockstep',
                 'realtime Table 1: loop 1 max tip error',
                 'simulated time / wall time (recording), |ratio - 1|',
                 'recorder: state->command latency p50 (log times)',
                 'recorder: state->command latency p99 (log times)',
                 'recorder: /joint_states log-time jitter p99', *_GRAPH_CPU),
        details=('seconds', 'loops', 'recorded', 'loadavg_end',
                 *(f'floor/stats/latency_us/{p}' for p in _PERCENTILES),
                 'floor/stats/on_time_share', 'floor/stats/jitter_us/p99', 'floor/cpu_cores',
                 *(f'graph/stats/latency_us/{p}' for p in _PERCENTILES),
                 'graph/stats/cycles', 'graph/stats/on_time_share', 'graph/stats/window_s',
                 'graph/stats/jitter_us/p99', 'graph/stats/period_us/p99',
                 'graph/whole_run/on_time_share', 'graph/cpu_cores/motor_sim',
                 'graph/rss/motor_sim/slope_kib_per_min', 'graph/bag/latency_p99_us',
                 'graph/bag/joint_states_log_jitter_p99_us', 'graph/bag_bytes',
                 'graph/probe_counters/steps', 'graph/probe_counters/late',
                 'graph/probe_counters/stale', 'graph/probe_counters/dropped',
                 'graph/tracking/realtime_loop_max_mm', 'graph/tracking/lockstep_loop_max_mm',
                 'graph/tracking/sim_wall_ratio', 'graph/tracking/drift_us',
                 'graph/windows_10s')),
    'lockstep': Output(
        figures=('lockstep real-time factor, * loops with recording',
                 'lockstep real-time factor composed, * loops with recording',
                 'wall time per lockstep step', 'CPU-seconds per simulated second',
                 'CPU-seconds per simulated second composed', 'bag size', *_GRAPH_CPU),
        details=('loops', 'steps', 'recorded', 'loadavg_end', 'floor/wall_s', 'floor/cpu_cores',
                 'graph/rtf', 'graph/wall_s', 'graph/cpu_cores/motor_sim', 'graph/bag_bytes',
                 'graph/kept_bag', 'composed/rtf', 'composed/cpu_cores/graph')),
    'analysis': Output(
        figures=('resonant-ctrl analyze, 5-loop bag (with plots)',
                 'resonant-ctrl analyze --no-plots',
                 'start-up: import resonant_ctrl.cli.analyze',
                 'load_run (the package reading the bag), in-process'),
        details=('bag', 'bag_bytes', 'messages', 'repeat')),
    'logger': Output(
        figures=(*(f'BagWriter.write in-process, {size}, {compression}'
                   for size in ('JointState-sized (132 B)', 'PointStamped-sized (52 B)')
                   for compression in ('zstd', 'none')),
                 'mcap_logger max rate, zero drops * s, *',
                 'mcap_logger bytes/s written at that rate, *'),
        details=('logger_available', 'loadavg_end', 'writer/*/rate', 'writer/*/bytes',
                 'writer/*/bytes_per_s', 'runs/*/type', 'runs/*/best_step_rate',
                 # held: the hold level (as each of levels), or null when no level passed
                 'runs/*/publisher_bound', 'runs/*/held', 'runs/*/recorder_exit',
                 'runs/*/levels/*/rate',
                 'runs/*/levels/*/achieved_rate', 'runs/*/levels/*/published',
                 'runs/*/levels/*/received', 'runs/*/levels/*/dropped',
                 'runs/*/levels/*/passed')),
    'soak': Output(
        # The RSS figures and the per-window ones need 10 s samples and two windows of 10 s
        # or more: not in a short soak.
        figures=('cycles on time over the soak', 'CPU whole graph',
                 'CPU used by other processes meanwhile (noise)',
                 'CPU stolen by the hypervisor meanwhile (noise)'),
        details=('seconds', 'loops', 'recorded', 'stats/cycles', 'stats/on_time_share',
                 'stats/latency_us/p99', 'stats/jitter_us/p99', 'windows', 'rss', 'cpu_cores',
                 'rss_samples')),
    'tune_parallel': Output(
        # The Dask figure is left out by --no-dask: not listed.
        figures=('serial (--jobs 1), whole command',
                 '2 local workers (--jobs 2), whole command',
                 'speed-up, 2 workers vs serial, whole command',
                 'speed-up, 2 workers vs serial, sweep alone',
                 'speed-up, 2 workers vs serial, whole command, * candidates',
                 'results identical to serial (every run)',
                 'CPU used by other processes meanwhile (noise)'),
        details=('grid/factors', 'grid/harmonics', 'grid/loops', 'grid/candidates', 'repeat',
                 'large_grid/factors', 'large_grid/candidates', 'large_repeat',
                 'quiet_cores', 'quiet_pairs', 'large_quiet_pairs', 'runs/*/quiet',
                 'other_cores', 'loadavg_end', 'runs/*/grid', 'runs/*/jobs', 'runs/*/wall_s',
                 'runs/*/sweep_s', 'runs/*/cpu_s', 'runs/*/other_cores',
                 'runs/*/identical')),
    # -- by hand (not in make bench) ------------------------------------------------------
    'floor_variants': Output(
        figures=(*(f'{variant}: {label}' for variant in _FLOOR_VARIANTS
                   for label in ('on time', 'latency p50', 'latency p99', 'timer jitter p99',
                                 'CPU ping + pong')),
                 *(f'publish() p50, {n} reader process(es)' for n in range(4)),
                 *(f'publisher CPU at 1 kHz, {n} reader(s)' for n in range(4))),
        details=(*(f'{variant}/{run}/{key}' for variant in _FLOOR_VARIANTS
                   for run in ('default', 'variant')
                   for key in ('on_time_share', 'latency_us/p50', 'latency_us/p99',
                               'jitter_us/p99', 'cpu_cores', 'other_cores')),
                 *(f'fan_out_{n}/{key}' for n in range(4)
                   for key in ('p50', 'p99', 'cpu_cores')))),
    'graph_variants': Output(
        # Patterns: ``--only`` picks the variants (bench/smoke.py runs one).
        figures=('lockstep *: real-time factor', 'lockstep *: CPU whole graph',
                 'lockstep *: CPU-seconds per simulated second',
                 'realtime *: cycles on time', 'realtime *: latency p50',
                 'realtime *: latency p99', 'realtime *: CPU whole graph'),
        details=(*(f'lockstep_*/{run}/{key}' for run in ('default', 'variant')
                   for key in ('rtf', 'cpu_cores', 'per_node', 'other_cores', 'code')),
                 *(f'realtime_*/{run}/{key}' for run in ('default', 'variant')
                   for key in ('on_time', 'p50', 'p99', 'cpu_cores', 'per_node',
                               'other_cores')))),
    'introspection': Output(
        figures=('runs failing their check or a loop >= 2 above the paper',
                 'loop >= 2 max tip error, worst run', 'longest gap of /motor_commands, worst run',
                 'stale events in the logs', 'service calls unanswered',
                 'slowest service answer', 'slowest discovery of the services',
                 'messages the recorder lost, worst run'),
        details=('tools', 'loops', 'variants', 'runs/*/exit_code', 'runs/*/loop_max_mm',
                 'runs/*/max_command_gap_s', 'runs/*/service_calls',
                 'runs/*/recorder_lost')),
    'realtime_levers': Output(
        # Patterns: ``--only`` picks the variants (bench/smoke.py runs two).
        figures=tuple(f'*: {label}' for label in (
            'cycles on time', 'latency p50', 'latency p99', 'CPU whole graph',
            'loop >= 2 max tip error', 'CPU of other processes (noise)')),
        details=('seconds', 'repeat', 'variants', 'runs/*')),
    'profile_graph': Output(files=(
        *(f'profiles/*_{node}.txt'
          for node in ('trajectory', 'ik', 'controller', 'motor_sim', 'mcap_logger')),)),
    # bench/report.py --doc FILE, FILE in the results folder.
    'report': Output(files=('performance.md',)),
}


def _pattern(text: str) -> re.Pattern:
    """Return a regular expression matching ``text`` where ``*`` stands for any text."""
    return re.compile('.*'.join(re.escape(part) for part in text.split('*')), re.DOTALL)


def _read(path: Path) -> tuple[Any, str | None]:
    """Return the JSON in ``path`` and ``None``, or ``None`` and what is wrong with it."""
    if not path.is_file():
        return None, f'{path.name} was not written'
    try:
        return json.loads(path.read_text()), None
    except (OSError, ValueError) as error:
        return None, f'{path.name} is not JSON: {error}'


def missing_paths(data: Any, path: str) -> list[str]:
    """
    Return the concrete paths of ``path`` (``a/*/b``) that ``data`` lacks (empty: all there).

    A level ``*`` is every element of a list or every value of an object; a level with a ``*``
    in it (``lockstep_*``) is every key of an object that fits it (``*``: any text). Either
    must match at least one.
    """
    def walk(value: Any, levels: list[str], where: str) -> list[str]:
        if not levels:
            return []
        level, rest = levels[0], levels[1:]
        here = f'{where}/{level}' if where else level
        if '*' in level:
            if isinstance(value, list) and level == '*':
                items = list(enumerate(value))
            elif isinstance(value, dict):
                regex = _pattern(level)
                items = [(k, v) for k, v in value.items() if regex.fullmatch(str(k))]
            else:
                return [here + ' (not a list or an object)']
            if not items:
                return [here + ' (none)']
            return [m for key, v in items
                    for m in walk(v, rest, f'{where}/{key}' if where else str(key))]
        if not isinstance(value, dict) or level not in value:
            return [here]
        return walk(value[level], rest, here)

    return walk(data, path.split('/'), '')


def check(name: str, results: Path, output: Output | None = None) -> list[str]:
    """
    Return what benchmark ``name`` failed to write into ``results`` (empty: all there).

    Each problem names the file and the missing figure, key or field, e.g.
    ``lockstep.json: no figure 'bag size'`` or ``details/lockstep.json: no key graph/rtf``.
    """
    output = OUTPUTS[name] if output is None else output
    problems: list[str] = []
    if output.figures:
        figures, error = _read(results / f'{name}.json')
        if error:
            problems.append(error)
        elif not isinstance(figures, list):
            problems.append(f'{name}.json: not a list of figures')
        else:
            for i, fig in enumerate(figures):
                absent = [f for f in FIGURE_FIELDS if not isinstance(fig, dict) or f not in fig]
                if absent:
                    label = fig.get('name', f'#{i}') if isinstance(fig, dict) else f'#{i}'
                    problems.append(f'{name}.json: figure {label!r} lacks {", ".join(absent)}')
            names = [str(f.get('name')) for f in figures if isinstance(f, dict)]
            for wanted in output.figures:
                if not any(_pattern(wanted).fullmatch(n) for n in names):
                    problems.append(f'{name}.json: no figure {wanted!r}')
    if output.details:
        details, error = _read(results / 'details' / f'{name}.json')
        if error:
            problems.append(f'details/{error}')
        else:
            for path in CONTEXT_KEYS + output.details:
                problems += [f'details/{name}.json: no key {p}'
                             for p in missing_paths(details, path)]
    for pattern in output.files:
        if not any(p.is_file() and p.stat().st_size > 0 for p in results.glob(pattern)):
            problems.append(f'no (non-empty) file {pattern}')
    return problems
