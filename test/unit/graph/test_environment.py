"""The one environment of every node process: ``resonant_ctrl.graph.environment``."""

import os
import sys

from resonant_ctrl.graph import plan
from resonant_ctrl.graph.environment import node_environment

USER = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_STATIC_PEERS': '10.0.0.7',
        'ROS_DOMAIN_ID': '7', 'AMENT_PREFIX_PATH': '/opt/ros/kilted', 'HOME': '/home/u'}


def test_a_run_keeps_the_users_discovery_and_domain_unless_told():
    env = node_environment(None, base=USER, graph=False)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert env['ROS_STATIC_PEERS'] == '10.0.0.7' and env['ROS_DOMAIN_ID'] == '7'
    assert env['HOME'] == '/home/u'
    assert node_environment(42, base=USER)['ROS_DOMAIN_ID'] == '42'
    assert node_environment(None, base={}, graph=False)['ROS_AUTOMATIC_DISCOVERY_RANGE'] == (
        'LOCALHOST')
    assert 'ROS_DOMAIN_ID' not in node_environment(None, base={})


def test_isolated_processes_discover_this_host_only():
    env = node_environment(150, isolated=True, base=USER, graph=False)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_STATIC_PEERS' not in env and env['ROS_DOMAIN_ID'] == '150'


def test_output_settings_and_extra_variables():
    env = node_environment(1, base={'RCUTILS_CONSOLE_OUTPUT_FORMAT': '{message}'},
                           MPLBACKEND='Agg', PYTHONUNBUFFERED='0')
    assert env['RCUTILS_COLORIZED_OUTPUT'] == '0'
    assert env['RCUTILS_CONSOLE_OUTPUT_FORMAT'] == '{message}'  # the user's format is kept
    assert env['MPLBACKEND'] == 'Agg' and env['PYTHONUNBUFFERED'] == '0'  # extra comes last
    default = node_environment(1, base={})
    assert default['RCUTILS_CONSOLE_OUTPUT_FORMAT'] == '[{severity}] {message}'


def test_the_ros_of_this_interpreter_comes_first_once():
    ament = node_environment(1, base=USER)['AMENT_PREFIX_PATH'].split(os.pathsep)
    if os.path.isdir(os.path.join(sys.prefix, 'share', 'rclpy')):  # ROS 2 from PyPI wheels
        assert ament == [sys.prefix, '/opt/ros/kilted']
        again = node_environment(1, base={'AMENT_PREFIX_PATH': os.pathsep.join(ament)})
        assert again['AMENT_PREFIX_PATH'].split(os.pathsep) == ament
    else:
        assert ament == ['/opt/ros/kilted']


def test_the_plan_and_the_default_base_are_this_one():
    assert plan.node_environment is node_environment
    assert node_environment(None)['PATH'] == os.environ['PATH']
