"""
Shared helpers of the benchmarks: figures and results files, ROS environment, /proc sampling.

Every benchmark writes ``bench/results/<name>.json`` (or ``$BENCH_RESULTS/<name>.json``: see
:data:`RESULTS`): a JSON list of figures, each an object (:data:`FIGURE_FIELDS`)

``name, value, unit``
    the measured figure;
``floor, ratio``
    the same quantity for the middleware (or hand-written) floor measured in the same run,
    and ``value / floor`` (both ``null`` when the figure has no floor);
``target, target_on, comparison, met``
    the target, whether it applies to the ``value`` or the ``ratio``, ``'<='`` or ``'>='``,
    and whether it was met (``target`` and ``met`` are ``null`` for figures reported for
    information only);
``note``
    how it was measured, or what limits it.

Context (machine, raw statistics, logs) goes to ``bench/results/details/<name>.json``. The keys
each benchmark writes are listed in ``bench/schema.py`` (checked by ``make bench-smoke``).
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import math
import os
from pathlib import Path
import platform
import sys
import threading
import time
from typing import Any, Iterable, Sequence

import numpy as np
from resonant_ctrl.graph.environment import node_environment

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / 'bench'
#: Where the results go: ``bench/results`` (the committed figures of full runs), or the folder
#: ``$BENCH_RESULTS`` names (``bench/smoke.py`` points it to a temporary one).
RESULTS = Path(os.environ.get('BENCH_RESULTS') or BENCH / 'results')
DETAILS = RESULTS / 'details'
LOGS = RESULTS / 'logs'
PYTHON = sys.executable
CLI = str(Path(sys.executable).with_name('resonant-ctrl'))

_CLK_TCK = os.sysconf('SC_CLK_TCK')
_PAGE = os.sysconf('SC_PAGE_SIZE')

#: Offsets from BENCH_DOMAIN_BASE (default 210) of each benchmark's ROS domain: never the
#: same domain for two runs that may overlap (the graph tests use 150..189). ``BENCH_DOMAIN``
#: puts every benchmark in that one domain instead (``bench/smoke.py``, which runs them one at a
#: time in a domain it has leased).
DOMAIN_OFFSETS = {
    'realtime_floor': 0, 'realtime': 1, 'lockstep_floor': 2, 'lockstep': 3,
    'logger_floor': 4, 'logger': 5, 'soak': 6, 'executor': 7, 'controller': 8,
    'namespaces': 9,
    'introspection': 10,
}


def domain(name: str) -> int:
    """Return the ROS_DOMAIN_ID of benchmark ``name`` ($BENCH_DOMAIN, else the base + offset)."""
    offset = DOMAIN_OFFSETS[name]
    if os.environ.get('BENCH_DOMAIN'):
        value, origin = int(os.environ['BENCH_DOMAIN']), 'BENCH_DOMAIN'
    else:
        base = int(os.environ.get('BENCH_DOMAIN_BASE', '210'))
        value, origin = base + offset, f'BENCH_DOMAIN_BASE={base}'
    if not 0 <= value <= 232:
        raise ValueError(f'ROS_DOMAIN_ID {value} out of range ({origin})')
    return value


def ros_env(domain_id: int, tool: bool = False, **extra: str) -> dict[str, str]:
    """
    Return the environment of a ROS process in ``domain_id``, discovering this host only.

    ``tool``: a user's tool beside the graph (rmw's default transports), not a graph process.
    """
    return node_environment(domain_id, isolated=True, graph=not tool, **extra)


# -- figures ------------------------------------------------------------------------------

#: The fields of every figure, in the order :func:`figure` writes them.
FIGURE_FIELDS = ('name', 'value', 'unit', 'floor', 'ratio', 'target', 'target_on', 'comparison',
                 'met', 'note')
#: The keys :func:`write_results` puts first in every details file.
CONTEXT_KEYS = ('benchmark', 'finished', 'machine')


def _clean(value: Any) -> Any:
    """Return ``value`` as plain JSON data (numpy scalars to Python, NaN/inf to ``None``)."""
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_clean(v) for v in value.tolist()]
    return value


def figure(name: str, value: float | None, unit: str, floor: float | None = None,
           target: float | None = None, comparison: str = '<=', target_on: str = 'value',
           note: str = '') -> dict[str, Any]:
    """
    Return one figure, with its ratio to the floor and whether it meets its target.

    Parameters
    ----------
    name, value, unit
        The figure.
    floor
        The same quantity measured on the floor in the same run, or ``None``.
    target
        The target (``None``: reported for information).
    comparison
        ``'<='`` (lower is better) or ``'>='``.
    target_on
        ``'value'`` or ``'ratio'``: what the target bounds.
    note
        How it was measured or what limits it.

    Returns
    -------
    dict
        The figure as it is stored in the results file.

    """
    if comparison not in ('<=', '>='):
        raise ValueError(f'comparison must be <= or >=, got {comparison!r}')
    if target_on not in ('value', 'ratio'):
        raise ValueError(f'target_on must be value or ratio, got {target_on!r}')
    ok = value is not None and math.isfinite(value)
    ratio = None
    if ok and floor is not None and math.isfinite(floor) and floor != 0:
        ratio = value / floor
    met = None
    if target is not None:
        subject = value if target_on == 'value' else ratio
        if subject is None or not math.isfinite(subject):
            met = False
        else:
            met = bool(subject <= target if comparison == '<=' else subject >= target)
    return _clean({'name': name, 'value': value if ok else None, 'unit': unit, 'floor': floor,
                   'ratio': ratio, 'target': target, 'target_on': target_on,
                   'comparison': comparison, 'met': met, 'note': note})


def machine() -> dict[str, Any]:
    """Return what the figures depend on: CPUs, Python, rclpy, load at the time."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass

    def version(dist: str) -> str | None:
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return None

    return {
        'cpu_count': os.cpu_count(), 'cpu_model': model, 'kernel': platform.release(),
        'python': platform.python_version(), 'rclpy': version('ros-rclpy'),
        'rmw': os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)'),
        'numpy': version('numpy'), 'loadavg': list(os.getloadavg()),
    }


