"""
Check that every benchmark still runs and writes what it documents (``make bench-smoke``).

    .venv/bin/python bench/smoke.py [--only NAME,...] [--keep DIR] [--list]

Runs every benchmark of ``bench/`` (:data:`STEPS`: those of ``make bench``, the soak, and those
run by hand) with tiny counts and durations, one after the other. The results go to a fresh
temporary folder (``$BENCH_RESULTS``), never to ``bench/results``, which holds the figures of
full runs; every ROS process runs in one domain leased in 190..199 (``$BENCH_DOMAIN``, with the
lock files of ``test/support/ros.py``, whose tests lease 150..189). Each benchmark's files are
then checked against its entry in ``bench/schema.py``, the one list of what each writes. The
figures themselves mean nothing at these sizes and are not judged.

One line per benchmark; a failure names the benchmark and what is missing, or its exit code
and the end of its output, and the exit status is 1 (the folder is then kept for a look). A
script in ``bench/`` that is neither a step nor one of :data:`HELPERS` fails the run too.
``profile_graph`` is skipped, and said so, when py-spy is not installed. The helpers run
inside the benchmarks: ``pingpong.py`` (realtime, lockstep, controller_step, floor_variants),
``flood.py`` (logger), ``probe_motor_sim.py`` (realtime, soak, graph_variants, realtime_levers).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

import benchlib
import schema

#: Scripts of bench/ that are not benchmarks of their own (see the module docstring).
HELPERS = frozenset({'benchlib.py', 'schema.py', 'smoke.py', 'run_all.py', 'pingpong.py',
                     'flood.py', 'probe_motor_sim.py', 'stall_watch.py'})
#: The ROS domains the smoke run leases one of (test/support/ros.py: 150..189; bench: 210 up).
DOMAINS = (190, 199)
#: Seconds a benchmark may take here before it is stopped (they take 1 to 30).
STEP_TIMEOUT = 600.0


@dataclasses.dataclass(frozen=True)
class Step:
    """One benchmark run: its results name, script and arguments (``{work}``, ``{results}``)."""

    name: str
    script: str
    args: tuple[str, ...] = ()
    needs: str = ''  # a program that must be installed, else the step is skipped

    def command(self, work: Path, results: Path) -> list[str]:
        """Return the command line, the folders filled in."""
        return [benchlib.PYTHON, str(benchlib.BENCH / self.script)] + [
            a.format(work=work, results=results) for a in self.args]


#: In the order of ``run_all.py``, then the soak and the benchmarks run by hand.
STEPS = (
    Step('controller_step', 'controller_step.py', ('--cycles', '200', '--paced', '100',
                                                   '--repeat', '1')),
    Step('mujoco_step', 'mujoco_step.py', ('--steps', '50', '--repeat', '1')),
    Step('paths', 'paths.py', ('--number', '200', '--repeat', '1', '--accuracy', '50')),
    Step('executor', 'executor_idle.py', ('--seconds', '0.5')),
    Step('realtime', 'realtime_loop.py', ('--seconds', '1', '--floor-seconds', '0.5',
                                          '--warmup', '0.5', '--sample', '0.5')),
    Step('lockstep', 'lockstep.py', ('--loops', '1', '--keep-bag', '{work}/lockstep_bag')),
    # The bag of the step before; without it (--only), a 1-loop bag of its own.
    Step('analysis', 'analysis.py', ('--bag', '{work}/lockstep_bag', '--loops', '1',
                                     '--repeat', '1')),
    Step('logger', 'logger_throughput.py', (
        '--hold', '1', '--floor-hold', '0.5', '--types', 'joint_state',
        '--compressions', 'zstd', '--start', '1000', '--max-rate', '1500',
        '--level-seconds', '0.25', '--writer-messages', '5000')),
    Step('tune_parallel', 'tune_parallel.py', ('--factors', '3', '10', '--harmonics', '1',
                                               '--loops', '2', '--repeat', '1', '--large', '2',
                                               '--large-repeat', '1', '--tries', '1')),
    Step('soak', 'realtime_loop.py', ('--soak', '1', '--warmup', '0.5')),
    Step('floor_variants', 'floor_variants.py', ('--seconds', '0.2')),
    Step('graph_variants', 'graph_variants.py', ('--loops', '1', '--seconds', '1',
                                                 '--only', 'no-tip-actual')),
    Step('introspection', 'introspection.py', ('--loops', '1', '--repeat', '1',
                                               '--tools', 'params,echo')),
    Step('realtime_levers', 'realtime_levers.py', ('--seconds', '1', '--warmup', '0.5',
                                                   '--only', 'all-on,no-bursts')),
    # Two loops: py-spy attaches a second after the graph is ready, and must find it running.
    Step('profile_graph', 'profile_graph.py', ('--mode', 'lockstep', '--loops', '2',
                                               '--seconds', '1', '--rate', '50'),
         needs='py-spy'),
    Step('namespaces', 'namespaces.py', ('--loops', '1', '--rates', '500',
                                         '--lockstep-loops', '1')),
    Step('report', 'report.py', ('--doc', '{results}/performance.md')),
)


def uncovered() -> list[str]:
    """Return the problems of the step list: scripts without a step, steps without keys."""
    scripts = {step.script for step in STEPS}
    problems = [f'bench/{p.name}: not run by bench/smoke.py (add a step to STEPS, and its '
                'keys to bench/schema.py)' for p in sorted(benchlib.BENCH.glob('*.py'))
                if p.name not in scripts and p.name not in HELPERS]
    problems += [f'{step.name}: no entry in bench/schema.py OUTPUTS' for step in STEPS
                 if step.name not in schema.OUTPUTS]
    return problems


def find_program(name: str) -> str | None:
    """Return the path of ``name`` beside this Python or on the PATH (None: not installed)."""
    return (shutil.which(name, path=str(Path(benchlib.PYTHON).parent))
            or shutil.which(name))


def run_step(step: Step, work: Path, results: Path, env: dict[str, str]) -> tuple[int, Path]:
    """Run one benchmark with its output to ``work/output/<name>.log``; return (code, log)."""
    log = work / 'output' / f'{step.name}.log'
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, 'w') as stream:
        process = subprocess.Popen(step.command(work, results), cwd=benchlib.ROOT, env=env,
                                   stdout=stream, stderr=subprocess.STDOUT,
                                   stdin=subprocess.DEVNULL)
        try:
            return process.wait(STEP_TIMEOUT), log
        except subprocess.TimeoutExpired:
            stream.write(f'\n[smoke] timed out after {STEP_TIMEOUT:g} s: stopping it\n')
            stream.flush()
            process.send_signal(signal.SIGINT)  # its own clean-up stops its children
            _wait_or_kill(process)
            return process.returncode or -signal.SIGINT, log  # never 0: it did not finish
        except KeyboardInterrupt:  # the benchmark got the SIGINT too: let it clean up
            _wait_or_kill(process)
            raise


def _wait_or_kill(process: subprocess.Popen, timeout: float = 30.0) -> None:
    try:
        process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()


def last_line(path: Path) -> str:
    """Return the last non-blank line of a text file (an exception's message, often)."""
    try:
        lines = [line.strip() for line in path.read_text(errors='replace').splitlines()]
    except OSError:
        return ''
    lines = [line for line in lines if line]
    return lines[-1][:200] if lines else ''


def tail(path: Path, lines: int = 40) -> str:
    """Return the last ``lines`` lines of a text file, indented."""
    try:
        text = path.read_text(errors='replace').splitlines()[-lines:]
    except OSError:
        return '    (no output)'
    return '\n'.join('    ' + line for line in text)


def main(argv: list[str] | None = None) -> int:
    """Run the steps and check them; return 1 if any failed."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--only', default='', help='comma-separated step names')
    parser.add_argument('--keep', type=Path, default=None,
                        help='use this folder (must not exist) and keep it')
    parser.add_argument('--list', action='store_true', help='print the steps and stop')
    args = parser.parse_args(argv)
    only = [n for n in args.only.split(',') if n]
    unknown = sorted(set(only) - {step.name for step in STEPS})
    if unknown:
        parser.error(f'unknown step(s) {", ".join(unknown)}; see --list')
    steps = [step for step in STEPS if not only or step.name in only]
    if args.list:
        for step in steps:
            print(f'{step.name:<16} {" ".join(step.command(Path("WORK"), Path("RESULTS"))[1:])}')
        return 0
    if args.keep is not None and args.keep.exists():
        parser.error(f'{args.keep} exists')
    work = args.keep or Path(tempfile.mkdtemp(prefix='bench_smoke_'))
    results = work / 'results'
    results.mkdir(parents=True)
    sys.path.insert(0, str(benchlib.ROOT / 'test'))
    from support.ros import lease_domain

    failures = uncovered()  # one line each
    for failure in failures:
        print(f'[smoke] FAILED: {failure}', flush=True)
    start = time.monotonic()
    with lease_domain(*DOMAINS) as domain:
        env = benchlib.ros_env(domain, BENCH_RESULTS=str(results), BENCH_DOMAIN=str(domain),
                               MPLBACKEND='Agg')
        env.pop('BENCH_BUSY_BEFORE', None)
        print(f'[smoke] {len(steps)} benchmarks, results in {results}, ROS_DOMAIN_ID {domain}',
              flush=True)
        for step in steps:
            if step.needs and find_program(step.needs) is None:
                print(f'[smoke] {step.name}: SKIPPED ({step.needs} is not installed)',
                      flush=True)
                continue
            begin = time.monotonic()
            code, log = run_step(step, work, results, env)
            took = time.monotonic() - begin
            if code != 0:
                last = last_line(log)
                failures.append(f'{step.name}: {step.script} exited with code {code}'
                                + (f' ({last})' if last else ''))
                print(f'[smoke] {step.name}: FAILED: {step.script} exited with code {code} '
                      f'after {took:.0f} s; the end of its output ({log}):\n{tail(log)}',
                      flush=True)
                continue
            problems = schema.check(step.name, results)
            if problems:
                failures += [f'{step.name}: {problem}' for problem in problems]
                print(f'[smoke] {step.name}: FAILED: {step.script} ran ({took:.0f} s) but did '
                      'not write what bench/schema.py lists:\n'
                      + '\n'.join(f'    {step.name}: {p}' for p in problems), flush=True)
                continue
            print(f'[smoke] {step.name}: ok ({took:.0f} s)', flush=True)
    print(f'[smoke] {time.monotonic() - start:.0f} s in all', flush=True)
    if failures:
        print(f'[smoke] FAILED ({len(failures)}; output kept in {work}):', flush=True)
        for failure in failures:
            print(f'[smoke]   {failure}', flush=True)
        return 1
    if args.keep is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(130)
