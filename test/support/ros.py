"""
The ROS environment of the tests: domain leases, the environment, starting and stopping.

Domain ids are leased with an exclusive lock file per id (:func:`lease_domain`, also what
``bench/smoke.py`` uses), so that concurrent test runs on this host never share one:
:func:`domain_id` leases in 150..189 until the end of the current test (``conftest.py``), or of
the process when called outside a test (e.g. from a class-scoped fixture); :func:`ros_domain`
leases in 100..140 for a block. Every process gets :func:`ros_env`, the package's
``node_environment`` confined to this host.

Two ways to run a process: with its output on a pipe (:func:`start_node`, :func:`start_run`,
:func:`wait_for_line`, :func:`stop`), or with its output in a file that cannot fill up
(:class:`Process`, :func:`processes`). This module imports no ROS package.
"""

from __future__ import annotations

from contextlib import contextmanager, ExitStack
import fcntl
import itertools
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from typing import Iterator, Optional

from resonant_ctrl.graph.environment import node_environment
from support import ROOT

PYTHON = sys.executable
CONFIG = ROOT / 'config' / 'tracking.yaml'
#: The ids :func:`domain_id` leases (:func:`ros_domain`: 100..140, bench/: 190 and up; never 0).
DOMAIN_LOW, DOMAIN_HIGH = 150, 189
#: The ids :func:`ros_domain` leases.
BLOCK_DOMAIN_LOW, BLOCK_DOMAIN_HIGH = 100, 140
#: One directory for the lock files of every session on this host (not $TMPDIR, which can
#: differ between sessions).
LOCK_DIR = Path('/tmp') if os.path.isdir('/tmp') else Path(tempfile.gettempdir())
#: Every process started by :func:`start_node` and :func:`start_run` gets SIGTERM if the test
#: process dies (Linux), so that an interrupted test run leaves no node behind to disturb the
#: next one.
PDEATHSIG = ['setpriv', '--pdeathsig', 'SIGTERM', '--'] if shutil.which('setpriv') else []

_lease_counter = itertools.count()
_process_leases = ExitStack()  # released when the process exits
_test_leases: Optional[ExitStack] = None


# ------------------------------------------------------------------------------------------
# domain leases

@contextmanager
def lease_domain(low: int, high: int) -> Iterator[int]:
    """
    Lease a ``ROS_DOMAIN_ID`` in ``low..high`` that no other process holds, for the block.

    Each id has a lock file in :data:`LOCK_DIR`, held with an exclusive ``flock`` (released
    by the kernel if the process dies). The search starts at an offset from the pid, so that
    concurrent runs rarely probe the same ids.

    Raises
    ------
    ValueError
        If the range is not within 1..232.
    RuntimeError
        If every id of the range is leased.

    """
    if not 1 <= low <= high <= 232:
        raise ValueError(f'domain ids must be within 1..232, got {low}..{high}')
    span = high - low + 1
    start = (os.getpid() * 7 + next(_lease_counter) * 13) % span
    for i in range(span):
        domain = low + (start + i) % span
        try:
            handle = open(LOCK_DIR / f'resonant_ctrl_ros_domain_{domain}.lock', 'a')
        except OSError:  # another user's lock file
            continue
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        try:
            yield domain
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    raise RuntimeError(f'no free ROS domain id in {low}..{high}')


def domain_id() -> int:
    """Lease a ROS_DOMAIN_ID for the rest of the current test (of the process outside one)."""
    leases = _test_leases if _test_leases is not None else _process_leases
    return leases.enter_context(lease_domain(DOMAIN_LOW, DOMAIN_HIGH))


@contextmanager
def leases_per_test() -> Iterator[None]:
    """Release the domain ids :func:`domain_id` leases inside the block at its end."""
    global _test_leases
    previous = _test_leases
    with ExitStack() as leases:
        _test_leases = leases
        try:
            yield
        finally:
            _test_leases = previous


@contextmanager
def ros_domain() -> Iterator[int]:
    """Lease a free ``ROS_DOMAIN_ID`` in 100..140 for the duration of the block."""
    with lease_domain(BLOCK_DOMAIN_LOW, BLOCK_DOMAIN_HIGH) as domain:
        yield domain


def ros_env(domain: int, tool: bool = False) -> dict[str, str]:
    """
    Return the environment of a ROS process in ``domain``, on this host only.

    ``tool``: a user's tool beside the graph (a probe), with rmw's default transports.
    """
    return node_environment(domain, isolated=True, graph=not tool, MPLBACKEND='Agg')