def write_results(name: str, figures: Sequence[dict[str, Any]],
                  details: dict[str, Any] | None = None) -> Path:
    """
    Write ``results/<name>.json`` (the figures) and ``results/details/<name>.json``.

    Both are written to a ``.tmp`` file first and renamed, so that a reader never sees half a
    file. Returns the path of the figures file.
    """
    RESULTS.mkdir(parents=True, exist_ok=True)
    DETAILS.mkdir(parents=True, exist_ok=True)
    context = {'benchmark': name, 'finished': datetime.datetime.now().astimezone().isoformat(
        timespec='seconds'), 'machine': machine()}
    if os.environ.get('BENCH_BUSY_BEFORE'):
        # Set by run_all.py: cores the machine kept busy just before this benchmark started.
        context['busy_before_cores'] = float(os.environ['BENCH_BUSY_BEFORE'])
    context.update(details or {})
    path = RESULTS / f'{name}.json'
    for target, data in ((path, list(figures)), (DETAILS / f'{name}.json', context)):
        tmp = target.with_name(target.name + '.tmp')
        tmp.write_text(json.dumps(_clean(data), indent=1, ensure_ascii=False) + '\n')
        tmp.replace(target)
    return path


def print_figures(title: str, figures: Iterable[dict[str, Any]]) -> None:
    """Print figures as a small table on stdout."""
    print(f'== {title}')
    for f in figures:
        def fmt(x: Any) -> str:
            return '-' if x is None else f'{x:.4g}'
        target = '-'
        if f['target'] is not None:
            scale = ' x floor' if f['target_on'] == 'ratio' else ''
            target = f'{f["comparison"]} {f["target"]:g}{scale}'
        met = {True: 'yes', False: 'NO', None: ''}[f['met']]
        print(f'  {f["name"]:<52} {fmt(f["value"]):>10} {f["unit"]:<6} floor {fmt(f["floor"]):>9}'
              f' ratio {fmt(f["ratio"]):>7}  target {target:<14} {met}')
    sys.stdout.flush()


# -- statistics ---------------------------------------------------------------------------

