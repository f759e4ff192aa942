"""Constant-speed trajectories for the arm tip (no rclpy)."""

from resonant_ctrl.trajectory.ellipse import DEFAULT_CENTER, Ellipse, EllipseSamples, TipState

__all__ = ['DEFAULT_CENTER', 'Ellipse', 'EllipseSamples', 'TipState']
