"""
Resonant controllers for a 3-joint arm tracing an ellipse at constant tip speed.

The subpackages are plain Python libraries (no rclpy): ``controller`` (analytic design,
robustness, discretisation, the discrete controller), ``trajectory``, ``kinematics``, ``sim``
(motor model), ``bag`` (rosbag2 MCAP writing and reading) and ``analysis``. Only
``resonant_ctrl.nodes`` imports rclpy.
"""

__version__ = '0.1.0'