def percentiles(values: Sequence[float] | np.ndarray,
                points: Sequence[float] = (50, 99, 99.9)) -> dict[str, float]:
    """Return ``{'p50': ..., 'p99': ..., 'p99.9': ..., 'max': ..., 'mean': ..., 'count': n}``."""
    data = np.asarray(values, dtype=float)
    if not data.size:
        return {**{f'p{p:g}': math.nan for p in points}, 'max': math.nan, 'mean': math.nan,
                'count': 0}
    result = {f'p{p:g}': float(v) for p, v in zip(points, np.percentile(data, points))}
    result.update(max=float(data.max()), mean=float(data.mean()), count=int(data.size))
    return result


# -- /proc ----------------------------------------------------------------------------------

def cpu_seconds(pid: int) -> float | None:
    """Return the user + system CPU time of process ``pid`` [s] (``None`` once it is gone)."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return None
    fields = text[text.rindex(')') + 2:].split()
    # fields[0] is field 3 (state) of proc(5): utime and stime are fields 14 and 15.
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


def rss_bytes(pid: int) -> int | None:
    """Return the resident set size of process ``pid`` [bytes] (``None`` once it is gone)."""
    try:
        return int(Path(f'/proc/{pid}/statm').read_text().split()[1]) * _PAGE
    except (OSError, IndexError, ValueError):
        return None


def system_busy_seconds() -> float:
    """
    Return the CPU time of every process on the machine [s]: the sum over /proc/<pid>/stat.

    User + system time of each process plus that of its reaped children, so that a process
    that exits between two readings still counts (in its parent). Not the ``cpu`` line of
    /proc/stat: that total is sampled at the timer tick and misses loops that sleep at 1 kHz
    (measured here: a process busy 23 % of each millisecond shows as 1 %).
    """
    total = 0
    for entry in os.scandir('/proc'):
        if not entry.name.isdigit():
            continue
        try:
            with open(f'/proc/{entry.name}/stat') as stream:
                text = stream.read()
        except OSError:
            continue
        fields = text[text.rindex(')') + 2:].split()
        total += int(fields[11]) + int(fields[12]) + int(fields[13]) + int(fields[14])
    return total / _CLK_TCK


def steal_seconds() -> float:
    """
    Return the CPU time the hypervisor has given to other guests since boot [s] (``steal``).

    From the ``cpu`` line of /proc/stat: the host's own accounting of the time this VM's
    virtual CPUs were ready but not running, the noise no process of this machine shows.
    """
    fields = Path('/proc/stat').read_text().split('\n', 1)[0].split()
    return int(fields[8]) / _CLK_TCK if len(fields) > 8 else 0.0


def machine_busy(seconds: float = 1.0) -> float:
    """Return how many cores the machine's processes used over the next ``seconds``."""
    start, t0 = system_busy_seconds(), time.monotonic()
    time.sleep(seconds)
    return max(0.0, (system_busy_seconds() - start) / (time.monotonic() - t0))