def python(*args: str) -> list[str]:
    """Return the command line of this interpreter with ``args``."""
    return [PYTHON, *args]


# ------------------------------------------------------------------------------------------
# processes with their output on a pipe

def resonant_ctrl(*args, domain=None, timeout=240, check=True):
    """Run ``resonant-ctrl ARGS`` as a subprocess; return the CompletedProcess."""
    domain = domain_id() if domain is None else domain
    result = subprocess.run([PYTHON, '-m', 'resonant_ctrl.cli.main', *map(str, args)],
                            capture_output=True, text=True, cwd=ROOT, env=ros_env(domain),
                            timeout=timeout)
    if check:
        assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    return result


def start_node(name, *ros_args, domain):
    """Start one node process with the default config; return the Popen."""
    return subprocess.Popen(
        PDEATHSIG + [PYTHON, '-m', f'resonant_ctrl.nodes.{name}', '--ros-args',
                     '--params-file', str(CONFIG), *ros_args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        env=ros_env(domain), start_new_session=True)


def start_run(*args, domain, env=None):
    """Start ``resonant-ctrl run ARGS --domain-id DOMAIN``; return the Popen."""
    return subprocess.Popen(
        PDEATHSIG + [PYTHON, '-m', 'resonant_ctrl.cli.main', 'run', *map(str, args),
                     '--domain-id', str(domain)],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        env=env or ros_env(domain), start_new_session=True)


def wait_for_line(process, needle, timeout=30.0):
    """Read the process output until a line contains ``needle``; return the lines read."""
    lines = []
    deadline = time.monotonic() + timeout
    os.set_blocking(process.stdout.fileno(), False)
    while time.monotonic() < deadline:
        line = process.stdout.readline()
        if line:
            lines.append(line)
            if needle in line:
                return lines
        elif process.poll() is not None:
            break
        else:
            time.sleep(0.02)
    raise AssertionError(f'{needle!r} not seen; output:\n' + ''.join(lines))


def stop(process, sig=signal.SIGINT, timeout=20.0):
    """Send ``sig`` and return the exit code (kill after ``timeout``, saying what still ran)."""
    if process.poll() is None:
        process.send_signal(sig)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            children = subprocess.run(['ps', '-o', 'pid,stat,etime,pcpu,args', '--ppid',
                                       str(process.pid)], capture_output=True, text=True).stdout
            process.kill()
            process.wait()
            output = ''
            if process.stdout is not None:
                os.set_blocking(process.stdout.fileno(), False)
                output = process.stdout.read() or ''
            raise AssertionError(f'process did not exit within {timeout} s of {sig.name}; its '
                                 f'children then:\n{children}its last output:\n'
                                 f'{output[-4000:]}')
    return process.returncode


# ------------------------------------------------------------------------------------------
# processes with their output in a file

class Process:
    """A started process with its output in ``<log_dir>/<name>.log``."""

    def __init__(self, args: list[str], domain: int, log_dir: Path, name: str,
                 cwd: Path | None = None, tool: bool = False) -> None:
        """Start ``args`` on ``domain`` (a ``tool`` beside the graph: :func:`ros_env`)."""
        self.name = name
        self.log = Path(log_dir) / f'{name}.log'
        self._out = open(self.log, 'wb')
        self.popen = subprocess.Popen(args, env=ros_env(domain, tool), stdout=self._out,
                                      stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                      cwd=str(cwd or ROOT), start_new_session=True)

    def output(self) -> str:
        """Return everything the process printed so far."""
        return self.log.read_text(encoding='utf-8', errors='replace')

    def wait_for(self, text: str, timeout: float) -> bool:
        """Wait until ``text`` appears in the output; False on timeout or exit without it."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if self.popen.poll() is not None:
                return text in self.output()
            time.sleep(0.05)
        return False

    def wait(self, timeout: float) -> int:
        """Wait for the exit; kill and raise on timeout."""
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f'{self.name} did not exit within {timeout} s:\n'
                                 f'{self.output()}') from None

    def stop(self, sig: int = signal.SIGINT, timeout: float = 15.0) -> int:
        """Send ``sig`` and wait for the exit code."""
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        return self.wait(timeout)

    def kill(self) -> None:
        """Kill the process (SIGKILL) if it still runs, and reap it."""
        if self.popen.poll() is None:
            self.popen.kill()
        self.popen.wait()
        self._out.close()


@contextmanager
def processes() -> Iterator[list[Process]]:
    """Collect processes in a list; kill whichever still run when the block ends."""
    started: list[Process] = []
    try:
        yield started
    finally:
        for proc in started:
            proc.kill()
