"""
What makes a test a unit test, checked: it imports no ROS package and starts no process.

The tier fails a test that starts a subprocess, whose module holds rclpy or a ROS message
package (imported at its top: a module or a class from one), or that imports one while it runs:
such a test belongs to ``test/ros/``. The checks look at the test and its module only, so they
hold in any order of the tiers (``make test-fast``, ``pytest test``, ``pytest test/unit
test/ros``).
"""

import subprocess
import sys
import types

import mujoco  # noqa: F401  (its glfw binding runs a process once, at its first import)
import pytest


def _is_ros(name: str) -> bool:
    root = name.split('.')[0]
    return root == 'rclpy' or root.endswith('_msgs') or root.endswith('_srvs')


def _ros_modules() -> set[str]:
    return {name for name in sys.modules if _is_ros(name)}


def _ros_names(module: types.ModuleType) -> list[str]:
    """Return the names in a test module that are ROS modules or come from one."""
    found = []
    for name, value in vars(module).items():
        origin = value.__name__ if isinstance(value, types.ModuleType) else getattr(
            value, '__module__', None)
        if isinstance(origin, str) and _is_ros(origin):
            found.append(name)
    return sorted(found)


@pytest.fixture(autouse=True)
def _unit_test_stays_ros_free(request, monkeypatch):
    """Fail a unit test that starts a process or uses ROS."""
    held = _ros_names(request.module)
    assert not held, (f'a unit test imports no ROS package ({", ".join(held[:5])} in '
                      f'{request.module.__name__}): move it to test/ros/')

    def refuse(*args, **kwargs):
        raise AssertionError('a unit test starts no process: move it to test/ros/')

    monkeypatch.setattr(subprocess.Popen, '_execute_child', refuse)
    before = _ros_modules()
    yield
    imported = sorted(_ros_modules() - before)
    assert not imported, (f'a unit test imports no ROS package ({", ".join(imported[:5])}): '
                          'move it to test/ros/')