class ProcSampler:
    """
    Sample CPU time and RSS of named processes from /proc every ``interval`` seconds.

    ``pids`` is a callable returning ``{name: pid}`` (processes may appear late). Samples are
    ``(monotonic time, {name: (cpu_s, rss_bytes)})``.
    """

    def __init__(self, pids: Any, interval: float = 1.0) -> None:
        """Prepare; call :meth:`start`."""
        self.pids = pids
        self.interval = interval
        self.samples: list[tuple[float, dict[str, tuple[float, int]]]] = []
        self.system: list[tuple[float, float]] = []
        self.steal: list[tuple[float, float]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> ProcSampler:
        """Start sampling in a daemon thread."""
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop sampling."""
        self._stop.set()
        self._thread.join()

    def sample(self) -> None:
        """Take one sample now."""
        now = time.monotonic()
        self.system.append((now, system_busy_seconds()))
        self.steal.append((now, steal_seconds()))
        row = {}
        for name, pid in dict(self.pids()).items():
            cpu, rss = cpu_seconds(pid), rss_bytes(pid)
            if cpu is not None and rss is not None:
                row[name] = (cpu, rss)
        self.samples.append((now, row))

    def _run(self) -> None:
        while not self._stop.is_set():
            self.sample()
            self._stop.wait(self.interval)

    def cpu_share(self, start: float, end: float) -> dict[str, float]:
        """Return each process's CPU use [cores] between two monotonic times (nearest samples)."""
        inside = [(t, row) for t, row in self.samples if start <= t <= end]
        shares = {}
        if len(inside) < 2:
            return shares
        (t0, first), (t1, last) = inside[0], inside[-1]
        for name in first:
            if name in last and t1 > t0:
                shares[name] = (last[name][0] - first[name][0]) / (t1 - t0)
        return shares

    def other_cpu(self, start: float, end: float) -> float | None:
        """
        Return the cores busy with anything but the sampled processes between two times.

        The CPU of every process on the machine (:func:`system_busy_seconds`) minus the
        sampled processes': other users' load (and this benchmark's own driver), the noise
        behind a figure.
        """
        inside = [(t, busy) for t, busy in self.system if start <= t <= end]
        if len(inside) < 2 or inside[-1][0] <= inside[0][0]:
            return None
        total = (inside[-1][1] - inside[0][1]) / (inside[-1][0] - inside[0][0])
        return max(0.0, total - sum(self.cpu_share(start, end).values()))

    def stolen_cpu(self, start: float, end: float) -> float | None:
        """Return the cores the hypervisor took for other guests between two times."""
        inside = [(t, stolen) for t, stolen in self.steal if start <= t <= end]
        if len(inside) < 2 or inside[-1][0] <= inside[0][0]:
            return None
        return (inside[-1][1] - inside[0][1]) / (inside[-1][0] - inside[0][0])

    def rss_series(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Return (times [s], RSS [bytes]) of one process."""
        rows = [(t, row[name][1]) for t, row in self.samples if name in row]
        if not rows:
            return np.zeros(0), np.zeros(0)
        t, rss = zip(*rows)
        return np.asarray(t), np.asarray(rss, dtype=float)


def rss_growth(times: np.ndarray, rss: np.ndarray, skip_s: float = 10.0) -> dict[str, float]:
    """Return the RSS at start and end of a series and its growth (fit slope) after ``skip_s``."""
    if len(times) < 3:
        return {'first_mib': math.nan, 'last_mib': math.nan, 'slope_kib_per_min': math.nan}
    keep = times - times[0] >= skip_s
    if keep.sum() < 3:
        keep = np.ones_like(times, dtype=bool)
    t, r = times[keep], rss[keep]
    slope = float(np.polyfit(t - t[0], r, 1)[0]) if np.ptp(t) > 0 else math.nan
    return {'first_mib': float(r[0] / 2 ** 20), 'last_mib': float(r[-1] / 2 ** 20),
            'max_mib': float(r.max() / 2 ** 20), 'slope_kib_per_min': slope * 60 / 1024}


def logger_available() -> bool:
    """Return whether the recorder node (``resonant_ctrl.nodes.mcap_logger``) exists."""
    import importlib.util
    return importlib.util.find_spec('resonant_ctrl.nodes.mcap_logger') is not None


# -- the ping-pong floor ------------------------------------------------------------------

def run_pingpong(mode: str, count: int, domain_id: int, executor: str = 'events',
                 period: float = 1e-3, timeout: float | None = None, qos: str = 'stream',
                 env: dict[str, str] | None = None, timer: str = 'executor',
                 rt_priority: int | None = None) -> dict[str, Any]:
    """
    Run ``bench/pingpong.py`` (pong, then ping) in ``domain_id``; return the ping's records.

    The records get ``cpu_cores`` (per side, over the ping's measured span, from /proc) and
    ``wall_s`` (the span of the measured cycles). ``rt_priority`` (default: the realtime
    graph's critical pair's in realtime, none in lockstep) puts both sides on SCHED_FIFO.
    """
    if rt_priority is None:
        from resonant_ctrl.params import CRITICAL_PRIORITY
        rt_priority = CRITICAL_PRIORITY if mode == 'realtime' else 0
    import subprocess
    import tempfile
    env = ros_env(domain_id, **(env or {}))
    script = str(BENCH / 'pingpong.py')
    options = ['--executor', executor, '--qos', qos, '--mode', mode,  # the mode sets the QoS
               '--rt-priority', str(rt_priority)]
    if timeout is None:
        timeout = 60.0 + count * period * 3
    with tempfile.TemporaryDirectory(prefix='bench_pingpong_') as work:
        out = Path(work) / 'ping.json'
        pong = subprocess.Popen([PYTHON, script, 'pong'] + options, env=env,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        ping = subprocess.Popen([PYTHON, script, 'ping', '--count', str(count),
                                 '--period', str(period), '--out', str(out), '--timer', timer]
                                + options,
                                env=env, stdin=subprocess.DEVNULL,
                                start_new_session=True)
        sampler = ProcSampler(lambda: {'ping': ping.pid, 'pong': pong.pid}, 0.5).start()
        try:
            code = ping.wait(timeout)
        finally:
            sampler.stop()
            stop_process(pong)
            stop_process(ping)
        if code != 0 or not out.is_file():
            raise RuntimeError(f'ping-pong {mode} exited with code {code}')
        records = json.loads(out.read_text())
    # The ping's counters start when it has seen the pong: use the samples after that.
    start = sampler.samples[0][0] + 0.0
    rows = [t for t, row in sampler.samples if 'ping' in row]
    span = (records['end_ns'] - records['start_ns']) * 1e-9
    end = rows[-1] if rows else start
    records['cpu_cores'] = sampler.cpu_share(max(start, end - span), end)
    records['other_cores'] = sampler.other_cpu(max(start, end - span), end)
    records['stolen_cores'] = sampler.stolen_cpu(max(start, end - span), end)
    records['wall_s'] = span
    return records


def stop_process(process: Any, timeout: float = 5.0) -> int | None:
    """Stop a process started with ``start_new_session``: SIGINT, then SIGTERM, SIGKILL."""
    import signal
    import subprocess
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        if process.poll() is not None:
            break
        try:
            process.send_signal(sig)
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            continue
        except ProcessLookupError:
            break
    return process.poll()


def realtime_records_stats(records: dict[str, Any], skip_s: float = 1.0) -> dict[str, Any]:
    """
    Return the loop statistics of realtime records (ping or probed simulator).

    ``records`` has ``tick_ns`` (timer callback times, one per cycle k), ``publish_ns``
    (state k published), ``receive_ns`` (answer k first received, -1 never) and
    ``period_ns``. The first ``skip_s`` seconds after the first answer are left out (discovery
    and start-up); so is the last cycle, which has no next tick.
    """
    ticks = np.asarray(records['tick_ns'], dtype=np.int64)
    published = np.asarray(records['publish_ns'], dtype=np.int64)
    received = np.asarray(records['receive_ns'], dtype=np.int64)
    n = min(len(ticks), len(published), len(received))
    ticks, published, received = ticks[:n], published[:n], received[:n]
    answered = np.flatnonzero(received >= 0)
    if not answered.size:
        return {'cycles': 0}
    first = answered[0]
    begin = int(np.searchsorted(ticks, ticks[first] + int(skip_s * 1e9)))
    window = np.arange(begin, n - 1)  # the last cycle has no next tick
    got = received[window] >= 0
    latency = (received[window][got] - published[window][got]) * 1e-3
    on_time = got & (received[window] < ticks[window + 1])
    period = np.diff(ticks[begin:]) * 1e-3
    nominal = records['period_ns'] * 1e-3
    return {
        'cycles': int(window.size), 'skipped_cycles': int(begin), 'first_answer': int(first),
        'window_s': [float(ticks[begin] * 1e-9), float(ticks[n - 1] * 1e-9)],
        'answered': int(got.sum()), 'on_time': int(on_time.sum()),
        'on_time_share': float(on_time.mean()) if window.size else math.nan,
        'latency_us': percentiles(latency),
        'period_us': percentiles(period),
        'jitter_us': percentiles(np.abs(period - nominal)),
    }


# -- the node graph -----------------------------------------------------------------------

class LineLog:
    """A text sink for the supervisor: keeps each line with its monotonic time, and a file."""

    def __init__(self, path: Path | None = None) -> None:
        """Open ``path`` for the log (if given)."""
        self.lines: list[tuple[float, str]] = []
        self._partial = ''
        self._file = None
        if path is not None:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(path, 'w')

    def write(self, text: str) -> int:
        """Collect complete lines."""
        self._partial += text
        *complete, self._partial = self._partial.split('\n')
        now = time.monotonic()
        for line in complete:
            self.lines.append((now, line))
            if self._file is not None:
                self._file.write(f'{now:.3f} {line}\n')
        return len(text)

    def flush(self) -> None:
        """Flush the file."""
        if self._file is not None:
            self._file.flush()

    def isatty(self) -> bool:
        """Never a terminal: the supervisor prints plain progress lines."""
        return False

    def close(self) -> None:
        """Close the file."""
        if self._file is not None:
            self._file.close()
            self._file = None

    def find(self, pattern: str) -> tuple[float, Any] | None:
        """Return (time, match) of the first line matching the regular expression, or None."""
        import re
        regex = re.compile(pattern)
        for t, line in self.lines:
            match = regex.search(line)
            if match:
                return t, match
        return None


def run_graph(mode: str, loops: int, domain_id: int, bag: Path | None = None,
              probe_out: Path | None = None, log_path: Path | None = None,
              sample_interval: float = 1.0,
              overrides: dict[str, dict[str, Any]] | None = None,
              extra_args: dict[str, list[str]] | None = None,
              compose: bool = False) -> dict[str, Any]:
    """
    Run the whole graph as ``resonant-ctrl run`` does (without the analysis); sample /proc.

    ``compose``: the graph's nodes in one process (``run --compose``), sampled as ``graph``.

    The plan is ``resonant_ctrl.graph.plan_graph`` of the default config; with ``probe_out``
    the simulator runs as ``bench/probe_motor_sim.py`` (the same node, timestamped);
    ``extra_args`` appends ROS arguments to a node's command line (e.g. a remap). Returns
    ``code`` (the supervisor's), ``log`` (:class:`LineLog`), ``sampler`` (:class:`ProcSampler`
    of every node process), ``rtf`` (the simulator's final figure, or None), ``wall_s``.
    """
    import dataclasses
    import tempfile
    from resonant_ctrl.config import default_config
    from resonant_ctrl.graph import plan_graph, Supervisor
    log = LineLog(log_path)
    with tempfile.TemporaryDirectory(prefix='bench_graph_') as work:
        plan = plan_graph(default_config(), Path(work), mode, loops, bag, domain_id,
                          overrides=overrides, compose=compose)
        nodes = []
        for launch in plan.nodes:
            if launch.name == 'motor_sim' and probe_out is not None:
                command = [PYTHON, str(BENCH / 'probe_motor_sim.py')] + launch.command[3:]
                launch = dataclasses.replace(
                    launch, command=command,
                    env=dict(launch.env, BENCH_PROBE_OUT=str(probe_out)))
            if extra_args and launch.name in extra_args:
                launch = dataclasses.replace(
                    launch, command=launch.command + list(extra_args[launch.name]))
            nodes.append(launch)
        plan = dataclasses.replace(plan, nodes=nodes)
        supervisor = Supervisor(plan, out=log)

        def pids() -> dict[str, int]:  # one entry per process (a composed one: its name)
            running = {launch.name: supervisor.processes.get(launch.node_names[0])
                       for launch in plan.nodes}
            return {name: p.pid for name, p in running.items()
                    if p is not None and p.returncode is None}
        sampler = ProcSampler(pids, sample_interval).start()
        start = time.monotonic()
        try:
            code = supervisor.run()
        finally:
            sampler.stop()
            log.close()
        wall = time.monotonic() - start
    found = log.find(r'finished: .* rtf=([0-9.]+)')
    return {'code': code, 'log': log, 'sampler': sampler, 'wall_s': wall,
            'rtf': float(found[1].group(1)) if found else None, 'plan_period': plan.period,
            'duration': plan.duration}


def load_probe(path: Path) -> dict[str, Any]:
    """Read the records that ``probe_motor_sim.py`` saved."""
    with np.load(path) as data:
        records = {key: data[key] for key in ('tick_ns', 'publish_ns', 'receive_ns')}
        records.update(json.loads(str(data['meta'])))
    return records
