"""
Recorder throughput: the highest message rate mcap_logger records with zero drops for 30 s.

    .venv/bin/python bench/logger_throughput.py [--hold 30] [--floor-hold 5]
        [--types joint_state,point_stamped] [--compressions zstd,none]
        [--start 4000] [--level-seconds 2] [--max-rate R] [--writer-messages 200000]

For each message size (JointState-sized, 132 bytes of CDR, and PointStamped-sized, 52 bytes)
and each compression (zstd and none), ``mcap_logger`` runs as its own process recording the
topics ``/bench/flood/level_<n>`` to a fresh bag, and ``bench/flood.py pub`` publishes at rising
rates (a ladder of short levels, one topic each, checked against the recorder's per-topic
``/diagnostics`` counts; from ``--start`` messages/s, ``--level-seconds`` per level, up to
``--max-rate``) and then holds the highest passing rate for ``--hold`` seconds. The
figure is the held rate if the bag, read back after the recorder closed it, holds every
message published during the hold (zero drops); bytes/s is the growth of the bag directory
during the hold (what reaches the file system); CPU is the recorder's, from /proc.

Floor, in the same run: the same ladder against ``bench/flood.py sink``, the recorder's
receive loop (raw subscriptions, a thread taking batches from an rcl wait set) without the
recording, held ``--floor-hold`` seconds. Both are bounded by the publisher (one Python
process on the same two cores): a figure marked ``publisher-bound`` is a lower bound.

Without ``mcap_logger`` this benchmarks ``resonant_ctrl.bag.writer.BagWriter.write`` directly
(see ``writer_figures``): messages per second it writes, in-process (``--writer-messages``
each), with the floor being a plain append of the same bytes to a file. That in-process figure
is always reported too.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any

import benchlib
from benchlib import figure

LEVELS = 40
SIZES = {'joint_state': 132, 'point_stamped': 52}
LABEL = {'joint_state': 'JointState-sized (132 B)', 'point_stamped': 'PointStamped-sized (52 B)'}


def dir_bytes(path: Path) -> int:
    """Return the total size of the files in ``path`` (0 if it does not exist)."""
    try:
        return sum(f.stat().st_size for f in path.iterdir() if f.is_file())
    except OSError:
        return 0


def run_config(kind: str, recorder: str, compression: str, hold: float, domain_id: int,
               work: Path, start: float = 4000.0, step: float = 2.0,
               max_rate: float = math.inf) -> dict[str, Any]:
    """Run one ladder against ``recorder`` ('logger' or 'sink'); return the summary."""
    env = benchlib.ros_env(domain_id)
    bag = work / f'{kind}_{compression}'
    if recorder == 'logger':
        topics = '[' + ','.join(f"'/bench/flood/level_{i}'" for i in range(LEVELS)) + ']'
        command = [benchlib.PYTHON, '-m', 'resonant_ctrl.nodes.mcap_logger', '--ros-args',
                   '-p', f'bag_path:={bag}', '-p', f'topics:={topics}',
                   '-p', f'compression:={compression}', '-p', 'diagnostics_period:=0.25',
                   '-p', 'discovery_period:=0.1']
    else:
        command = [benchlib.PYTHON, str(benchlib.BENCH / 'flood.py'), 'sink']
    log_path = benchlib.LOGS / f'logger_{recorder}_{kind}_{compression}.log'
    log_path.parent.mkdir(parents=True, exist_ok=True)
    out = work / f'flood_{recorder}_{kind}_{compression}.json'
    sizes: list[tuple[float, int]] = []
    stop = threading.Event()

    def sample_bag() -> None:
        while not stop.is_set():
            sizes.append((time.monotonic(), dir_bytes(bag)))
            stop.wait(0.5)

    with open(log_path, 'w') as log:
        process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT,
                                   stdin=subprocess.DEVNULL, start_new_session=True)
        sampler = benchlib.ProcSampler(lambda: {'recorder': process.pid}, 0.5).start()
        sizer = threading.Thread(target=sample_bag, daemon=True)
        sizer.start()
        try:
            pub = subprocess.run(
                [benchlib.PYTHON, str(benchlib.BENCH / 'flood.py'), 'pub', '--type', kind,
                 '--hold', str(hold), '--start', f'{start:.0f}', '--step', str(step),
                 '--max-rate', str(max_rate), '--out', str(out)], env=env, stdout=log,
                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, timeout=600)
        finally:
            time.sleep(0.5)
            code = benchlib.stop_process(process, timeout=20.0)
            stop.set()
            sizer.join()
            sampler.stop()
    if pub.returncode != 0 or not out.is_file():
        raise RuntimeError(f'flood.py pub failed ({pub.returncode}); see {log_path}')
    summary = json.loads(out.read_text())
    summary['recorder_exit'] = code
    held = summary.get('held')
    if held is not None:
        summary['recorder_cpu_cores'] = sampler.cpu_share(held['start'], held['end']).get(
            'recorder')
        inside = [(t, b) for t, b in sizes if held['start'] <= t <= held['end']]
        if len(inside) >= 2 and inside[-1][0] > inside[0][0]:
            summary['bytes_per_s'] = (inside[-1][1] - inside[0][1]) / (inside[-1][0]
                                                                       - inside[0][0])
    if recorder == 'logger':
        summary['bag_counts'] = bag_counts(bag)
        if held is not None:
            recorded = summary['bag_counts'].get(held['topic'], 0)
            summary['held_recorded'] = recorded
            summary['held_drops'] = held['published'] - recorded
        shutil.rmtree(bag, ignore_errors=True)
    return summary


def bag_counts(bag: Path) -> dict[str, int]:
    """Return the messages per topic of a closed bag ({} if it cannot be read)."""
    from resonant_ctrl.bag.reader import BagReader
    try:
        with BagReader(bag) as reader:
            return {name: info.count for name, info in reader.topics.items()}
    except Exception as error:  # noqa: B902 - report, do not fail the whole benchmark
        print(f'[logger] cannot read {bag}: {error}', flush=True)
        return {}


def writer_figures(messages: int = 200_000) -> tuple[list[dict], dict[str, Any]]:
    """
    Time ``BagWriter.write`` in-process (no ROS): messages/s and bytes/s per size and codec.

    Floor: appending the same bytes to a file opened for writing, in the same run.
    """
    from resonant_ctrl.bag.writer import BagWriter
    figures, details = [], {}
    with tempfile.TemporaryDirectory(prefix='bench_writer_') as work:
        for kind, size in SIZES.items():
            data = bytes(4) + bytes(range(size - 4))
            path = Path(work) / f'raw_{kind}'
            start = time.perf_counter()
            with open(path, 'wb') as stream:
                for _ in range(messages):
                    stream.write(data)
            floor_rate = messages / (time.perf_counter() - start)
            for compression in ('zstd', 'none'):
                bag = Path(work) / f'{kind}_{compression}'
                start = time.perf_counter()
                with BagWriter(bag, compression=compression) as writer:
                    topic = '/joint_states' if kind == 'joint_state' else '/tip/reference'
                    type_name = ('sensor_msgs/msg/JointState' if kind == 'joint_state'
                                 else 'geometry_msgs/msg/PointStamped')
                    writer.add_topic(topic, type_name, None)
                    write = writer.write
                    t0 = time.time_ns()
                    for i in range(messages):
                        write(topic, data, t0 + i * 1000, t0 + i * 1000)
                elapsed = time.perf_counter() - start
                rate = messages / elapsed
                written = dir_bytes(bag)
                details[f'{kind}_{compression}'] = {'rate': rate, 'bytes': written,
                                                    'bytes_per_s': written / elapsed}
                figures.append(figure(
                    f'BagWriter.write in-process, {LABEL[kind]}, {compression}', rate, 'msg/s',
                    floor_rate, note=f'{messages} messages incl. close; '
                                     f'{written / elapsed / 2**20:.1f} MiB/s to disk; floor: '
                                     'plain file append of the same bytes'))
    return figures, details


def main(argv: list[str] | None = None) -> int:
    """Run every configuration; write results/logger.json."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--hold', type=float, default=30.0)
    parser.add_argument('--floor-hold', type=float, default=5.0)
    parser.add_argument('--types', default='joint_state,point_stamped')
    parser.add_argument('--compressions', default='zstd,none')
    parser.add_argument('--start', type=float, default=4000.0,
                        help='first rate of the ladders [1/s]')
    parser.add_argument('--level-seconds', type=float, default=2.0,
                        help='seconds per ladder level')
    parser.add_argument('--max-rate', type=float, default=math.inf,
                        help='highest rate a ladder tries [1/s]')
    parser.add_argument('--writer-messages', type=int, default=200_000,
                        help='messages per BagWriter.write measurement')
    args = parser.parse_args(argv)
    kinds = [k for k in args.types.split(',') if k]
    compressions = [c for c in args.compressions.split(',') if c]
    figures, writer = writer_figures(args.writer_messages)
    details: dict[str, Any] = {'writer': writer, 'runs': {}}
    available = benchlib.logger_available()
    if not available:
        print('[logger] mcap_logger is not available: BagWriter.write only', flush=True)
    work = Path(tempfile.mkdtemp(prefix='bench_logger_'))
    # Each ladder starts two steps below the last result of its kind of recorder.
    seeds = {'sink': args.start, 'logger': args.start}
    ladder = {'step': args.level_seconds, 'max_rate': args.max_rate}

    def seeded(recorder: str, summary: dict[str, Any]) -> None:
        rate = (summary.get('held') or {}).get('rate') or summary.get('best_step_rate')
        if rate:
            seeds[recorder] = max(min(2000.0, args.start), rate / 1.5 ** 2)

    try:
        for kind in kinds if available else []:
            print(f'[logger] floor: bare receive loop, {LABEL[kind]}', flush=True)
            floor = run_config(kind, 'sink', 'none', args.floor_hold,
                               benchlib.domain('logger_floor'), work, seeds['sink'], **ladder)
            seeded('sink', floor)
            details['runs'][f'floor_{kind}'] = floor
            floor_rate = floor['held']['rate'] if floor.get('held') else None
            for compression in compressions:
                print(f'[logger] mcap_logger, {LABEL[kind]}, {compression}', flush=True)
                run = run_config(kind, 'logger', compression, args.hold,
                                 benchlib.domain('logger'), work, seeds['logger'], **ladder)
                seeded('logger', run)
                details['runs'][f'logger_{kind}_{compression}'] = run
                held = run.get('held')
                ok = held is not None and run.get('held_drops') == 0
                rate = held['rate'] if ok else None
                bound = ' (publisher-bound: a lower bound)' if run.get('publisher_bound') else ''
                holds = [level for level in run['levels'] if level['hold']]
                tried = ', '.join(f'{level["rate"]:.0f}' for level in holds)
                outcome = (f'held {rate:.0f}/s; recorder CPU '
                           f'{run.get("recorder_cpu_cores") or 0:.2f} cores during the hold'
                           if ok else f'no hold without drops (tried {tried or "none"}/s)')
                figures.append(figure(
                    f'mcap_logger max rate, zero drops {args.hold:g} s, {LABEL[kind]}, '
                    f'{compression}', rate, 'msg/s', floor_rate,
                    note=f'{outcome}; ladder reached {run["best_step_rate"] or 0:.0f}/s in '
                         f'{args.level_seconds:g} s levels; floor: bare receive loop held '
                         f'{args.floor_hold:g} s'
                         + (' (publisher-bound)' if floor.get('publisher_bound') else '')
                         + bound))
                figures.append(figure(
                    f'mcap_logger bytes/s written at that rate, {LABEL[kind]}, {compression}',
                    run.get('bytes_per_s') if ok else None, 'B/s',
                    note='growth of the bag directory during the hold'))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    benchlib.print_figures('recorder throughput', figures)
    details['logger_available'] = available
    details['loadavg_end'] = list(os.getloadavg())
    benchlib.write_results('logger', figures, details)
    return 0


if __name__ == '__main__':
    sys.exit(main())
