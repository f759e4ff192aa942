"""The bring-up steps that ``resonant-ctrl run`` and the launch file share (no rclpy)."""

from resonant_ctrl.graph.lifecycle import (
    bring_up_steps, TRANSITION_STATES, write_unconfigured_start)
import yaml


def test_every_node_is_configured_then_activated_the_simulator_last():
    steps = bring_up_steps(['motor_sim', 'trajectory', 'ik', 'controller', 'mcap_logger'])
    order = ['controller', 'ik', 'trajectory', 'motor_sim']
    assert steps == [(n, 'configure') for n in order] + [(n, 'activate') for n in order]
    # A skipped node (run --skip controller) is not waited for.
    assert bring_up_steps(['ik', 'motor_sim']) == [
        ('ik', 'configure'), ('motor_sim', 'configure'), ('ik', 'activate'),
        ('motor_sim', 'activate')]
    assert TRANSITION_STATES == {'configure': ('configuring', 'inactive', 'unconfigured'),
                                 'activate': ('activating', 'active', 'inactive')}


def test_the_unconfigured_start_is_keyed_by_node_beside_the_plan(tmp_path):
    path = write_unconfigured_start(tmp_path / 'params.yaml')
    assert path == tmp_path / 'lifecycle.yaml'
    assert yaml.safe_load(path.read_text()) == {
        f'/**/{name}': {'ros__parameters': {'autostart': False}}
        for name in ('controller', 'ik', 'trajectory', 'motor_sim')}
