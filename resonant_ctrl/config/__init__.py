"""
The configuration of a run, read once, checked once.

Params files and ``-p`` (:mod:`.files`), the typed run configuration (:mod:`.run`), a node's
own command line (:mod:`.node_args`) and the record a bag keeps of its run (:mod:`.record`).
No rclpy here.
"""

from resonant_ctrl.config.files import (
    apply_overrides, check_sections, ConfigError, default_config, effective_values, flatten,
    load_params_file, node_parameters, parse_assignment, parse_overrides, parse_params,
    set_parameter, WILDCARD_SECTIONS)
from resonant_ctrl.config.node_args import check_node_arguments, parse_ros_arguments
from resonant_ctrl.config.run import (
    bank_settings, check_run, ControllerConfig, Layer, load_run_config, motor_bank,
    run_config_from_text, RunConfig, SimulatorConfig, start_joint_positions)

__all__ = [
    'apply_overrides', 'bank_settings', 'check_node_arguments', 'check_run', 'check_sections',
    'ConfigError', 'ControllerConfig', 'default_config', 'effective_values', 'flatten', 'Layer',
    'load_params_file', 'load_run_config', 'motor_bank', 'node_parameters', 'parse_assignment',
    'parse_overrides', 'parse_params', 'parse_ros_arguments', 'run_config_from_text',
    'RunConfig', 'set_parameter', 'SimulatorConfig', 'start_joint_positions',
    'WILDCARD_SECTIONS',
]
