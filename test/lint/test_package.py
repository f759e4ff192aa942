"""The package as ROS 2 tools see it: README §3's colcon build, the layout ``ros2 run`` needs."""

import os
from pathlib import Path
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import pytest
from support import ROOT

EXECUTABLES = ('trajectory', 'ik', 'controller', 'motor_sim', 'mcap_logger', 'container',
               'live_view', 'resonant-ctrl')


def test_package_xml_is_format_3_ament_python():
    root = ElementTree.parse(ROOT / 'package.xml').getroot()
    assert root.get('format') == '3'
    assert root.find('name').text == 'resonant_ctrl'
    assert root.find('export/build_type').text == 'ament_python'
    runs = {e.text for e in root.findall('exec_depend')}
    assert {'rclpy', 'sensor_msgs', 'geometry_msgs', 'diagnostic_msgs', 'std_srvs'} <= runs


@pytest.fixture(scope='module')
def install_tree(tmp_path_factory):
    colcon = Path(sys.executable).with_name('colcon')
    if not colcon.exists():
        colcon = shutil.which('colcon')
    assert colcon, 'colcon is installed by make test (requirements-dev.txt)'
    work = tmp_path_factory.mktemp('colcon')
    source = work / 'src' / 'resonant_ctrl'
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        '.venv', '.git', 'build', 'install', 'log', '__pycache__', '*.egg-info', 'out', 'bags',
        '.mypy_cache'))
    result = subprocess.run(
        [str(colcon), 'build', '--base-paths', 'src', '--packages-select', 'resonant_ctrl',
         '--event-handlers', 'console_direct-'],
        cwd=work, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stdout + result.stderr
    return work / 'install' / 'resonant_ctrl'


def test_colcon_build_produces_the_ros2_run_layout(install_tree):
    lib = install_tree / 'lib' / 'resonant_ctrl'
    for name in EXECUTABLES:
        assert (lib / name).is_file(), f'{name} missing from {lib}'
        assert os.access(lib / name, os.X_OK)
    marker = install_tree / 'share' / 'ament_index' / 'resource_index' / 'packages'
    assert (marker / 'resonant_ctrl').is_file()
    share = install_tree / 'share' / 'resonant_ctrl'
    assert (share / 'package.xml').is_file()
    assert (share / 'config' / 'tracking.yaml').is_file()
    assert (share / 'launch' / 'tracking.launch.py').is_file()


def test_installed_design_command_runs(install_tree):
    site = next(install_tree.glob('lib/python3*/site-packages'))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), os.environ.get(
        'PYTHONPATH', '')]))
    result = subprocess.run([sys.executable, str(install_tree / 'lib' / 'resonant_ctrl' /
                                                 'resonant-ctrl'), 'design', '--json'],
                            capture_output=True, text=True, env=env, timeout=60,
                            cwd=install_tree)
    assert result.returncode == 0, result.stderr
    assert '"Ms"' in result.stdout


def test_install_setup_bash_puts_the_package_in_the_ament_index(install_tree):
    # README §3: `source install/setup.bash` (colcon-bash), then ROS tools find the package.
    lookup = ('from ament_index_python.packages import get_package_prefix; '
              "print(get_package_prefix('resonant_ctrl'))")
    script = f'source {install_tree.parent / "setup.bash"} && {sys.executable} -c "{lookup}"'
    env = {k: v for k, v in os.environ.items() if k != 'AMENT_PREFIX_PATH'}
    result = subprocess.run(['bash', '-c', script], capture_output=True, text=True, env=env,
                            timeout=60, cwd='/')
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(install_tree)
