"""
Analytic design, robustness analysis and discrete realisation of the resonant controller.

Typical use::

    plant = MotorPlant(K=22.515, T=0.0056409)
    design = design_resonant(plant, lam=10 * plant.T, omega0=1.295)
    figures = design_robustness(design)            # Ms, Mp, Mn
    controller = DiscreteController(discretize(design, ts=1e-3), voltage_limit=24.0)
    u = controller.step(reference - measurement)
"""

from resonant_ctrl.controller.design import (
    closed_form_etas, design_resonant, Etas, ParallelForm, ResonantDesign,
    solve_etas)
from resonant_ctrl.controller.discrete import (
    ANTI_WINDUP_MODES, default_tracking_gain, DiscreteController)
from resonant_ctrl.controller.discretize import (
    DEFAULT_METHOD, DEFAULT_TS, DiscreteResonant, discretize, max_stable_sample_time, METHODS,
    nyquist_limit, sampled_loop_radius, Section)
from resonant_ctrl.controller.robustness import (
    design_robustness, loop_robustness, Peak, Robustness)
from resonant_ctrl.motor import MotorPlant, PAPER_GEAR_RATIOS, PAPER_K, PAPER_T
from resonant_ctrl.omega0 import omega0_from_period

__all__ = [
    'ANTI_WINDUP_MODES', 'closed_form_etas', 'DEFAULT_METHOD', 'DEFAULT_TS',
    'default_tracking_gain', 'design_resonant', 'design_robustness', 'DiscreteController',
    'DiscreteResonant', 'discretize', 'Etas', 'loop_robustness', 'max_stable_sample_time',
    'METHODS', 'MotorPlant', 'sampled_loop_radius',
    'nyquist_limit', 'omega0_from_period', 'PAPER_GEAR_RATIOS', 'PAPER_K', 'PAPER_T',
    'ParallelForm', 'Peak', 'ResonantDesign', 'Robustness', 'Section', 'solve_etas',
]
