"""Helpers of the graph tests: run the real command-line tools in their own ROS domain."""

import itertools
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parents[1]
_DOMAINS = itertools.count(150 + os.getpid() % 40)


def domain_id() -> int:
    """Return a ROS_DOMAIN_ID no other test of this process uses."""
    return next(_DOMAINS)


def ros_env(domain: int) -> dict:
    """Return the environment of a ROS process in ``domain``, on this host only."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1', MPLBACKEND='Agg')
    prefix = sys.prefix
    if Path(prefix, 'share', 'rclpy').is_dir():
        env['AMENT_PREFIX_PATH'] = os.pathsep.join(
            [prefix] + [p for p in env.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p])
    return env


def resonant_ctrl(*args, domain=None, timeout=240, check=True):
    """Run ``resonant-ctrl ARGS`` as a subprocess; return the CompletedProcess."""
    domain = domain_id() if domain is None else domain
    result = subprocess.run([sys.executable, '-m', 'resonant_ctrl.cli.main', *map(str, args)],
                            capture_output=True, text=True, cwd=ROOT, env=ros_env(domain),
                            timeout=timeout)
    if check:
        assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-4000:]
    return result


def start_node(name, *ros_args, domain):
    """Start one node process with the default config; return the Popen."""
    return subprocess.Popen(
        [sys.executable, '-m', f'resonant_ctrl.nodes.{name}', '--ros-args',
         '--params-file', str(ROOT / 'config' / 'tracking.yaml'), *ros_args],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
        env=ros_env(domain), start_new_session=True)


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
    """Send ``sig`` and return the exit code (kill after ``timeout``)."""
    if process.poll() is None:
        process.send_signal(sig)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
            raise AssertionError(f'process did not exit within {timeout} s of {sig.name}')
    return process.returncode
