"""
``ros2 run`` and ``ros2 launch`` without a colcon build: the package registered in a prefix.

The ROS 2 command-line tools (ros2cli, launch) are not on PyPI, so the lookups are done here as
they do them: ``ros2run`` takes ``ament_index_python.get_package_prefix`` and starts the
executable file of that name under ``<prefix>/lib/<package>``; ``ros2 launch PACKAGE FILE``
walks ``get_package_share_directory`` for FILE; the launch file reads the share folder's
``config/tracking.yaml``.
"""

import json
import os
from pathlib import Path
import subprocess
import sys

import pytest
from support import ROOT
from support.ros import domain_id, ros_env

EXECUTABLES = ('trajectory', 'ik', 'controller', 'motor_sim', 'mcap_logger', 'container',
               'live_view', 'resonant-ctrl')

# ros2run.api.get_executable_paths and ros2launch.api.get_share_file_path_from_package, in the
# environment of the command.
LOOKUP = r"""
import json, os, sys
from ament_index_python.packages import get_package_prefix, get_package_share_directory
prefix = get_package_prefix('resonant_ctrl')
executables = []
for dirpath, dirnames, filenames in os.walk(os.path.join(prefix, 'lib', 'resonant_ctrl')):
    dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
    executables += [os.path.join(dirpath, f) for f in sorted(filenames)
                    if os.access(os.path.join(dirpath, f), os.X_OK)]
share = get_package_share_directory('resonant_ctrl')
launch = [os.path.join(root, f) for root, _, files in os.walk(share) for f in files
          if f == 'tracking.launch.py']
print(json.dumps({'prefix': prefix, 'executables': executables, 'share': share,
                  'launch': launch}))
"""


@pytest.fixture(scope='module')
def prefix(tmp_path_factory) -> Path:
    """Register the package with ``python -m resonant_ctrl.ament_index`` in a new prefix."""
    prefix = tmp_path_factory.mktemp('prefix')
    result = subprocess.run([sys.executable, '-m', 'resonant_ctrl.ament_index', 'register',
                             '--prefix', str(prefix)], capture_output=True, text=True,
                            cwd=ROOT, timeout=60)
    assert result.returncode == 0, result.stderr
    return prefix


def _env(prefix: Path) -> dict[str, str]:
    """Return a ROS environment whose first ament prefix is ``prefix``."""
    env = ros_env(domain_id())
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(prefix), env['AMENT_PREFIX_PATH']])
    return env


def test_ament_index_resolves_the_package_as_ros2_run_and_launch_do(prefix):
    result = subprocess.run([sys.executable, '-c', LOOKUP], env=_env(prefix),
                            capture_output=True, text=True, timeout=60, cwd='/')
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout)
    assert found['prefix'] == str(prefix)
    lib = prefix / 'lib' / 'resonant_ctrl'
    assert found['executables'] == sorted(str(lib / name) for name in EXECUTABLES)
    share = Path(found['share'])
    assert share == prefix / 'share' / 'resonant_ctrl'
    assert found['launch'] == [str(share / 'launch' / 'tracking.launch.py')]
    # What the launch file and resonant_ctrl.config.default_config read from the share folder.
    config = share / 'config' / 'tracking.yaml'
    assert config.read_bytes() == (ROOT / 'config' / 'tracking.yaml').read_bytes()


def test_without_registration_the_package_is_not_found(tmp_path):
    env = dict(os.environ, AMENT_PREFIX_PATH=str(tmp_path))
    result = subprocess.run([sys.executable, '-c', LOOKUP], env=env, capture_output=True,
                            text=True, timeout=60, cwd='/')
    assert result.returncode != 0
    assert 'PackageNotFoundError' in result.stderr


def test_a_node_runs_from_lib_as_ros2_run_starts_it(prefix):
    # ros2run runs [path] + argv: the file itself, by its interpreter line.
    node = prefix / 'lib' / 'resonant_ctrl' / 'trajectory'
    result = subprocess.run([str(node), '--ros-args', '-p', 'path.speed:=-1.0'],
                            env=_env(prefix), capture_output=True, text=True, timeout=60,
                            cwd='/')
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'path.speed = -1.0 is invalid' in result.stdout + result.stderr


def test_the_command_runs_from_lib(prefix):
    tool = prefix / 'lib' / 'resonant_ctrl' / 'resonant-ctrl'
    result = subprocess.run([str(tool), '--version'], env=_env(prefix), capture_output=True,
                            text=True, timeout=60, cwd='/')
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'resonant_ctrl 0.1.0'


@pytest.mark.skipif(not Path(sys.prefix, 'share', 'rclpy').is_dir(),
                    reason='ROS 2 from a distribution: the package comes from a colcon build')
def test_the_venv_set_up_registered_the_package():
    # make venv's last step: the symptom of issue 13 was "Package 'resonant_ctrl' not found".
    env = dict(os.environ, AMENT_PREFIX_PATH=sys.prefix)
    result = subprocess.run([sys.executable, '-c', LOOKUP], env=env, capture_output=True,
                            text=True, timeout=60, cwd='/')
    assert result.returncode == 0, f'run make venv: {result.stderr}'
    found = json.loads(result.stdout)
    assert found['prefix'] == sys.prefix
    assert sorted(Path(p).name for p in found['executables']) == sorted(EXECUTABLES)
    assert (Path(found['share']) / 'config' / 'tracking.yaml').is_file()
