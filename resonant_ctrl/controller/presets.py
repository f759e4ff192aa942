"""
Named parameter sets of the paper.

``paper``
    The parameters the paper states: K = 22.515, T = 0.0056409 s, λ = 10 T, ω0² = 1.677.
``paper-printed``
    The parameters the paper's printed eqs. (9) and (10) actually follow from: the same K and
    ω0², but T = 3.2 / 586.1162704 s ≈ 0.0054597 s (so that the lag pole 3.2/T is the printed
    586.1162704 and the plant-cancelling zero 1/T is the printed 183.161), with λ = 10 T.
    See docs/design.md.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from resonant_ctrl import paper
from resonant_ctrl.motor import MotorPlant


@dataclass(frozen=True)
class DesignPreset:
    """Plant (``N = 1``: the design is on the motor side) and tuning of a named design."""

    plant: MotorPlant
    lambda_factor: float
    omega0: float


PRESETS: dict[str, DesignPreset] = {
    'paper': DesignPreset(MotorPlant(paper.K, paper.T), paper.LAMBDA_FACTOR,
                          math.sqrt(paper.OMEGA0_SQUARED)),
    'paper-printed': DesignPreset(MotorPlant(paper.K, 3.2 / paper.PRINTED_LAG_POLE),
                                  paper.LAMBDA_FACTOR, math.sqrt(paper.OMEGA0_SQUARED)),
}
